// Rolling resistance against its analytic stopping distance and its action-reaction.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

using test::free_scene;
using test::sphere;
using test::store_of;

ContactParams with_rolling(double mu_r) {
  ContactParams c;
  c.rolling_friction = mu_r;
  c.rolling_stiffness = 2.25 * c.kn * mu_r * mu_r;
  c.rolling_damping = c.gamma_n;
  return c;
}

// A sphere rolling without slipping on the base at v0 meets the constant torque
// mu_r R m g once its rolling spring has yielded (after xi = mu_r m g / k_r, 2e-5 d):
// (m + I/R^2) a = -mu_r m g, so it stops after 0.7 v0^2 / (mu_r g), in 1.4 v0 / (mu_r g).
TEST(RollingResistance, ASphereRollingOnTheBaseStopsAtThePredictedDistance) {
  for (double mu_r : {0.05, 0.1, 0.2}) {
    SceneConfig scene = free_scene(1e-4);
    scene.gravity = 1.0;
    scene.container = Container{100.0};
    scene.contact = with_rolling(mu_r);
    const double m = test::unit_mass(), v0 = 0.5;
    const double rest = 0.5 - m / scene.contact.kn;
    Simulation sim(scene, store_of({sphere(1, {-40, 0, rest}, {v0, 0, 0}, {0, v0 / 0.5, 0})}));
    const double t_stop = 1.4 * v0 / mu_r;
    sim.step(static_cast<int64_t>(1.5 * t_stop / 1e-4));
    const auto& p = sim.particles();
    const double travelled = p.position[0].x + 40.0;
    EXPECT_NEAR(travelled, 0.7 * v0 * v0 / mu_r, 0.005 * 0.7 * v0 * v0 / mu_r) << "mu_r " << mu_r;
    EXPECT_LT(std::fabs(p.velocity[0].x), 1e-3) << "mu_r " << mu_r;
    EXPECT_LT(std::fabs(p.angular_velocity[0].y), 2e-3) << "mu_r " << mu_r;
  }
}

TEST(RollingResistance, WithoutItTheSphereRollsOn) {
  SceneConfig scene = free_scene(1e-4);
  scene.gravity = 1.0;
  scene.container = Container{100.0};
  const double m = test::unit_mass(), v0 = 0.5;
  Simulation sim(scene, store_of({sphere(1, {-40, 0, 0.5 - m / scene.contact.kn}, {v0, 0, 0}, {0, v0 / 0.5, 0})}));
  sim.step(100000);
  EXPECT_NEAR(sim.particles().velocity[0].x, v0, 1e-3);
  const auto names = sim.stage_names();
  EXPECT_EQ(std::count(names.begin(), names.end(), "rolling_resistance"), 0);  // only the machinery it needs
}

// Two pressed spheres spinning in opposite senses roll on each other without sliding
// (R_i w_i + R_j w_j = 0): the only torques are the rolling ones, opposite, and once the
// rolling spring yields as large as the model allows, mu_r R_eff |F_n|.
TEST(RollingResistance, PairTorquesAreOppositeAndCappedAtMuRReffFn) {
  SceneConfig scene = free_scene(1e-5);
  scene.contact = with_rolling(0.1);
  scene.contact.gamma_n = 0.0;  // keep the overlap steady
  const Vec3 w{0, 0, 100.0};    // spin about z, the contact normal along x: yields in 30 steps
  Simulation sim(scene, store_of({sphere(1, {0, 0, 0}, {}, w), sphere(2, {0.99, 0, 0}, {}, -w)}));
  sim.step(200);
  const auto names = sim.stage_names();
  ASSERT_EQ(std::count(names.begin(), names.end(), "rolling_resistance"), 1);
  const auto& p = sim.particles();
  const Vec3 t1 = p.torque[0], t2 = p.torque[1];
  EXPECT_LT(norm(t1 + t2), 1e-12 * norm(t1));
  const double fn = std::fabs(p.force[0].x);
  EXPECT_NEAR(norm(t1), 0.1 * 0.25 * fn, 1e-9 * fn);  // R_eff = 0.25
  EXPECT_LT(dot(t1, p.angular_velocity[0]), 0.0);     // it opposes the rolling
}

// A sphere on the base spinning about the vertical: sliding and rolling resistance leave
// it spinning; the twisting damper brings it to rest, no faster than its cap allows
// (|dw/dt| <= mu_r R m g / I once the damper saturates).
TEST(RollingResistance, ASphereSpinningAboutTheNormalComesToRest) {
  for (double mu_r : {0.0, 0.1}) {
    SceneConfig scene = free_scene(1e-4);
    scene.gravity = 1.0;
    scene.container = Container{100.0};
    if (mu_r > 0) scene.contact = with_rolling(mu_r);
    const double m = test::unit_mass();
    Simulation sim(scene, store_of({sphere(1, {0, 0, 0.5 - m / scene.contact.kn}, {}, {0, 0, 2.0})}));
    sim.step(20000);  // 2 tau
    const double w = sim.particles().angular_velocity[0].z;
    if (mu_r == 0) {
      EXPECT_NEAR(w, 2.0, 1e-9);
      continue;
    }
    // Saturated: dw/dt = -mu_r R m g / (0.4 m R^2) = -0.5 / tau^2 here (the normal force is m g).
    EXPECT_NEAR(w, 2.0 - mu_r * 0.5 / (0.4 * 0.25) * 2.0, 1e-6);
    sim.step(30000);  // it stops at 4 tau
    EXPECT_NEAR(sim.particles().angular_velocity[0].z, 0.0, 1e-6);
    EXPECT_LT(sim.kinetic_energy(), 1e-12);
  }
}

}  // namespace
}  // namespace granpack
