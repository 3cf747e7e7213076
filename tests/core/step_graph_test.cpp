// The step graph orders stages by their data, and a scene assembles only what it needs.
#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>

#include "core/simulation.hpp"
#include "core/step_graph.hpp"
#include "core/tick_clock.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

// The stage timers' clock against steady_clock over the same span: its ticks, at its
// calibrated rate, give the seconds within the span (which brackets them) and not far
// below (a wrong rate, such as nanoseconds taken for ticks of a 3 GHz counter, is off
// by 3x); and it never runs backwards.
TEST(TickClock, TicksAtItsRateGiveTheSecondsOfSteadyClock) {
  using Clock = std::chrono::steady_clock;
  for (int round = 0; round < 3; ++round) {
    const Clock::time_point t0 = Clock::now();
    const uint64_t c0 = TickClock::now();
    uint64_t last = c0;
    while (Clock::now() - t0 < std::chrono::milliseconds(30)) {
      const uint64_t c = TickClock::now();
      ASSERT_GE(c, last);
      last = c;
    }
    const uint64_t c1 = TickClock::now();
    const double steady = std::chrono::duration<double>(Clock::now() - t0).count();
    const double ticks = TickClock::seconds(c1 - c0);
    EXPECT_LE(ticks, steady * 1.01) << "round " << round;
    EXPECT_GE(ticks, steady * 0.5) << "round " << round;
  }
}

// A stage's seconds are its own: one that sleeps 20 ms is timed at 20 ms or more, the
// quick one after it at less (each stage's end is the next one's start).
TEST(StepGraph, TimesEachStageApart) {
  StepGraph g;
  g.add({"slow", {}, {}, {"a"}, [] { std::this_thread::sleep_for(std::chrono::milliseconds(20)); }});
  g.add({"quick", {"a"}, {}, {"b"}, [] {}});
  tbb::task_arena one(1);
  one.execute([&] { g.run(); });
  double slow = -1.0, quick = -1.0;
  for (const auto& [name, sec] : g.stage_seconds()) (name == "slow" ? slow : quick) = sec;
  EXPECT_GE(slow, 0.019);
  EXPECT_LT(slow, 5.0);
  EXPECT_GE(quick, 0.0);
  EXPECT_LT(quick, 0.019);  // below the slow one's sleep: not charged with it
}

TEST(StepGraph, OrderFollowsDataNotRegistration) {
  StepGraph g;
  std::vector<std::string> ran;
  std::mutex m;
  auto rec = [&](const char* n) {
    return [&, n] {
      std::lock_guard l(m);
      ran.push_back(n);
    };
  };
  g.add({"c", {"b_out"}, {}, {"c_out"}, rec("c")});
  g.add({"b", {"a_out"}, {}, {"b_out"}, rec("b")});
  g.add({"a", {}, {}, {"a_out"}, rec("a")});
  g.compile();
  EXPECT_EQ(g.order(), (std::vector<std::string>{"a", "b", "c"}));
  g.run();
  EXPECT_EQ(ran, (std::vector<std::string>{"a", "b", "c"}));
}

TEST(StepGraph, MissingProducerAndCyclesAreErrors) {
  StepGraph g;
  g.add({"x", {"nothing"}, {}, {"x_out"}, [] {}});
  EXPECT_THROW(g.compile(), std::logic_error);
  StepGraph h;
  h.add({"p", {"q_out"}, {}, {"p_out"}, [] {}});
  h.add({"q", {"p_out"}, {}, {"q_out"}, [] {}});
  EXPECT_THROW(h.compile(), std::logic_error);
}

TEST(StepGraph, IndependentStagesBothRunBeforeTheirConsumer) {
  StepGraph g;
  std::atomic<int> done{0};
  int seen = -1;
  g.add({"left", {}, {}, {"l"}, [&] { ++done; }});
  g.add({"right", {}, {}, {"r"}, [&] { ++done; }});
  g.add({"join", {"l", "r"}, {}, {"j"}, [&] { seen = done.load(); }});
  for (int k = 0; k < 50; ++k) {
    done = 0;
    g.run();
    EXPECT_EQ(seen, 2);
  }
}

TEST(StepGraph, OnOneThreadTheStagesRunInTheListedOrder) {
  StepGraph g;
  std::vector<std::string> ran;
  std::mutex m;  // "drift" and "log" may run at once on two threads
  auto record = [&](const char* name) {
    return [&, name] {
      std::lock_guard lock(m);
      ran.push_back(name);
    };
  };
  g.add({"force", {"x"}, {}, {"f"}, record("force")});
  g.add({"kick", {"f"}, {}, {"v"}, record("kick")});
  g.add({"drift", {}, {}, {"x"}, record("drift")});
  g.add({"log", {}, {}, {"l"}, record("log")});
  tbb::task_arena one(1);
  one.execute([&] {
    for (int k = 0; k < 3; ++k) {
      ran.clear();
      g.run();
      EXPECT_EQ(ran, g.order());
    }
  });
  for (const auto& [name, sec] : g.stage_seconds()) EXPECT_GE(sec, 0.0) << name;
  // On several threads the graph runs them, still after their producers.
  tbb::task_arena two(2);
  two.execute([&] {
    ran.clear();
    g.run();
  });
  ASSERT_EQ(ran.size(), 4u);
  const auto at = [&](const char* n) { return std::find(ran.begin(), ran.end(), n) - ran.begin(); };
  EXPECT_LT(at("drift"), at("force"));
  EXPECT_LT(at("force"), at("kick"));
}

TEST(SceneFeatures, FrictionlessSceneHasNoHistoryAndNoDragStage) {
  SceneConfig frictionless = test::free_scene();
  frictionless.contact.mu = frictionless.contact.mu_wall = 0.0;
  frictionless.container = Container{5.0};
  Simulation a(frictionless, test::store_of({test::sphere(1, {0, 0, 1}), test::sphere(2, {0, 0, 2.1})}));
  a.step(10);
  EXPECT_FALSE(a.particles().has_wall_history());
  EXPECT_TRUE(a.pairs().shear().empty());
  for (const auto& s : a.stage_names()) EXPECT_EQ(s.find("drag"), std::string::npos) << s;

  SceneConfig frictional = frictionless;
  frictional.contact.mu = frictional.contact.mu_wall = 0.5;
  frictional.drag = 0.2;
  Simulation b(frictional, test::store_of({test::sphere(1, {0, 0, 1}), test::sphere(2, {0, 0, 2.1})}));
  b.step(10);
  EXPECT_TRUE(b.particles().has_wall_history());
  EXPECT_EQ(b.pairs().shear().size(), b.pairs().size());
  bool drag = false;
  for (const auto& s : b.stage_names()) drag = drag || s.find("drag") != std::string::npos;
  EXPECT_TRUE(drag);
  EXPECT_LT(a.state_bytes(), b.state_bytes());
}

TEST(SceneFeatures, WallStageOnlyWithAContainer) {
  Simulation a(test::free_scene(), test::store_of({test::sphere(1, {0, 0, 1})}));
  for (const auto& s : a.stage_names()) EXPECT_NE(s, "wall_forces");
  SceneConfig walls = test::free_scene();
  walls.container = Container{4.0};
  Simulation b(walls, test::store_of({test::sphere(1, {0, 0, 1})}));
  const auto names = b.stage_names();
  EXPECT_NE(std::find(names.begin(), names.end(), "wall_forces"), names.end());
}

}  // namespace
}  // namespace granpack
