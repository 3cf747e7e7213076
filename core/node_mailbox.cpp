#include "core/node_mailbox.hpp"

#include <atomic>
#include <cstring>
#include <exception>
#include <new>
#include <stdexcept>
#include <thread>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define GRANPACK_MAILBOX_PAUSE() _mm_pause()
#else
#define GRANPACK_MAILBOX_PAUSE() std::this_thread::yield()
#endif

namespace granpack {

namespace {

constexpr size_t kLine = 64;
using Counter = std::atomic<uint64_t>;
static_assert(Counter::is_always_lock_free, "counters in shared memory must be lock-free (address-free)");

size_t round_up(size_t n) { return (n + kLine - 1) / kLine * kLine; }

// Spins a while (`spins` looks), then yields the core at every look: with more ranks than
// cores (a test on 2 cores runs 4) the writer may need this core to get on.
template <class Ready>
void wait_until(Ready ready, unsigned spins) {
  for (unsigned k = 0; !ready(); ++k) {
    if (k < spins)
      GRANPACK_MAILBOX_PAUSE();
    else
      std::this_thread::yield();
  }
}

Counter& counter_at(std::byte* at) { return *std::launder(reinterpret_cast<Counter*>(at)); }

// One shared window: every rank's segment of `bytes`, each rank's base address in `of`.
MPI_Win allocate_shared(MPI_Comm comm, int size, size_t bytes, std::vector<std::byte*>& of) {
  MPI_Info info;
  MPI_Info_create(&info);
  MPI_Info_set(info, "alloc_shared_noncontig", "true");  // each segment on pages of its own
  void* mine = nullptr;
  MPI_Win win = MPI_WIN_NULL;
  const int rc = MPI_Win_allocate_shared(static_cast<MPI_Aint>(bytes), 1, info, comm, &mine, &win);
  MPI_Info_free(&info);
  if (rc != MPI_SUCCESS) throw std::runtime_error("MPI could not allocate memory shared by the ranks");
  of.assign(static_cast<size_t>(size), nullptr);
  for (int r = 0; r < size; ++r) {
    MPI_Aint got = 0;
    int unit = 0;
    void* base = nullptr;
    MPI_Win_shared_query(win, r, &got, &unit, &base);
    of[static_cast<size_t>(r)] = static_cast<std::byte*>(base);
  }
  return win;
}

// `count` counters constructed in this rank's segment, `stride` bytes apart, then the
// window opened for loads and stores (a passive epoch for the run's length) and every
// rank told.
void start_window(MPI_Win win, MPI_Comm comm, std::byte* mine, size_t count, size_t stride) {
  for (size_t c = 0; c < count; ++c) new (mine + c * stride) Counter(0);
  MPI_Win_lock_all(MPI_MODE_NOCHECK, win);
  MPI_Barrier(comm);
}

void end_window(MPI_Win& win, MPI_Comm comm) {
  if (win == MPI_WIN_NULL) return;
  MPI_Barrier(comm);  // nobody reads any more
  MPI_Win_unlock_all(win);
  MPI_Win_free(&win);
}

}  // namespace

NodeMailbox::NodeMailbox(MPI_Comm comm, size_t record_bytes, bool cores_to_spare)
    : comm_(comm), record_bytes_(record_bytes), spins_(cores_to_spare ? 2048 : 0) {
  MPI_Comm_rank(comm_, &rank_);
  MPI_Comm_size(comm_, &size_);
  // Two slots (alternate gathers), each a counter's line and the record.
  const size_t slot = kLine + round_up(record_bytes_);
  gather_win_ = allocate_shared(comm_, size_, 2 * slot, gather_of_);
  start_window(gather_win_, comm_, gather_of_[static_cast<size_t>(rank_)], 2, slot);
}

NodeMailbox::~NodeMailbox() {
  if (std::uncaught_exceptions() > 0) return;
  free_areas();
  end_window(gather_win_, comm_);
}

void NodeMailbox::all_gather(const void* mine, void* all) {
  const uint64_t n = ++gathers_;
  const size_t slot = kLine + round_up(record_bytes_), half = (n & 1) * slot;
  std::byte* own = gather_of_[static_cast<size_t>(rank_)] + half;
  std::memcpy(own + kLine, mine, record_bytes_);
  counter_at(own).store(n, std::memory_order_release);
  for (int r = 0; r < size_; ++r) {
    std::byte* theirs = gather_of_[static_cast<size_t>(r)] + half;
    // A rank is at most one gather ahead: it needs this one's records of every rank first.
    wait_until([&] { return counter_at(theirs).load(std::memory_order_acquire) >= n; }, spins_);
    std::memcpy(static_cast<std::byte*>(all) + static_cast<size_t>(r) * record_bytes_, theirs + kLine, record_bytes_);
  }
}

void NodeMailbox::reserve_areas(size_t bytes) {
  unsigned long long need = round_up(bytes);
  MPI_Allreduce(MPI_IN_PLACE, &need, 1, MPI_UNSIGNED_LONG_LONG, MPI_MAX, comm_);
  if (area_win_ != MPI_WIN_NULL && need <= area_bytes_) return;
  free_areas();
  // Headroom, so that a growing pile does not reallocate at every rebuild.
  area_bytes_ = round_up(static_cast<size_t>(need) + static_cast<size_t>(need) / 2);
  const size_t header = static_cast<size_t>(size_) * kLine;
  area_win_ = allocate_shared(comm_, size_, header + 2 * static_cast<size_t>(size_) * area_bytes_, areas_of_);
  start_window(area_win_, comm_, areas_of_[static_cast<size_t>(rank_)], static_cast<size_t>(size_), kLine);
  round_ = 0;
}

void NodeMailbox::free_areas() {
  end_window(area_win_, comm_);
  areas_of_.clear();
}

std::byte* NodeMailbox::area(int from, int to) {
  const size_t header = static_cast<size_t>(size_) * kLine;
  return areas_of_[static_cast<size_t>(from)] + header + (static_cast<size_t>(to) * 2 + (round_ & 1)) * area_bytes_;
}

void NodeMailbox::post(int rank) {
  counter_at(areas_of_[static_cast<size_t>(rank_)] + static_cast<size_t>(rank) * kLine)
      .store(round_, std::memory_order_release);
}

const std::byte* NodeMailbox::wait_from(int rank) {
  Counter& posted = counter_at(areas_of_[static_cast<size_t>(rank)] + static_cast<size_t>(rank_) * kLine);
  wait_until([&] { return posted.load(std::memory_order_acquire) >= round_; }, spins_);
  return area(rank, rank_);
}

}  // namespace granpack
