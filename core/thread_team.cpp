#include "core/thread_team.hpp"

#include <chrono>
#include <stdexcept>
#include <string>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define GRANPACK_PAUSE() _mm_pause()
#else
#define GRANPACK_PAUSE() std::this_thread::yield()
#endif

namespace granpack {

namespace {

thread_local ThreadTeam* current_team = nullptr;
thread_local bool in_chunk = false;

// How long a helper spins for the next job before it sleeps, and the caller for the
// helpers before it yields its core: long enough to span the gap between two stages or
// two steps (microseconds), short enough that an idle team soon leaves the cores.
constexpr auto kHelperSpin = std::chrono::microseconds(200);
constexpr auto kCallerSpin = std::chrono::microseconds(50);

template <class Done>
void spin_until(Done done, std::chrono::microseconds budget) {
  const auto start = std::chrono::steady_clock::now();
  for (unsigned k = 0; !done(); ++k) {
    GRANPACK_PAUSE();
    if ((k & 255) == 255 && std::chrono::steady_clock::now() - start > budget) {
      while (!done()) std::this_thread::yield();
      return;
    }
  }
}

// A block's word: the job's tag (40 bits of its epoch), front and back (12 bits each).
constexpr uint64_t kTagMask = (uint64_t{1} << 40) - 1;
uint64_t pack(uint64_t tag, uint64_t front, uint64_t back) { return (tag << 24) | (front << 12) | back; }

}  // namespace

ThreadTeam::ThreadTeam(unsigned size) : size_(size) {
  if (size < 1 || size > kMaxSize)
    throw std::invalid_argument("a thread team has 1 to " + std::to_string(kMaxSize) + " threads, not " +
                                std::to_string(size));
  helpers_.reserve(size - 1);
  for (unsigned t = 1; t < size; ++t) helpers_.emplace_back([this, t] { helper_loop(t); });
}

ThreadTeam::~ThreadTeam() {
  stop_.store(true);
  epoch_.fetch_add(1);
  epoch_.notify_all();
  for (auto& h : helpers_) h.join();
}

ThreadTeam* ThreadTeam::current() { return current_team; }
bool ThreadTeam::inside_chunk() { return in_chunk; }

bool ThreadTeam::claim(Block& b, uint64_t tag, bool from_front, unsigned& chunk) {
  uint64_t r = b.range.load(std::memory_order_acquire);
  for (;;) {
    const uint64_t front = (r >> 12) & 0xfff, back = r & 0xfff;
    if ((r >> 24) != tag || front >= back) return false;
    const uint64_t next = from_front ? pack(tag, front + 1, back) : pack(tag, front, back - 1);
    if (b.range.compare_exchange_weak(r, next, std::memory_order_acq_rel, std::memory_order_acquire)) {
      chunk = static_cast<unsigned>(from_front ? front : back - 1);
      return true;
    }
  }
}

void ThreadTeam::take_chunks(unsigned thread, uint64_t tag) noexcept {
  auto run = [&](unsigned chunk) {
    // The job is still the tagged one: its chunk was unclaimed until now.
    void* fn = fn_.load(std::memory_order_acquire);
    const Trampoline call = call_.load(std::memory_order_acquire);
    in_chunk = true;
    try {
      call(fn, chunk);
    } catch (...) {
      if (!failed_.exchange(true)) error_ = std::current_exception();
    }
    in_chunk = false;
  };
  // Counted once at the end: a count per chunk would move the counter's cache line
  // between the cores at every chunk.
  unsigned chunk = 0, ran = 0;
  for (; claim(blocks_[thread], tag, true, chunk); ++ran) run(chunk);
  for (unsigned s = 1; s < size_; ++s) {
    Block& other = blocks_[(thread + s) % size_];
    for (; claim(other, tag, false, chunk); ++ran) run(chunk);
  }
  if (ran > 0) done_.fetch_add(ran, std::memory_order_acq_rel);
}

void ThreadTeam::run_erased(unsigned chunks, void* fn, Trampoline call) {
  if (chunks <= 1 || helpers_.empty()) {
    for (unsigned c = 0; c < chunks; ++c) call(fn, c);
    return;
  }
  if (chunks > kMaxChunks) throw std::logic_error("a team loop of more than 4095 chunks");
  const uint64_t tag = (epoch_.load(std::memory_order_relaxed) + 1) & kTagMask;
  done_.store(0, std::memory_order_relaxed);
  failed_.store(false, std::memory_order_relaxed);
  fn_.store(fn, std::memory_order_relaxed);
  call_.store(call, std::memory_order_relaxed);
  for (unsigned t = 0; t < size_; ++t)  // release: a claim on the block sees the job
    blocks_[t].range.store(pack(tag, uint64_t{chunks} * t / size_, uint64_t{chunks} * (t + 1) / size_),
                           std::memory_order_release);
  epoch_.fetch_add(1, std::memory_order_seq_cst);
  if (sleeping_.load(std::memory_order_seq_cst) > 0) epoch_.notify_all();
  take_chunks(0, tag);
  // Every chunk is claimed; wait for those still running on a helper.
  spin_until([&] { return done_.load(std::memory_order_acquire) == chunks; }, kCallerSpin);
  if (failed_.load(std::memory_order_acquire)) std::rethrow_exception(error_);
}

void ThreadTeam::helper_loop(unsigned index) {
  uint64_t seen = 0;
  for (;;) {
    const auto start = std::chrono::steady_clock::now();
    uint64_t e = epoch_.load(std::memory_order_acquire);
    for (unsigned k = 0; e == seen; ++k) {
      GRANPACK_PAUSE();
      e = epoch_.load(std::memory_order_acquire);
      if (e == seen && (k & 255) == 255 && std::chrono::steady_clock::now() - start > kHelperSpin) {
        // Sleep until the next job. Counted before the last look at the epoch, so that a
        // caller publishing meanwhile either is seen here or sees the sleeper and wakes it.
        sleeping_.fetch_add(1, std::memory_order_seq_cst);
        while ((e = epoch_.load(std::memory_order_seq_cst)) == seen) epoch_.wait(seen, std::memory_order_seq_cst);
        sleeping_.fetch_sub(1, std::memory_order_seq_cst);
      }
    }
    seen = e;
    if (stop_.load(std::memory_order_acquire)) return;
    take_chunks(index, e & kTagMask);
  }
}

TeamScope::TeamScope(ThreadTeam* team) : previous_(current_team) { current_team = team; }
TeamScope::~TeamScope() { current_team = previous_; }

}  // namespace granpack
