// Bitwise identical results for 1, 2 and 4 threads on the shared settled packing.
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cstring>
#include <random>

#include "core/exact_sum.hpp"
#include "core/lammps_data.hpp"
#include "core/simulation.hpp"
#include "core/snapshot.hpp"

namespace granpack {
namespace {

SceneConfig settled_scene() {
  SceneConfig s;
  s.container = Container{10.0};
  return s;
}

// below_z: only the particles under that height (a small scene); threads_from: the
// scene's SceneConfig::threads_from_particles; team: SceneConfig::thread_team.
ParticleStore run_with_threads(int threads, int steps, double below_z = INFINITY, size_t threads_from = 2500,
                               bool team = true) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  tbb::task_arena arena(threads);
  ParticleStore out;
  arena.execute([&] {
    auto data = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
    std::vector<uint8_t> keep(data.particles.size());
    for (size_t k = 0; k < keep.size(); ++k) keep[k] = data.particles.position[k].z < below_z;
    data.particles.filter(keep);
    // Stir it so that contacts open, close and slide during the run.
    for (auto& v : data.particles.velocity) v.z += 0.05;
    SceneConfig scene = settled_scene();
    scene.threads_from_particles = threads_from;
    scene.thread_team = team;
    Simulation sim(scene, std::move(data.particles));
    sim.step(steps);
    out = sorted_by_id(sim.particles());
  });
  return out;
}

bool same_bits(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Vec3)) == 0;
}

TEST(Determinism, BitwiseIdenticalForOneTwoAndFourThreads) {
  const auto one = run_with_threads(1, 300);
  for (int t : {2, 4}) {
    const auto other = run_with_threads(t, 300);
    EXPECT_TRUE(same_bits(one.position, other.position)) << t << " threads";
    EXPECT_TRUE(same_bits(one.velocity, other.velocity)) << t << " threads";
    EXPECT_TRUE(same_bits(one.angular_velocity, other.angular_velocity)) << t << " threads";
  }
}

// Two threads on a ThreadTeam (where the machine has two cores) and on TBB's loops and
// flow graph: the bits of one thread either way.
TEST(Determinism, TheThreadTeamAndTbbGiveTheBitsOfOneThread) {
  const auto one = run_with_threads(1, 200);
  for (bool team : {true, false}) {
    const auto two = run_with_threads(2, 200, INFINITY, 0, team);
    EXPECT_TRUE(same_bits(one.position, two.position)) << "team " << team;
    EXPECT_TRUE(same_bits(one.velocity, two.velocity)) << "team " << team;
    EXPECT_TRUE(same_bits(one.angular_velocity, two.angular_velocity)) << "team " << team;
  }
}

// A scene below SceneConfig::threads_from_particles steps on one thread of the arena's
// two, a larger one on both: either way the bits of one thread.
TEST(Determinism, ASmallSceneSteppedOnOneOfTwoThreadsHasTheSameBits) {
  const auto one = run_with_threads(1, 200, 6.0);
  ASSERT_GT(one.size(), 1000u);
  ASSERT_LT(one.size(), 2500u);
  for (size_t threads_from : {size_t{2500}, size_t{0}}) {
    const auto two = run_with_threads(2, 200, 6.0, threads_from);
    EXPECT_TRUE(same_bits(one.position, two.position)) << threads_from;
    EXPECT_TRUE(same_bits(one.angular_velocity, two.angular_velocity)) << threads_from;
  }
}

}  // namespace
}  // namespace granpack

namespace granpack {
namespace {

TEST(Determinism, StorageOrderDoesNotChangeTheTrajectory) {
  // The same pack loaded in two different storage orders gives the same bits: every sum
  // that steers the run is either fixed-order by id or exact.
  auto data = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
  for (auto& v : data.particles.velocity) v.z += 0.05;
  ParticleStore reversed = data.particles;
  std::vector<uint32_t> order(reversed.size());
  for (size_t k = 0; k < order.size(); ++k) order[k] = static_cast<uint32_t>(order.size() - 1 - k);
  reversed.permute(order);
  Simulation a(settled_scene(), data.particles), b(settled_scene(), reversed);
  a.step(200);
  b.step(200);
  const auto pa = sorted_by_id(a.particles()), pb = sorted_by_id(b.particles());
  EXPECT_TRUE(same_bits(pa.position, pb.position));
  EXPECT_TRUE(same_bits(pa.angular_velocity, pb.angular_velocity));
  EXPECT_EQ(a.kinetic_energy(), b.kinetic_energy());
}

// Spheres falling fast onto a layer at rest: they are wide (listed within the wide
// reach), so the list lasts about that reach of their fall rather than the skin's; a run
// that forgets them at every restore (as a resumed run does) rebuilds more often and
// ends on the same bits.
TEST(Determinism, WideSpheresChangeTheRebuildsNotTheBits) {
  SceneConfig scene;
  scene.container = Container{5.0};
  ParticleStore p;
  int64_t id = 1;
  for (double x = -4.2; x <= 4.3; x += 1.05)
    for (double y = -4.2; y <= 4.3; y += 1.05)
      if (x * x + y * y < 4.3 * 4.3) p.append({id++, {x, y, 0.5}, {}, {}, 1.0, sphere_mass(1.0, 1.909859317), false});
  const int64_t layer = id - 1;
  std::mt19937 gen(8);
  std::uniform_real_distribution<double> u(-2.5, 2.5);
  for (int k = 0; k < 12; ++k)
    p.append({id++,
              {u(gen), u(gen), 4.0 + 1.2 * k},
              {0.3 * u(gen), 0.3 * u(gen), -6.0},
              {},
              1.0,
              sphere_mass(1.0, 1.909859317),
              false});
  // One thrown at the side wall from 0.3 d away: past the skin, within the wide reach.
  p.append({id++, {4.2, 0.0, 3.0}, {4.0, 0.0, -1.0}, {}, 1.0, sphere_mass(1.0, 1.909859317), false});
  constexpr int kSteps = 6000;
  Simulation kept(scene, p), forgetful(scene, p);
  kept.step(kSteps);
  for (int s = 0; s < kSteps; s += 200) {
    forgetful.restore(forgetful.capture());
    forgetful.step(200);
  }
  const auto a = sorted_by_id(kept.particles()), b = sorted_by_id(forgetful.particles());
  EXPECT_TRUE(same_bits(a.position, b.position));
  EXPECT_TRUE(same_bits(a.velocity, b.velocity));
  EXPECT_TRUE(same_bits(a.angular_velocity, b.angular_velocity));
  // The fallers hit the layer (some of them lie on it at the end) at 6-7 d/tau: a list
  // per skin (0.2 d) of their fall makes some 25 lists (the forgetful run), one per wide
  // reach (0.6 d) 9.
  size_t landed = 0;
  for (size_t k = 0; k < a.size(); ++k) landed += a.id[k] > layer && a.position[k].z < 1.6;
  EXPECT_GT(landed, 0u);
  EXPECT_LT(a.velocity.back().x, 0.0);  // back from the wall
  EXPECT_LE(kept.neighbor_rebuilds(), 12);
  EXPECT_GT(forgetful.neighbor_rebuilds(), kept.neighbor_rebuilds() + 10);
}

TEST(ExactSum, TermsEitherSideOfTheOneInstructionRangeSumExactly) {
  // Scaled terms below 2^63 take the 64-bit conversion, larger ones the 128-bit one; the
  // integers must be the same, so the sum equals the one taken wholly in 128 bits.
  const double terms[] = {0.49999999999999994, 0.5, 0.5000000000000001, 1e-300, 3.75, -0.25, 1e6, -2.5e12, 1e-9};
  ExactSum sum;
  __int128 wide = 0;
  for (double x : terms) {
    sum.add(x);
    wide += static_cast<__int128>(std::nearbyint(x * 18446744073709551616.0));
  }
  EXPECT_EQ(sum.value(), static_cast<double>(wide) / 18446744073709551616.0);
  ExactSum reversed;
  for (int k = 8; k >= 0; --k) reversed.add(terms[k]);
  EXPECT_EQ(sum.value(), reversed.value());
}

TEST(ExactSum, AnyGroupingGivesTheSameBits) {
  std::vector<double> v;
  for (int k = 0; k < 1000; ++k) v.push_back(std::pow(1.37, k % 60) * 1e-9 * (k % 7 + 1));
  ExactSum forward, backward, halves_a, halves_b;
  for (double x : v) forward.add(x);
  for (auto it = v.rbegin(); it != v.rend(); ++it) backward.add(*it);
  for (size_t k = 0; k < v.size(); ++k) (k < 500 ? halves_a : halves_b).add(v[k]);
  halves_b += halves_a;
  EXPECT_EQ(forward.value(), backward.value());
  EXPECT_EQ(forward.value(), halves_b.value());
  double plain = 0;
  for (double x : v) plain += x;
  EXPECT_NEAR(forward.value(), plain, 1e-12 * plain);
}

}  // namespace
}  // namespace granpack
