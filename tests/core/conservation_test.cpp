// Conservation laws in a closed system (no gravity, no walls), the Coulomb cap, and wall
// contacts at rest.
#include <gtest/gtest.h>

#include <random>
#include <unordered_map>
#include <vector>

#include "core/lammps_data.hpp"
#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

ParticleStore colliding_cluster(uint32_t seed) { return test::colliding_lattice(5, seed, true); }

Vec3 momentum(const ParticleStore& p) {
  Vec3 m;
  for (size_t k = 0; k < p.size(); ++k) m += p.mass[k] * p.velocity[k];
  return m;
}

Vec3 angular_momentum(const ParticleStore& p) {
  Vec3 l;
  for (size_t k = 0; k < p.size(); ++k) {
    const double r = 0.5 * p.diameter[k];
    l += cross(p.position[k], p.mass[k] * p.velocity[k]) + (0.4 * p.mass[k] * r * r) * p.angular_velocity[k];
  }
  return l;
}

double scale(const ParticleStore& p) {
  double s = 0;
  for (size_t k = 0; k < p.size(); ++k) s += p.mass[k] * norm(p.velocity[k]);
  return s;
}

TEST(Conservation, LinearMomentumWithFriction) {
  SceneConfig scene = test::free_scene();
  Simulation sim(scene, colliding_cluster(1));
  const Vec3 p0 = momentum(sim.particles());
  const double s0 = scale(sim.particles());
  sim.step(3000);
  const Vec3 p1 = momentum(sim.particles());
  EXPECT_LT(norm(p1 - p0), 1e-12 * s0);
  EXPECT_LT(scale(sim.particles()), s0);  // collisions happened and dissipated
}

TEST(Conservation, AngularMomentumFrictionlessIsExact) {
  SceneConfig scene = test::free_scene();
  scene.contact.mu = scene.contact.mu_wall = 0.0;
  Simulation sim(scene, colliding_cluster(2));
  const Vec3 l0 = angular_momentum(sim.particles());
  sim.step(3000);
  EXPECT_LT(norm(angular_momentum(sim.particles()) - l0), 1e-11 * (1.0 + norm(l0)) * 10);
}

TEST(Conservation, AngularMomentumWithFrictionUpToTheOverlapArm) {
  // Torques use the radius as arm (as LAMMPS does), so the pair torque misses
  // delta n x F_t: L drifts by at most sum delta |F_t| dt, a tiny fraction here.
  SceneConfig scene = test::free_scene();
  Simulation sim(scene, colliding_cluster(3));
  const Vec3 l0 = angular_momentum(sim.particles());
  const double s0 = scale(sim.particles());
  sim.step(3000);
  EXPECT_LT(norm(angular_momentum(sim.particles()) - l0), 1e-3 * s0);
}

// The shared settled pack in its cylinder (R = 10 d), stirred (velocities uniform in
// +-0.3) so that many contacts slide.
SceneConfig settled_pack_scene() {
  SceneConfig scene;
  scene.container = Container{10.0};
  return scene;
}
ParticleStore stirred_settled_pack(uint32_t seed) {
  auto data = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  for (auto& v : data.particles.velocity) v = Vec3{u(gen), u(gen), u(gen)};
  return std::move(data.particles);
}

TEST(CoulombCap, NeverExceededInADenseFrictionalPack) {
  const SceneConfig scene = settled_pack_scene();
  Simulation sim(scene, stirred_settled_pack(7));
  size_t checked = 0, at_limit = 0;
  for (int round = 0; round < 5; ++round) {
    sim.step(40);
    for (const auto& c : sim.contacts()) {
      const double mu = c.j < 0 ? scene.contact.mu_wall : scene.contact.mu;
      const double cap = mu * norm(c.force_normal);
      EXPECT_LE(norm(c.force_tangential), cap * (1 + 1e-12) + 1e-15);
      at_limit += norm(c.force_tangential) > cap * (1 - 1e-9);
      ++checked;
    }
  }
  EXPECT_GT(checked, 50000u);
  EXPECT_GT(at_limit, 100u);  // the cap was actually active
}

// The contact forces handed out after a step are that step's: with gravity, each
// particle's force is the sum of its contacts' (+ on i, - on j) and its weight. In close
// mode the pair kernel keeps the results in the gather's copies and the list's are
// settled only when asked (PairList::results_in_copies): a look that missed it would
// see those of an older step (or none).
TEST(ContactForces, ThoseHandedOutAreOfTheLastStep) {
  const SceneConfig scene = settled_pack_scene();
  Simulation sim(scene, stirred_settled_pack(3));
  for (int round = 0; round < 3; ++round) {
    sim.step(25);
    const ParticleStore& p = sim.particles();
    std::unordered_map<int64_t, size_t> index;
    for (size_t k = 0; k < p.size(); ++k) index.emplace(p.id[k], k);
    std::vector<Vec3> sum(p.size());
    for (const auto& c : sim.contacts()) {
      const Vec3 f = c.force_normal + c.force_tangential;
      sum[index.at(c.i)] += f;
      if (c.j >= 0) sum[index.at(c.j)] -= f;
    }
    ASSERT_TRUE(sim.pairs().close.valid) << "the step ran in close mode";
    double worst = 0.0;
    for (size_t k = 0; k < p.size(); ++k) {
      const Vec3 weight{0.0, 0.0, -p.mass[k] * scene.gravity};
      worst = std::max(worst, norm(p.force[k] - (sum[k] + weight)) / (norm(sum[k]) + norm(weight)));
    }
    EXPECT_LT(worst, 1e-12) << "round " << round;  // sums in another order: rounding only
  }
}

TEST(WallContacts, SphereAtRestOnTheBaseCarriesItsWeight) {
  SceneConfig scene = test::free_scene();
  scene.gravity = 1.0;
  scene.container = Container{5.0};
  Simulation sim(scene, test::store_of({test::sphere(1, {0, 0, 0.5})}));
  sim.step(20000);  // damped oscillation to rest
  const double m = test::unit_mass();
  EXPECT_NEAR(sim.particles().position[0].z, 0.5 - m / scene.contact.kn, 1e-8);
  const auto c = sim.contacts();
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].j, kBaseId);
  EXPECT_NEAR(c[0].force_normal.z, m, 1e-6);
  EXPECT_NEAR(c[0].point.z, 0.0, 0.0);
}

TEST(WallContacts, SideWallPushesInwardAlongTheRadius) {
  SceneConfig scene = test::free_scene();
  scene.container = Container{5.0};
  const double s = std::sqrt(0.5);
  Simulation sim(scene, test::store_of({test::sphere(1, {4.501 * s, 4.501 * s, 10}, {})}));
  sim.setup();
  const auto c = sim.contacts();
  ASSERT_EQ(c.size(), 1u);
  EXPECT_EQ(c[0].j, kSideWallId);
  EXPECT_NEAR(c[0].force_normal.x, -scene.contact.kn * 1e-3 * s, 1e-6);
  EXPECT_NEAR(c[0].force_normal.y, c[0].force_normal.x, 1e-12);
  EXPECT_NEAR(std::hypot(c[0].point.x, c[0].point.y), 5.0, 1e-12);
}

}  // namespace
}  // namespace granpack
