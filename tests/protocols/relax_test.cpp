// relax stops at its threshold or at its time limit; the rough base is a packed frozen
// layer that covers the floor.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>

#include "analysis/geometry.hpp"
#include "campaign_helpers.hpp"
#include "core/snapshot.hpp"
#include "protocols/runner.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

const char* kSmallPour = R"({"name":"r","container":{"radius":3.0},"phases":[
  {"type":"pour","mode":"fixed","count":60,"height":12.0,"fill_fraction":0.3},
  {"type":"relax","ke_per_particle":1e-6,"max_time":100.0}]})";

TEST(Relax, StopsAtTheFirstStepBelowTheThreshold) {
  test::Driver d(test::campaign_from(kSmallPour));
  d.run_phase(0);
  std::vector<double> ke;
  d.run_phase(1, 100000000, [&] { ke.push_back(d.sim.kinetic_energy_per_particle()); });
  EXPECT_TRUE(d.last_result.extra["reached_threshold"].get<bool>());
  ASSERT_GE(ke.size(), 2u);
  EXPECT_LT(ke.back(), 1e-6);
  EXPECT_GE(ke[ke.size() - 2], 1e-6);  // the step before was still above: it stopped at once
  EXPECT_FALSE(d.last_result.relax_timed_out);
}

TEST(Relax, CheckedEveryNStepsStopsAtTheFirstCheckBelowTheThreshold) {
  // The same pour relaxed twice: checked every step, and every 1000 steps (the physics
  // the same, so the first check below the threshold is the first multiple of 1000 at or
  // after the every-step stop where the energy is below it).
  test::Driver every(test::campaign_from(kSmallPour));
  every.run_phase(0);
  const int64_t start = every.sim.step_count();
  std::vector<double> ke;
  const int64_t steps = every.run_phase(1, 100000000, [&] { ke.push_back(every.sim.kinetic_energy_per_particle()); });
  ASSERT_TRUE(every.last_result.extra["reached_threshold"].get<bool>());

  std::string c = kSmallPour;
  c.replace(c.find("\"max_time\":100.0"), 16, "\"max_time\":100.0,\"check_every_steps\":1000");
  test::Driver sparse(test::campaign_from(c));
  sparse.run_phase(0);
  ASSERT_EQ(sparse.sim.step_count(), start);
  const int64_t sparse_steps = sparse.run_phase(1, 100000000, [&] {
    const int64_t k = sparse.sim.step_count() - start;  // steps into the relax
    if (k > steps) ke.push_back(sparse.sim.kinetic_energy_per_particle());
  });
  EXPECT_TRUE(sparse.last_result.extra["reached_threshold"].get<bool>());
  EXPECT_EQ(sparse_steps % 1000, 0);
  EXPECT_GE(sparse_steps, steps);
  ASSERT_GE(ke.size(), static_cast<size_t>(sparse_steps));
  EXPECT_LT(ke[sparse_steps - 1], 1e-6);
  for (int64_t check = 1000; check < sparse_steps; check += 1000)  // the checks before were above
    EXPECT_GE(ke[check - 1], 1e-6) << "step " << check;
  EXPECT_DOUBLE_EQ(sparse.last_result.extra["ke_per_particle"].get<double>(), ke[sparse_steps - 1]);
}

TEST(TimeLeft, PourFollowsItsScheduleAndRelaxGuessesFromTheDecay) {
  test::Driver d(test::campaign_from(kSmallPour));
  Phase& pour = *d.campaign.phases[0];
  pour.begin(d.ctx);
  const auto at_start = pour.time_left(d.ctx);
  ASSERT_TRUE(at_start.has_value());
  EXPECT_FALSE(at_start->guess);
  // The pour's simulated time is its schedule: the last group's insertion time.
  const int64_t steps = d.run_phase(0);
  const double taken = static_cast<double>(steps) * d.campaign.timestep;
  EXPECT_NEAR(at_start->tau, taken, 1e-3);
  EXPECT_EQ(pour.time_left(d.ctx)->tau, 0.0);
  // Relax: a guess, bounded by the time limit, falling as the pack comes to rest.
  Phase& relax = *d.campaign.phases[1];
  std::vector<double> guesses;
  int64_t k = 0;
  d.run_phase(1, 100000000, [&] {
    if (++k % 20000 == 0) {
      const auto t = relax.time_left(d.ctx);
      ASSERT_TRUE(t.has_value());
      EXPECT_TRUE(t->guess);
      EXPECT_LE(t->tau, 100.0);
      guesses.push_back(t->tau);
    }
  });
  ASSERT_GE(guesses.size(), 3u);
  EXPECT_LT(guesses.back(), guesses.front());
}

TEST(Relax, ReportsItsTimeLimit) {
  std::string c = kSmallPour;
  c.replace(c.find("\"max_time\":100.0"), 16, "\"max_time\":0.5");
  test::Driver d(test::campaign_from(c));
  d.run_phase(0);
  const int64_t steps = d.run_phase(1);
  EXPECT_EQ(steps, 5000);
  EXPECT_TRUE(d.last_result.relax_timed_out);
  ASSERT_FALSE(d.notes.empty());
  EXPECT_NE(d.notes.back().find("time limit"), std::string::npos);
}

TEST(RoughBase, FrozenLayerOfTheRoughHeightThatNeverMoves) {
  const std::string dir = (fs::temp_directory_path() / "granpack-rough-test").string();
  fs::remove_all(dir);
  auto c = test::campaign_from(R"({"name":"rb","seed":3,"container":{"radius":4.0,"base":"rough","rough_height":2.0},
    "phases":[{"type":"pour","mode":"fixed","count":80,"height":15.0,"fill_fraction":0.3},
              {"type":"run","steps":30000},{"type":"measure","name":"m","plots":"none"}],
    "checkpoint":{"every_steps":0}})");
  RunOptions o;
  o.out_dir = dir;
  ASSERT_EQ(run_campaign(c, o), 0);
  const auto s = read_snapshot(dir + "/snapshots/m.h5");
  // Re-generate the layer's initial positions from the seed: a second run, zero steps.
  auto c0 = test::campaign_from(R"({"name":"rb","seed":3,"container":{"radius":4.0,"base":"rough","rough_height":2.0},
    "phases":[{"type":"measure","name":"m","plots":"none"}],"checkpoint":{"every_steps":0}})");
  RunOptions o0;
  o0.out_dir = dir + "-0";
  ASSERT_EQ(run_campaign(c0, o0), 0);
  const auto s0 = read_snapshot(dir + "-0/snapshots/m.h5");
  size_t frozen = 0;
  double top = 0;
  for (size_t k = 0; k < s0.particles.size(); ++k) {
    ASSERT_TRUE(s0.particles.is_frozen(k));
    ASSERT_TRUE(s.particles.is_frozen(k));                             // same ids come first, still frozen
    EXPECT_EQ(s.particles.position[k].z, s0.particles.position[k].z);  // never moved
    EXPECT_EQ(s.particles.position[k].x, s0.particles.position[k].x);
    EXPECT_EQ(norm(s.particles.velocity[k]), 0.0);
    top = std::max(top, s0.particles.position[k].z + 0.5);
    ++frozen;
  }
  EXPECT_LE(top, 2.0 + 1e-12);
  EXPECT_GT(top, 1.5);
  // The layer shields the floor: a mobile sphere can reach the floor at (x, y) only where
  // no frozen centre lies within one diameter horizontally; almost nowhere.
  size_t covered = 0, points = 0;
  for (double x = -3.4; x <= 3.4; x += 0.2)
    for (double y = -3.4; y <= 3.4; y += 0.2) {
      if (std::hypot(x, y) > 3.4) continue;
      ++points;
      for (size_t k = 0; k < s0.particles.size(); ++k)
        if (std::hypot(s0.particles.position[k].x - x, s0.particles.position[k].y - y) < 1.0) {
          ++covered;
          break;
        }
    }
  EXPECT_GT(static_cast<double>(covered) / points, 0.97);
  EXPECT_EQ(s.particles.size(), frozen + 80);
  // A packed layer, not a loose monolayer: below the ragged top (centres reach 1.5 d) the
  // layer is as dense as the bottom of a settled pack beside a wall (the ballistic layer it
  // replaced had 0.30 over 0-2 d). R = 4 d: a quarter of the section is the wall's layer.
  double volume = 0;
  for (size_t k = 0; k < s0.particles.size(); ++k)
    volume += analysis::sphere_slab_volume(0.5, s0.particles.position[k].z, 0.0, 1.5);
  const double phi = volume / (M_PI * 16.0 * 1.5);
  EXPECT_GT(phi, 0.50) << "phi of the frozen layer over 0-1.5 d";
  EXPECT_LT(phi, 0.66);
}

// A snapshot of a scene with rolling resistance keeps each contact's rolling history
// beside the tangential one, and a load restores both: the loaded scene's pairs and
// walls hold what the records say (a load used to start the rolling springs at rest).
TEST(LoadedSnapshot, RestoresTheRollingHistoryWithTheTangentialOne) {
  const std::string dir = (fs::temp_directory_path() / "granpack-rolling-load-test").string();
  fs::remove_all(dir);
  const std::string scene = R"("seed":3,"timestep":2e-4,"contact":{"rolling_friction":0.1},
    "container":{"radius":3.0},"checkpoint":{"every_steps":0})";
  auto c = test::campaign_from(R"({"name":"rl",)" + scene + R"(,"phases":[
    {"type":"sediment","count":80,"bottom":2.0,"velocity_spread":1.0,"time":12.0},
    {"type":"measure","name":"m","plots":"none"}]})");
  RunOptions o;
  o.out_dir = dir;
  ASSERT_EQ(run_campaign(c, o), 0);
  const std::string file = dir + "/snapshots/m.h5";
  const auto snap = read_snapshot(file);
  size_t pair_rolls = 0, wall_rolls = 0;
  for (const auto& r : snap.contacts)
    if (norm2(r.history[kRolling]) != 0.0) ++(r.j >= 0 ? pair_rolls : wall_rolls);
  ASSERT_GT(pair_rolls, 20u);
  ASSERT_GT(wall_rolls, 5u);

  test::Driver d(test::campaign_from(R"({"name":"rl2",)" + scene + R"(,"phases":[
    {"type":"load","file":")" + file +
                                     R"("}]})"));
  d.run_phase(0);
  const auto& p = d.sim.particles();
  const auto& pl = d.sim.pairs();
  std::map<int64_t, size_t> at;
  for (size_t k = 0; k < p.size(); ++k) at[p.id[k]] = k;
  std::map<std::pair<int64_t, int64_t>, Vec3> pair_roll;
  for (size_t k = 0; k < pl.size(); ++k) pair_roll[{p.id[pl.i[k]], p.id[pl.j[k]]}] = pl.history[kRolling][k];
  size_t checked = 0;
  for (const auto& r : snap.contacts) {
    Vec3 loaded;
    if (r.j >= 0) {
      const auto it = pair_roll.find({std::min(r.i, r.j), std::max(r.i, r.j)});
      ASSERT_NE(it, pair_roll.end());
      loaded = it->second;
    } else {
      loaded = p.wall_history[kRolling][Container::wall_slot(r.j)][at.at(r.i)];
    }
    EXPECT_EQ(std::memcmp(&loaded, &r.history[kRolling], sizeof(Vec3)), 0) << r.i << "-" << r.j;
    ++checked;
  }
  EXPECT_EQ(checked, snap.contacts.size());
}

}  // namespace
}  // namespace granpack
