// Binary collisions against analytic values and against LAMMPS on the same input.
#include <gtest/gtest.h>

#include <cmath>

#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

using test::free_scene;
using test::sphere;
using test::store_of;

struct Collision {
  double restitution;
  double contact_time;
};

// Two unit spheres approaching head-on at relative speed 2 v; runs until they separate.
// The contact time is taken between the interpolated zero crossings of the overlap.
Collision head_on(double dt, double v, ContactParams contact) {
  SceneConfig scene = free_scene(dt);
  scene.contact = contact;
  scene.max_overlap = 0.9;
  Simulation sim(scene, store_of({sphere(1, {-0.52, 0, 0}, {v, 0, 0}), sphere(2, {0.52, 0, 0}, {-v, 0, 0})}));
  auto overlap = [&] {
    const auto& p = sim.particles();
    return 1.0 - std::fabs(p.position[1].x - p.position[0].x);
  };
  double t_start = -1, t_end = -1, prev = overlap(), prev_t = 0;
  for (int s = 0; s < 10000000 && t_end < 0; ++s) {
    sim.step();
    const double o = overlap(), t = sim.time();
    if (prev <= 0 && o > 0) t_start = prev_t + (t - prev_t) * (-prev) / (o - prev);
    if (prev > 0 && o <= 0 && t_start >= 0) t_end = prev_t + (t - prev_t) * prev / (prev - o);
    prev = o, prev_t = t;
  }
  const auto& p = sim.particles();
  const double vrel = p.velocity[1].x - p.velocity[0].x;
  return {vrel / (2.0 * v), t_end - t_start};
}

TEST(HookeCollision, RestitutionAndContactTimeConvergeToAnalyticValues) {
  ContactParams c;  // study defaults
  const double meff = 0.5 * test::unit_mass();
  const double tc = hooke_contact_time(c.kn, c.gamma_n, meff);
  const double e = hooke_restitution(c.kn, c.gamma_n, meff);
  EXPECT_NEAR(tc, 4.97e-3, 1e-5);  // SPEC.md: t_c = 4.97e-3 tau
  EXPECT_NEAR(e, 0.883, 5e-4);     // SPEC.md: e = 0.883
  double prev_err_e = INFINITY, prev_err_t = INFINITY;
  for (double dt : {1e-4, 2.5e-5, 6.25e-6}) {
    const auto r = head_on(dt, 1.0, c);
    const double err_e = std::fabs(r.restitution - e), err_t = std::fabs(r.contact_time - tc);
    EXPECT_LT(err_e, prev_err_e) << "dt " << dt;
    EXPECT_LT(err_t, prev_err_t) << "dt " << dt;
    prev_err_e = err_e, prev_err_t = err_t;
  }
  // At the finest step both are within 0.1 % of the analytic values.
  EXPECT_LT(prev_err_e / e, 1e-3);
  EXPECT_LT(prev_err_t / tc, 1e-3);
}

TEST(HookeCollision, MatchesLammpsAtTheStudyTimestep) {
  // LAMMPS (Debian package, 29 Sep 2021) on the same input: two spheres at x = -+0.52,
  // v = +-1, gran/hooke/history 2e5 57142.857142857145 50 0 0.5 1, nve/sphere, dt 1e-4,
  // 400 steps, then write_dump with %.17g: vx of atom 2 = 0.88626563818131421
  // (input recorded in docs/VALIDATION.md).
  SceneConfig scene = free_scene(1e-4);
  Simulation sim(scene, store_of({sphere(1, {-0.52, 0, 0}, {1, 0, 0}), sphere(2, {0.52, 0, 0}, {-1, 0, 0})}));
  sim.step(400);
  const auto& p = sim.particles();
  const size_t second = p.id[0] == 2 ? 0 : 1;
  EXPECT_NEAR(p.velocity[second].x, 0.88626563818131421, 1e-12);
  EXPECT_NEAR(p.position[second].x, 0.51332572329341275, 1e-12);
}

TEST(HertzCollision, RestitutionFallsWithImpactSpeed) {
  // With F = sqrt(delta/d) (kn delta n - meff gamma v_n) the dissipation relative to the
  // elastic force scales as v^(1/5) (the viscoelastic Hertz law of Kuwabara and Kono):
  // e falls as the impact speed rises, and 1 - e ~ v^(1/5) at low speed.
  ContactParams c;
  c.law = LawKind::hertz;
  c.gamma_t = c.gamma_n;
  std::vector<double> speeds{3.0, 1.0, 0.1, 0.01}, e;
  for (double v : speeds) e.push_back(head_on(2e-5, v, c).restitution);
  for (size_t k = 1; k < e.size(); ++k) EXPECT_GT(e[k], e[k - 1]) << "impact speed " << 2 * speeds[k];
  for (double x : e) EXPECT_LT(x, 1.0);
  const double ratio = (1.0 - e[2]) / (1.0 - e[3]);  // speeds a factor 10 apart
  EXPECT_NEAR(ratio, std::pow(10.0, 0.2), 0.03 * std::pow(10.0, 0.2));
}

TEST(ObliqueImpact, TangentialReboundAndSpinFollowTheImpulse) {
  // A sphere hits the base at a grazing angle (v_t = 5 v_n) with friction mu_w = 0.5. It
  // slides throughout the contact when v_t / v_n > 7/2 mu (1 + e) = 3.3, so the tangential
  // impulse is mu times the normal one; the spin gained satisfies I dw = R dP_t exactly
  // (the torque arm is R).
  SceneConfig scene = free_scene(1e-5);
  scene.container = Container{50.0};
  const double v0 = 5.0;
  Simulation sim(scene, store_of({sphere(1, {0, 0, 0.51}, {v0, 0, -1.0})}));
  while (sim.particles().position[0].z < 0.5 || sim.particles().velocity[0].z < 0) sim.step();
  while (sim.particles().position[0].z < 0.5) sim.step();
  const auto& p = sim.particles();
  const double m = test::unit_mass(), R = 0.5, I = 0.4 * m * R * R;
  const double dvx = p.velocity[0].x - v0;
  const double dvz = p.velocity[0].z - (-1.0);
  // Sliding throughout: |dP_t| = mu |dP_n| (within the small attractive tail of the
  // damped normal force).
  EXPECT_NEAR(-dvx / dvz, 0.5, 0.02);
  // Spin about -y... w_y > 0 for motion in +x on a floor below: I w_y = R m |dvx|.
  EXPECT_NEAR(I * p.angular_velocity[0].y, R * m * (-dvx), 1e-9);
  EXPECT_NEAR(p.angular_velocity[0].x, 0.0, 1e-12);
}

TEST(SlidingSphere, DeceleratesAtMuGThenRolls) {
  // Resting on the base with v = 1 and no spin: slides with a = -mu_w g until v = R w,
  // at v = 5/7 v0 and t = 2 v0 / (7 mu g).
  SceneConfig scene = free_scene(1e-4);
  scene.gravity = 1.0;
  scene.container = Container{100.0};
  scene.contact.mu_wall = 0.5;
  const double m = test::unit_mass();
  const double rest = 0.5 - m / scene.contact.kn;  // equilibrium height on the base
  Simulation sim(scene, store_of({sphere(1, {-40, 0, rest}, {1.0, 0, 0})}));
  const double t_roll = 2.0 / (7.0 * 0.5 * 1.0);
  sim.step(static_cast<int64_t>(0.5 * t_roll / 1e-4));
  const double v_half = sim.particles().velocity[0].x;
  EXPECT_NEAR(v_half, 1.0 - 0.5 * 0.5 * t_roll, 2e-3);  // a = mu g while sliding
  sim.step(static_cast<int64_t>(1.5 * t_roll / 1e-4));
  const auto& p = sim.particles();
  EXPECT_NEAR(p.velocity[0].x, 5.0 / 7.0, 3e-3);
  // Rolling, v = R w, up to the undamped oscillation of the tangential spring (gamma_t = 0).
  EXPECT_NEAR(p.velocity[0].x, 0.5 * p.angular_velocity[0].y, 6e-3);
}

}  // namespace
}  // namespace granpack
