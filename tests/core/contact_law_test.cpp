// The contact law as a pure function: no System needed.
#include <gtest/gtest.h>

#include "core/contact_law.hpp"

namespace granpack {
namespace {

ContactInput touching(double overlap, Vec3 vr = {}, Vec3 wsum = {}) {
  const double r = 1.0 - overlap;
  return {Vec3{r, 0, 0}, r * r, 1.0, 1.0, vr, wsum, 0.5};
}

TEST(SpringDashpot, NormalForceIsSpringPlusDashpot) {
  SpringDashpot<HookeFactor, false> law(2e5, 0, 50, 0, 0);
  Vec3 s;
  const auto f = law.evaluate(touching(1e-3, {-0.1, 0, 0}), s, 1e-4, true);
  // k delta - meff gamma v_n along n = +x, v_n = -0.1 (approaching).
  EXPECT_NEAR(f.fn.x, 2e5 * 1e-3 + 0.5 * 50 * 0.1, 1e-9);
  EXPECT_EQ(f.ft().x, 0.0);
  EXPECT_EQ(f.n_cross_ft.z, 0.0);
}

TEST(SpringDashpot, HertzScalesBySqrtOverlap) {
  SpringDashpot<HertzFactor, false> law(2e5, 0, 0, 0, 0);
  Vec3 s;
  const auto f = law.evaluate(touching(4e-4), s, 1e-4, true);
  EXPECT_NEAR(f.fn.x, std::sqrt(4e-4) * 2e5 * 4e-4, 1e-9);
}

TEST(SpringDashpot, ShearAccumulatesInTheTangentPlane) {
  SpringDashpot<HookeFactor, true> law(2e5, 2e5 * 2 / 7, 50, 0, 0.5);
  Vec3 s{1e-5, 1e-6, 0};  // has a normal component that must be projected away
  const auto f = law.evaluate(touching(1e-3, {0, 0.01, 0}), s, 1e-4, true);
  EXPECT_EQ(s.x, 0.0);                          // projected onto the plane normal to x
  EXPECT_NEAR(s.y, 1e-6 + 0.01 * 1e-4, 1e-18);  // s += v_t dt
  EXPECT_NEAR(f.ft().y, -(2e5 * 2 / 7) * s.y, 1e-12);
}

TEST(SpringDashpot, FirstEvaluationLeavesTheHistoryUnchanged) {
  SpringDashpot<HookeFactor, true> law(2e5, 2e5 * 2 / 7, 50, 0, 0.5);
  Vec3 s{0, 2e-6, 0};
  law.evaluate(touching(1e-3, {0, 0.01, 0}), s, 1e-4, false);
  EXPECT_EQ(s.y, 2e-6);
}

TEST(SpringDashpot, CoulombCapHoldsAndResetsTheSpring) {
  SpringDashpot<HookeFactor, true> law(2e5, 2e5 * 2 / 7, 50, 0, 0.5);
  Vec3 s{0, 1e-2, 0};  // a large stored displacement
  const auto f = law.evaluate(touching(1e-3), s, 1e-4, true);
  const double fn = norm(f.fn), ft = norm(f.ft());
  EXPECT_NEAR(ft, 0.5 * fn, 1e-9 * fn);
  // The spring is reset so that -kt s reproduces the capped force.
  EXPECT_NEAR(-(2e5 * 2 / 7) * s.y, f.ft().y, 1e-9);
}

TEST(SpringDashpot, TorqueArmFollowsTheTangentialForce) {
  SpringDashpot<HookeFactor, true> law(2e5, 2e5 * 2 / 7, 50, 0, 0.5);
  Vec3 s{0, 1e-6, 0};
  const auto f = law.evaluate(touching(1e-3), s, 1e-4, false);
  const Vec3 expect = cross(Vec3{1, 0, 0}, f.ft());
  EXPECT_NEAR(f.n_cross_ft.z, expect.z, 1e-12);
}

TEST(ContactTime, AnalyticValuesOfTheStudy) {
  EXPECT_NEAR(hooke_contact_time(2e5, 50, 0.5), 4.97e-3, 5e-6);
  EXPECT_NEAR(hooke_restitution(2e5, 50, 0.5), 0.883, 1e-3);
  EXPECT_TRUE(std::isinf(hooke_contact_time(1.0, 1e3, 0.5)));  // overdamped
}

}  // namespace
}  // namespace granpack
