// P1 and P2 pouring: insertion rate, velocities of a fall from Z, the rising region.
#include <gtest/gtest.h>

#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <set>

#include "campaign_helpers.hpp"
#include "core/snapshot.hpp"
#include "protocols/runner.hpp"

namespace granpack {
namespace {

std::string pour_campaign(const std::string& mode, int count, double height, double extra_rise = -1) {
  std::string rise = extra_rise >= 0 ? ", \"rise_velocity\": " + std::to_string(extra_rise) : "";
  return R"({"name":"t","container":{"radius":6.0},"phases":[{"type":"pour","mode":")" + mode + R"(","count":)" +
         std::to_string(count) + R"(,"height":)" + std::to_string(height) + R"(,"fill_fraction":0.13)" + rise + "}]}";
}

TEST(PourFixed, InsertsMPerIntervalWithTheVelocityOfAFallFromZ) {
  test::Driver d(test::campaign_from(pour_campaign("fixed", 200, 40.0)));
  const double Z = 40.0, R_ins = 5.0;
  const double M = 0.13 * M_PI * R_ins * R_ins * 1.0 / (M_PI / 6.0);  // phi_i V_region / V_particle
  std::vector<std::pair<int64_t, size_t>> counts;                     // (step, particles) at each insertion
  size_t last = 0;
  bool velocities_checked = false;
  d.run_phase(0, 100000000, [&] {
    const auto& p = d.sim.particles();
    if (p.size() != last) {
      counts.emplace_back(d.sim.step_count(), p.size());
      last = p.size();
    }
  });
  // Velocities of the first group right after insertion: checked on a fresh driver.
  {
    test::Driver e(test::campaign_from(pour_campaign("fixed", 200, 40.0)));
    auto& ph = *e.campaign.phases[0];
    ph.begin(e.ctx);
    ph.before_step(e.ctx);
    const auto& p = e.sim.particles();
    ASSERT_GT(p.size(), 0u);
    for (size_t k = 0; k < p.size(); ++k) {
      const Vec3 x = p.position[k], v = p.velocity[k];
      EXPECT_GE(x.z, Z - 1.0 - 1e-12);
      EXPECT_LE(x.z, Z + 1e-12);
      EXPECT_LE(std::hypot(x.x, x.y), R_ins + 1e-12);
      EXPECT_DOUBLE_EQ(v.z, -std::sqrt(2.0 * (Z - x.z)));
      EXPECT_EQ(v.x, 0.0);
      EXPECT_EQ(v.y, 0.0);
      for (size_t j = 0; j < k; ++j) EXPECT_GE(norm(x - p.position[j]), 1.0);  // non-overlapping
    }
    velocities_checked = true;
  }
  EXPECT_TRUE(velocities_checked);
  EXPECT_EQ(d.sim.particles().size(), 200u);
  // Groups every sqrt(2) tau: about M each, M on average.
  ASSERT_GE(counts.size(), 3u);
  const double interval_steps = std::sqrt(2.0) / 1e-4;
  size_t prev = 0;
  for (size_t g = 0; g + 1 < counts.size(); ++g) {
    const auto added = static_cast<double>(counts[g].second - prev);
    EXPECT_NEAR(added, M, 1.0) << "group " << g;
    prev = counts[g].second;
    if (g > 0) {
      EXPECT_NEAR(counts[g].first - counts[g - 1].first, interval_steps, 1.0);
    }
  }
}

TEST(PourRising, RegionRisesAtTheRiseVelocity) {
  double top_first = -1, top_last = -1;
  int64_t step_first = 0, step_last = 0;
  // Replay: the region top at group g is Z0 + v (g interval); check the newest particles.
  test::Driver e(test::campaign_from(pour_campaign("rising", 120, 10.0, 0.5)));
  auto& ph = *e.campaign.phases[0];
  ph.begin(e.ctx);
  size_t seen = 0;
  for (int64_t s = 0; s < 200000 && !ph.done(e.ctx); ++s) {
    ph.before_step(e.ctx);
    const auto& p = e.sim.particles();
    if (p.size() > seen) {
      double zmax = -1;
      for (size_t k = 0; k < p.size(); ++k)
        if (p.id[k] > static_cast<int64_t>(seen)) zmax = std::max(zmax, p.position[k].z);
      const double top = 10.0 + 0.5 * e.sim.time();
      EXPECT_LE(zmax, top + 1e-9);
      EXPECT_GE(zmax, top - 1.0);
      if (top_first < 0) top_first = top, step_first = e.sim.step_count();
      top_last = top, step_last = e.sim.step_count();
      seen = p.size();
    }
    if (ph.done(e.ctx)) break;
    e.sim.step();
  }
  ASSERT_GT(step_last, step_first);
  EXPECT_NEAR((top_last - top_first) / ((step_last - step_first) * 1e-4), 0.5, 1e-9);
  EXPECT_EQ(e.sim.particles().size(), 120u);
}

TEST(PourFixed, SameSeedSameResultOnOneAndTwoThreads) {
  auto run = [](int threads) {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
    tbb::task_arena arena(threads);
    std::vector<Vec3> out;
    arena.execute([&] {
      test::Driver d(test::campaign_from(pour_campaign("fixed", 150, 30.0)));
      d.run_phase(0);
      d.sim.step(3000);
      const auto p = d.sim.particles();
      std::vector<std::pair<int64_t, Vec3>> byid;
      for (size_t k = 0; k < p.size(); ++k) byid.emplace_back(p.id[k], p.position[k]);
      std::sort(byid.begin(), byid.end(), [](auto& a, auto& b) { return a.first < b.first; });
      for (auto& [id, x] : byid) out.push_back(x);
    });
    return out;
  };
  const auto a = run(1), b = run(2);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(Vec3)), 0);
}

// A measure right after a pour (whose last group was inserted but not yet stepped)
// records every contact of the snapshot's particles: each overlapping pair and each
// sphere over the side wall or the base, brute force over the positions, and no other.
TEST(PourFixed, AMeasureRightAfterThePourRecordsEveryContact) {
  const std::string dir = (std::filesystem::temp_directory_path() / "granpack-pour-measure-test").string();
  std::filesystem::remove_all(dir);
  auto c = test::campaign_from(R"({"name":"pm","seed":2,"container":{"radius":3.0},
    "phases":[{"type":"pour","mode":"fixed","count":100,"height":8.0,"fill_fraction":0.06},
              {"type":"measure","name":"m","plots":"none"}],"checkpoint":{"every_steps":0}})");
  RunOptions o;
  o.out_dir = dir;
  ASSERT_EQ(run_campaign(c, o), 0);
  const Snapshot s = read_snapshot(dir + "/snapshots/m.h5");
  const ParticleStore& p = s.particles;
  ASSERT_EQ(p.size(), 100u);
  std::set<std::pair<int64_t, int64_t>> recorded, expected;
  for (const ContactRecord& r : s.contacts) recorded.insert({r.i, r.j});
  const double radius = 3.0;
  size_t walls = 0;
  for (size_t a = 0; a < p.size(); ++a) {
    const double r = 0.5 * p.diameter[a];
    if (std::hypot(p.position[a].x, p.position[a].y) + r > radius) expected.insert({p.id[a], kSideWallId}), ++walls;
    if (p.position[a].z - r < 0.0) expected.insert({p.id[a], kBaseId}), ++walls;
    for (size_t b = 0; b < p.size(); ++b)
      if (p.id[a] < p.id[b] && norm(p.position[a] - p.position[b]) < 0.5 * (p.diameter[a] + p.diameter[b]))
        expected.insert({p.id[a], p.id[b]});
  }
  EXPECT_GT(walls, 10u);  // the pile touches both walls
  EXPECT_GT(expected.size(), walls + 10);
  EXPECT_EQ(recorded, expected);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace granpack
