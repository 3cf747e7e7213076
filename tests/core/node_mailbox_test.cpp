// The shared-memory mailbox of the step's exchanges (core/node_mailbox.hpp), on 3 ranks
// under mpirun (tests/CMakeLists.txt): every round's records and areas arrive whole while
// some rank lags behind the others, so that a writer runs a round ahead of its readers.
// A failure is counted on its rank; no rank leaves a round early, so none waits forever.
#include <gtest/gtest.h>
#include <mpi.h>

#include <chrono>
#include <cstdint>
#include <cstring>
#include <thread>
#include <vector>

#include "core/node_mailbox.hpp"

namespace granpack {
namespace {

int rank_of(MPI_Comm c) {
  int r = 0;
  MPI_Comm_rank(c, &r);
  return r;
}
int size_of(MPI_Comm c) {
  int n = 1;
  MPI_Comm_size(c, &n);
  return n;
}

// Some rank, a different one from round to round, stops a while before it reads.
void lag_sometimes(uint64_t round, int rank, int size) {
  if (round % 7 == 0 && static_cast<int>((round / 7) % static_cast<uint64_t>(size)) == rank)
    std::this_thread::sleep_for(std::chrono::microseconds(200));
}

struct Record {
  uint64_t round;
  int64_t rank;
  double value;
};

TEST(NodeMailbox, EveryGatherHoldsEachRanksRecordOfThatRound) {
  const int rank = rank_of(MPI_COMM_WORLD), size = size_of(MPI_COMM_WORLD);
  NodeMailbox box(MPI_COMM_WORLD, sizeof(Record), false);
  std::vector<Record> all(static_cast<size_t>(size));
  int wrong = 0;
  for (uint64_t round = 1; round <= 3000; ++round) {
    const Record mine{round, rank, static_cast<double>(round) * (rank + 1) + 0.5};
    box.all_gather(&mine, all.data());
    for (int r = 0; r < size; ++r) {
      const Record& got = all[static_cast<size_t>(r)];
      wrong += got.round != round || got.rank != r || got.value != static_cast<double>(round) * (r + 1) + 0.5;
    }
    lag_sometimes(round, rank, size);
  }
  EXPECT_EQ(wrong, 0) << "rank " << rank;
}

// A word that names the round, the writer, the reader and the place in the area.
uint64_t word(uint64_t round, int from, int to, size_t k) {
  return (round << 32) ^ (static_cast<uint64_t>(from) << 24) ^ (static_cast<uint64_t>(to) << 16) ^ k;
}

TEST(NodeMailbox, AreasCarryEachRoundWhileAWriterRunsAhead) {
  const int rank = rank_of(MPI_COMM_WORLD), size = size_of(MPI_COMM_WORLD);
  NodeMailbox box(MPI_COMM_WORLD, sizeof(Record), false);
  int wrong = 0;
  size_t words = 16;
  box.reserve_areas(words * sizeof(uint64_t));
  for (uint64_t round = 1; round <= 3000; ++round) {
    if (round % 1000 == 0) {
      // Larger areas on one rank's demand (a new round 0); the others ask for less.
      words *= 4;
      box.reserve_areas(rank == size - 1 ? words * sizeof(uint64_t) : 8);
    }
    box.begin_round();
    for (int to = 0; to < size; ++to) {
      if (to == rank) continue;
      auto* out = reinterpret_cast<uint64_t*>(box.area_to(to));
      for (size_t k = 0; k < words; ++k) out[k] = word(round, rank, to, k);
      box.post(to);
    }
    lag_sometimes(round, rank, size);
    for (int from = 0; from < size; ++from) {
      if (from == rank) continue;
      const auto* in = reinterpret_cast<const uint64_t*>(box.wait_from(from));
      for (size_t k = 0; k < words; ++k) wrong += in[k] != word(round, from, rank, k);
    }
  }
  EXPECT_GE(box.area_bytes(), words * sizeof(uint64_t));
  EXPECT_EQ(wrong, 0) << "rank " << rank;
}

}  // namespace
}  // namespace granpack

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  ::testing::InitGoogleTest(&argc, argv);
  int rank = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  if (rank != 0) {  // one report
    auto& listeners = ::testing::UnitTest::GetInstance()->listeners();
    delete listeners.Release(listeners.default_result_printer());
  }
  int failed = RUN_ALL_TESTS(), any = 0;
  MPI_Allreduce(&failed, &any, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  MPI_Finalize();
  return any;
}
