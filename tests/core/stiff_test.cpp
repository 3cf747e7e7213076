// Stiff and extreme contacts stay stable: kn = 1e10 with a safe dt, overdamped contacts,
// Hertzian contacts at very low impact speed.
#include <gtest/gtest.h>

#include <cmath>

#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

double head_on_restitution(const ContactParams& c, double dt, double v, double* max_overlap = nullptr) {
  SceneConfig scene = test::free_scene(dt);
  scene.contact = c;
  Simulation sim(scene, test::store_of({test::sphere(1, {-0.5 - 5 * v * dt, 0, 0}, {v, 0, 0}),
                                        test::sphere(2, {0.5 + 5 * v * dt, 0, 0}, {-v, 0, 0})}));
  double worst = 0;
  for (int s = 0; s < 10000000; ++s) {
    sim.step();
    worst = std::max(worst, sim.max_overlap());
    const auto& p = sim.particles();
    const double gap = std::fabs(p.position[1].x - p.position[0].x) - 1.0;
    if (gap > 0 && (p.velocity[1].x - p.velocity[0].x) * (p.position[1].x - p.position[0].x) > 0 && s > 20) break;
  }
  if (max_overlap) *max_overlap = worst;
  const auto& p = sim.particles();
  return std::fabs(p.velocity[1].x - p.velocity[0].x) / (2 * v);
}

TEST(Stiff, GlassLikeStiffnessRunsStablyWithASafeTimestep) {
  ContactParams c;
  c.kn = 1e10;
  c.kt = 2.0 / 7.0 * c.kn;
  const double safe = largest_safe_timestep(c, test::unit_mass());
  const double meff = 0.5 * test::unit_mass();
  double overlap = 0;
  const double e = head_on_restitution(c, safe / 5, 1.0, &overlap);
  EXPECT_NEAR(e, hooke_restitution(c.kn, c.gamma_n, meff), 2e-3);
  // Largest overlap of an undamped spring: relative speed times sqrt(meff/kn), here 2 v.
  EXPECT_NEAR(overlap, 2.0 * std::sqrt(meff / c.kn), 0.1 * std::sqrt(meff / c.kn));
}

TEST(Stiff, OverdampedContactsDoNotRebound) {
  ContactParams c;
  c.gamma_n = 5000.0;  // gamma^2/4 > kn/meff: no oscillation
  ASSERT_TRUE(std::isinf(hooke_contact_time(c.kn, c.gamma_n, 0.5 * test::unit_mass())));
  const double dt = largest_safe_timestep(c, test::unit_mass());
  EXPECT_LE(dt, 0.2 / c.gamma_n);
  SceneConfig scene = test::free_scene(dt);
  scene.gravity = 1.0;
  scene.container = Container{3.0};
  scene.contact = c;
  Simulation sim(scene, test::store_of({test::sphere(1, {0, 0, 0.52}, {0, 0, -1.0})}));
  // Once in contact it never leaves the base again (an underdamped contact would bounce).
  bool touched = false;
  double highest_after = -INFINITY;
  for (int s = 0; s < static_cast<int>(1.0 / dt); ++s) {
    sim.step();
    const double z = sim.particles().position[0].z;
    touched = touched || z < 0.5;
    if (touched) highest_after = std::max(highest_after, z);
  }
  ASSERT_TRUE(touched);
  EXPECT_LT(highest_after, 0.5);
  EXPECT_NEAR(sim.particles().position[0].z, 0.5 - test::unit_mass() / c.kn, 1e-4);
}

TEST(Stiff, HertzAtVeryLowImpactSpeedStaysBelowOne) {
  ContactParams c;
  c.law = LawKind::hertz;
  c.gamma_t = c.gamma_n;
  const double slow = head_on_restitution(c, 1e-4, 0.001);
  const double faster = head_on_restitution(c, 1e-4, 0.01);
  EXPECT_LT(slow, 1.0);
  EXPECT_GT(slow, faster);
}

}  // namespace
}  // namespace granpack
