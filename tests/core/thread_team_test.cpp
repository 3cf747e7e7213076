// The thread team of a step's loops: every chunk once, reductions in chunk order,
// errors carried to the caller, helpers that slept still answering, the same results as
// TBB's loops.
#include "core/thread_team.hpp"

#include <gtest/gtest.h>
#include <tbb/task.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace granpack {
namespace {

TEST(ThreadTeam, RunsEveryChunkExactlyOnceForAnySizeAndChunkCount) {
  for (unsigned size : {1u, 2u, 3u, 4u}) {
    ThreadTeam team(size);
    for (unsigned chunks : {1u, 2u, 3u, 7u, 16u, 33u}) {
      for (int job = 0; job < 200; ++job) {
        std::vector<std::atomic<int>> runs(chunks);
        auto fn = [&](unsigned c) { runs[c].fetch_add(1); };
        team.run(chunks, fn);
        for (unsigned c = 0; c < chunks; ++c) ASSERT_EQ(runs[c].load(), 1) << size << " threads, chunk " << c;
      }
    }
  }
}

TEST(ThreadTeam, ParallelPartsCoversTheRangeOnceInContiguousChunks) {
  ThreadTeam team(3);
  TeamScope scope(&team);
  for (size_t n : {size_t{0}, size_t{1}, size_t{63}, size_t{64}, size_t{1000}, size_t{100003}}) {
    std::vector<int> hits(n, 0);
    parallel_parts(tbb::blocked_range<size_t>(0, n, 1024), [&](const tbb::blocked_range<size_t>& r) {
      for (size_t k = r.begin(); k < r.end(); ++k) ++hits[k];
    });
    for (size_t k = 0; k < n; ++k) ASSERT_EQ(hits[k], 1) << "n " << n << ", index " << k;
  }
}

// A loop over a few coarse items (grain below the minimum chunk) is cut into one chunk per
// item, up to the team's limit: the rebuild's dozen chunks of 512 particles run on every
// thread, not as one chunk. Loops with a grain of kMinChunk or more cut as before.
TEST(ThreadTeam, AGrainBelowTheMinimumChunkCutsFinerThanTheMinimum) {
  using team_detail::chunks_for;
  EXPECT_EQ(chunks_for(12, 2), 1u);
  EXPECT_EQ(chunks_for(12, 2, 1), 12u);
  EXPECT_EQ(chunks_for(100, 2, 1), 16u);            // at most kChunksPerThread a thread
  EXPECT_EQ(chunks_for(1000, 2, 4096), chunks_for(1000, 2));
  ThreadTeam team(2);
  TeamScope scope(&team);
  std::vector<int> hits(12, 0);
  std::atomic<int> calls{0};
  parallel_parts(tbb::blocked_range<size_t>(0, 12, 1), [&](const tbb::blocked_range<size_t>& r) {
    ++calls;
    for (size_t k = r.begin(); k < r.end(); ++k) ++hits[k];
  });
  EXPECT_EQ(calls.load(), 12);
  for (size_t k = 0; k < hits.size(); ++k) EXPECT_EQ(hits[k], 1) << k;
}

// A join that does not commute (concatenation): the team's result is the chunks' in
// order, whoever ran them, and equals one pass over the whole range.
TEST(ThreadTeam, ReductionsJoinInChunkOrder) {
  const size_t n = 5000;
  auto body = [](const tbb::blocked_range<size_t>& r, std::vector<size_t> acc) {
    for (size_t k = r.begin(); k < r.end(); ++k) acc.push_back(k);
    return acc;
  };
  auto join = [](std::vector<size_t> a, const std::vector<size_t>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  };
  std::vector<size_t> expected(n);
  std::iota(expected.begin(), expected.end(), size_t{0});
  for (unsigned size : {2u, 4u}) {
    ThreadTeam team(size);
    TeamScope scope(&team);
    for (int rep = 0; rep < 50; ++rep)
      ASSERT_EQ(reduce_parts(tbb::blocked_range<size_t>(0, n, 256), std::vector<size_t>{}, body, join), expected);
  }
}

TEST(ThreadTeam, AnErrorInAChunkReachesTheCallerAndTheTeamGoesOn) {
  ThreadTeam team(2);
  auto failing = [](unsigned c) {
    if (c == 5) throw std::runtime_error("chunk 5 failed");
  };
  EXPECT_THROW(team.run(8, failing), std::runtime_error);
  std::atomic<int> runs{0};
  auto counting = [&](unsigned) { runs.fetch_add(1); };
  team.run(8, counting);
  EXPECT_EQ(runs.load(), 8);
}

TEST(ThreadTeam, ALoopInsideAChunkRunsInlineOnItsThread) {
  ThreadTeam team(2);
  TeamScope scope(&team);
  std::atomic<int> nested_off_thread{0};
  parallel_parts(tbb::blocked_range<size_t>(0, 4096), [&](const tbb::blocked_range<size_t>&) {
    EXPECT_TRUE(ThreadTeam::inside_chunk());
    const auto me = std::this_thread::get_id();
    parallel_parts(tbb::blocked_range<size_t>(0, 4096), [&](const tbb::blocked_range<size_t>&) {
      if (std::this_thread::get_id() != me) nested_off_thread.fetch_add(1);
    });
  });
  EXPECT_EQ(nested_off_thread.load(), 0);
  EXPECT_FALSE(ThreadTeam::inside_chunk());
}

// Helpers sleep after a short idle spin; a job after a pause wakes them, and the helpers
// do run chunks (not the caller alone).
TEST(ThreadTeam, HelpersThatSleptWakeForTheNextJob) {
  ThreadTeam team(2);
  for (int job = 0; job < 5; ++job) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));  // well past the idle spin
    std::vector<std::thread::id> by(64);
    auto fn = [&](unsigned c) {
      by[c] = std::this_thread::get_id();
      std::this_thread::sleep_for(std::chrono::milliseconds(1));  // 64 ms: time for a woken helper
    };
    team.run(64, fn);
    bool helper_ran = false;
    for (const auto& id : by) helper_ran = helper_ran || id != std::this_thread::get_id();
    EXPECT_TRUE(helper_ran) << "job " << job;
  }
}

TEST(ThreadTeam, TheTeamAndTbbGiveTheSameReduction) {
  std::vector<double> x(20000);
  for (size_t k = 0; k < x.size(); ++k) x[k] = std::sin(0.37 * static_cast<double>(k));
  auto body = [&](const tbb::blocked_range<size_t>& r, double m) {
    for (size_t k = r.begin(); k < r.end(); ++k) m = std::max(m, x[k]);
    return m;
  };
  auto join = [](double a, double b) { return std::max(a, b); };
  const double tbb_max = reduce_parts(tbb::blocked_range<size_t>(0, x.size(), 1024), -1e300, body, join);
  ThreadTeam team(2);
  TeamScope scope(&team);
  EXPECT_EQ(reduce_parts(tbb::blocked_range<size_t>(0, x.size(), 1024), -1e300, body, join), tbb_max);
}

// In an arena of one thread and without a team a loop is one call of its body, over the
// whole range, on the calling thread, and outside any task of TBB's (the body sees the
// caller's task context: through parallel_for or parallel_reduce it would run in theirs).
TEST(ThreadTeam, OnOneThreadALoopIsOneCallOverTheWholeRangeWithoutATask) {
  tbb::task_arena one(1);
  one.execute([] {
    const auto me = std::this_thread::get_id();
    const auto* caller_context = tbb::task::current_context();
    std::vector<std::pair<size_t, size_t>> calls;
    parallel_parts(tbb::blocked_range<size_t>(3, 50000, 16), [&](const tbb::blocked_range<size_t>& r) {
      EXPECT_EQ(std::this_thread::get_id(), me);
      EXPECT_EQ(tbb::task::current_context(), caller_context);
      calls.emplace_back(r.begin(), r.end());
    });
    ASSERT_EQ(calls.size(), 1u);
    EXPECT_EQ(calls[0], std::make_pair(size_t{3}, size_t{50000}));
    int bodies = 0;
    const size_t n = reduce_parts(
        tbb::blocked_range<size_t>(0, 40000, 16), size_t{0},
        [&](const tbb::blocked_range<size_t>& r, size_t acc) {
          ++bodies;
          EXPECT_EQ(tbb::task::current_context(), caller_context);
          return acc + r.size();
        },
        [](size_t a, size_t b) { return a + b; });
    EXPECT_EQ(n, 40000u);
    EXPECT_EQ(bodies, 1);
  });
}

TEST(ThreadTeam, RefusesSizesOutsideItsRange) {
  EXPECT_THROW(ThreadTeam(0), std::invalid_argument);
  EXPECT_THROW(ThreadTeam(ThreadTeam::kMaxSize + 1), std::invalid_argument);
}

}  // namespace
}  // namespace granpack
