#pragma once
// The two exchanges of every step between the ranks of one machine (the ghost update, the
// step's agreement) through memory they share, an MPI-3 shared window, instead of
// messages. A pour's step is some 12 us per rank, and a third of its samples on 2 ranks
// were Open MPI's transport for a 7 KB ghost update and a 64-byte reduction (its
// fragments, the lock of each send, the progress engine's polling; docs/BENCHMARKS.md).
//
// A writer stores its data, then the round's number with release order; a reader waits
// for that number with acquire order, and the data are there. Every area has two halves
// used in alternate rounds, and each rank posts to each of its partners in every round
// (with nothing to send, too) and waits for every partner's post: a writer therefore
// reaches round r + 2, which overwrites the half of round r, only after its readers have
// posted round r + 1, which they do once they have read round r.
#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <vector>

namespace granpack {

class NodeMailbox {
 public:
  // Collective over comm, whose ranks must all share one machine; record_bytes: the size
  // of the record all_gather exchanges. A wait spins a while where each rank has a core
  // of its own (cores_to_spare), else it yields its core at once to the rank it waits for
  // (4 ranks on 2 cores: 15 s with Open MPI's messages, 34 s spinning first).
  NodeMailbox(MPI_Comm comm, size_t record_bytes, bool cores_to_spare);
  // Collective (frees the windows), except while an exception unwinds: the other ranks
  // may not come, and MPI's end frees them.
  ~NodeMailbox();
  NodeMailbox(const NodeMailbox&) = delete;
  NodeMailbox& operator=(const NodeMailbox&) = delete;

  // Every rank's record, record_bytes each, into `all` in rank order. Collective.
  void all_gather(const void* mine, void* all);

  // Areas of at least `bytes` from every rank to every other. Collective, with the same
  // or different sizes on the ranks (the largest counts); keeps the areas where they are
  // large enough, else starts anew from round 0. No round may be in flight.
  void reserve_areas(size_t bytes);
  size_t area_bytes() const { return area_bytes_; }
  // A round of posts, once areas are reserved: begin_round, then for each partner the
  // area to write and its post, then for each partner wait_from (the partner's area for
  // this rank in this round).
  void begin_round() { ++round_; }
  std::byte* area_to(int rank) { return area(rank_, rank); }
  void post(int rank);
  const std::byte* wait_from(int rank);

 private:
  std::byte* area(int from, int to);
  void free_areas();

  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
  size_t record_bytes_;
  unsigned spins_;  // looks at a counter before each wait yields the core
  MPI_Win gather_win_ = MPI_WIN_NULL, area_win_ = MPI_WIN_NULL;
  std::vector<std::byte*> gather_of_;  // each rank's gather segment
  std::vector<std::byte*> areas_of_;   // each rank's area segment
  size_t area_bytes_ = 0;
  uint64_t gathers_ = 0, round_ = 0;
};

}  // namespace granpack
