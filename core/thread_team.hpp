#pragma once
// A fixed team of threads for the data-parallel loops of a time step, and the two loops
// the kernels are written with (parallel_parts, reduce_parts).
//
// Why not TBB's loops alone: a step of a small pack is a chain of short stages (a few
// microseconds each for 2,000 spheres), and a TBB worker between two of them yields to
// the system and wakes again, which on a virtual machine costs more than the stage
// (2 threads ran 2,000 spheres at 0.8 of 1 thread's rate, docs/BENCHMARKS.md). A team
// keeps its helpers spinning between the stages of a run of steps, gives each thread the
// same block of every loop first (each particle's data stays in one core's cache) and
// what is left to whoever is free, and combines reductions in chunk order. The helpers
// sleep after a short idle spin, so a phase of I/O or a rebuild on TBB's threads does
// not compete with them for long.
//
// The loops run on the team set for the calling thread (TeamScope), else on TBB with the
// static partitioner, as before, or in the calling thread at once where its arena has one
// thread (TBB's task for a loop costs more than the loop of a small pack: a 1,000-sphere
// pour spent 3.7 % of its samples in TBB on one thread per rank, docs/BENCHMARKS.md). No
// result depends on which: each particle's sums are fixed-order and every reduction the
// kernels make is exact or a maximum.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <exception>
#include <thread>
#include <vector>

namespace granpack {

class ThreadTeam {
 public:
  static constexpr unsigned kMaxSize = 64;      // threads
  static constexpr unsigned kMaxChunks = 4095;  // of one loop
  // size threads in all: the caller of run() and size - 1 helpers (1..kMaxSize).
  explicit ThreadTeam(unsigned size);
  ~ThreadTeam();
  ThreadTeam(const ThreadTeam&) = delete;
  ThreadTeam& operator=(const ThreadTeam&) = delete;

  unsigned size() const { return size_; }
  // Runs fn(chunk) once for every chunk in [0, chunks), on the caller and the helpers:
  // thread t first takes the chunks of its own block (the t-th of size() contiguous
  // blocks, from the front), then takes what is left of the others' blocks from their
  // back. A thread keeps its particles from stage to stage, and a slower core or a
  // costlier part of the pack (a pile under free-falling spheres) is evened out. Returns
  // when every chunk is done (the caller never waits for a helper that has not started:
  // on a busy machine it does their share); rethrows the first exception of a chunk.
  template <class Fn>
  void run(unsigned chunks, Fn& fn) {
    run_erased(chunks, &fn, [](void* f, unsigned chunk) { (*static_cast<Fn*>(f))(chunk); });
  }

  // The team of the calling thread's loops (null: TBB's).
  static ThreadTeam* current();
  // Whether the calling thread runs a chunk of a team's loop (a loop inside runs inline).
  static bool inside_chunk();

 private:
  using Trampoline = void (*)(void*, unsigned);
  void run_erased(unsigned chunks, void* fn, Trampoline call);
  void helper_loop(unsigned index);

  // A block of chunks: the job's tag and [front, back) packed in one word, claimed from
  // either end; a claim succeeds only for the job whose tag the claimer saw, so a helper
  // that wakes late cannot take a chunk of the next job for the last.
  struct alignas(64) Block {
    std::atomic<uint64_t> range{0};
  };
  static bool claim(Block& b, uint64_t tag, bool from_front, unsigned& chunk);
  void take_chunks(unsigned thread, uint64_t tag) noexcept;

  unsigned size_;
  std::vector<std::thread> helpers_;
  std::array<Block, kMaxSize> blocks_;
  // The published job, read by a thread after its claim on a block tagged with the job.
  std::atomic<void*> fn_{nullptr};
  std::atomic<Trampoline> call_{nullptr};
  std::exception_ptr error_;
  std::atomic<bool> failed_{false};
  alignas(64) std::atomic<uint64_t> epoch_{0};
  alignas(64) std::atomic<unsigned> done_{0};
  alignas(64) std::atomic<unsigned> sleeping_{0};
  std::atomic<bool> stop_{false};
};

// Sets the team of the calling thread's loops for its lifetime (null: none).
class TeamScope {
 public:
  explicit TeamScope(ThreadTeam* team);
  ~TeamScope();
  TeamScope(const TeamScope&) = delete;
  TeamScope& operator=(const TeamScope&) = delete;

 private:
  ThreadTeam* previous_;
};

namespace team_detail {
// Chunks of a loop of n iterations on a team of `size`: kChunksPerThread per thread, none
// smaller than kMinChunk iterations, or than the loop's grain where that is smaller (a
// loop over a dozen coarse items, as the rebuild's chunks of 512 particles, with grain
// 1). Depends on n, the grain and the size only, so every loop over the particles cuts
// them at the same places.
constexpr size_t kMinChunk = 64;
constexpr unsigned kChunksPerThread = 8;
inline unsigned chunks_for(size_t n, unsigned size, size_t grain = kMinChunk) {
  const size_t least = std::clamp<size_t>(grain, 1, kMinChunk);
  return static_cast<unsigned>(std::clamp<size_t>(n / least, 1, size_t{kChunksPerThread} * size));
}
inline size_t chunk_begin(size_t lo, size_t n, unsigned chunk, unsigned chunks) { return lo + n * chunk / chunks; }
}  // namespace team_detail

// body(const tbb::blocked_range<size_t>&) over contiguous chunks of `range`.
template <class Body>
void parallel_parts(const tbb::blocked_range<size_t>& range, const Body& body) {
  if (ThreadTeam::inside_chunk()) {
    body(range);
    return;
  }
  ThreadTeam* team = ThreadTeam::current();
  if (!team) {
    if (tbb::this_task_arena::max_concurrency() == 1)
      body(range);
    else
      tbb::parallel_for(range, body, tbb::static_partitioner());
    return;
  }
  const size_t lo = range.begin(), n = range.size();
  const unsigned chunks = team_detail::chunks_for(n, team->size(), range.grainsize());
  auto chunk = [&](unsigned c) {
    const size_t b = team_detail::chunk_begin(lo, n, c, chunks), e = team_detail::chunk_begin(lo, n, c + 1, chunks);
    if (b < e) body(tbb::blocked_range<size_t>(b, e));
  };
  team->run(chunks, chunk);
}

// body(range, T acc) -> T over contiguous chunks of `range`, joined in chunk order.
template <class T, class Body, class Join>
T reduce_parts(const tbb::blocked_range<size_t>& range, const T& identity, const Body& body, const Join& join) {
  if (ThreadTeam::inside_chunk()) return body(range, identity);
  ThreadTeam* team = ThreadTeam::current();
  if (!team) {
    if (tbb::this_task_arena::max_concurrency() == 1) return body(range, identity);
    return tbb::parallel_reduce(range, identity, body, join, tbb::static_partitioner());
  }
  const size_t lo = range.begin(), n = range.size();
  const unsigned chunks = team_detail::chunks_for(n, team->size(), range.grainsize());
  std::vector<T> partial(chunks, identity);
  auto chunk = [&](unsigned c) {
    const size_t b = team_detail::chunk_begin(lo, n, c, chunks), e = team_detail::chunk_begin(lo, n, c + 1, chunks);
    if (b < e) partial[c] = body(tbb::blocked_range<size_t>(b, e), identity);
  };
  team->run(chunks, chunk);
  T out = partial[0];
  for (unsigned c = 1; c < chunks; ++c) out = join(out, partial[c]);
  return out;
}

}  // namespace granpack
