// S1 and S2: the initial cloud and the drag.
#include <gtest/gtest.h>

#include <cmath>

#include "campaign_helpers.hpp"

namespace granpack {
namespace {

std::string sediment(int count, double drag, double bottom = 10.0, const std::string& more = "") {
  return R"({"name":"s","container":{"radius":8.0},"phases":[{"type":"sediment","count":)" + std::to_string(count) +
         R"(,"drag":)" + std::to_string(drag) + R"(,"bottom":)" + std::to_string(bottom) + more + "}]}";
}

TEST(Sediment, CloudHasTheFillFractionAndVelocityRanges) {
  test::Driver d(test::campaign_from(sediment(2000, 0.0)));
  d.campaign.phases[0]->begin(d.ctx);
  const auto& p = d.sim.particles();
  ASSERT_EQ(p.size(), 2000u);
  const double r_ins = 7.0;
  double zmin = INFINITY, zmax = -INFINITY;
  for (size_t k = 0; k < p.size(); ++k) {
    const Vec3 x = p.position[k], v = p.velocity[k];
    EXPECT_LE(std::hypot(x.x, x.y), r_ins + 1e-12);
    zmin = std::min(zmin, x.z), zmax = std::max(zmax, x.z);
    EXPECT_GE(v.x, -10.0);
    EXPECT_LE(v.x, 10.0);
    EXPECT_GE(v.y, -10.0);
    EXPECT_LE(v.y, 10.0);
    EXPECT_GE(v.z, -10.0);
    EXPECT_LE(v.z, 0.0);
  }
  // The region from z = 10 up to the height that holds them at phi_i = 0.13.
  const double height = 2000 * (M_PI / 6.0) / (0.13 * M_PI * r_ins * r_ins);
  EXPECT_GE(zmin, 10.0);
  EXPECT_LE(zmax, 10.0 + height);
  EXPECT_GT(zmax, 10.0 + 0.95 * height);  // filled to the top
  // Velocities uniform: means near 0, 0, -5 (standard error 10/sqrt(12 * 2000) = 0.065).
  Vec3 mean;
  for (const auto& v : p.velocity) mean += v * (1.0 / p.size());
  EXPECT_NEAR(mean.x, 0.0, 0.3);
  EXPECT_NEAR(mean.y, 0.0, 0.3);
  EXPECT_NEAR(mean.z, -5.0, 0.3);
  // No overlaps.
  for (size_t a = 0; a < p.size(); ++a)
    for (size_t b = a + 1; b < p.size(); ++b) ASSERT_GE(norm(p.position[a] - p.position[b]), 1.0 - 1e-12);
}

TEST(Sediment, StokesDragGivesTerminalVelocityFive) {
  // One particle, b = 0.2 m sqrt(g/d): v_z(t) = -5 + (v0 + 5) exp(-0.2 t) -> -5.
  test::Driver d(test::campaign_from(sediment(1, 0.2, 400.0, R"(,"velocity_spread":0.0,"time":60.0)")));
  d.run_phase(0);
  const auto& p = d.sim.particles();
  ASSERT_EQ(p.size(), 1u);
  EXPECT_NEAR(p.velocity[0].z, -5.0 * (1.0 - std::exp(-0.2 * 60.0)), 1e-4);
  EXPECT_EQ(d.campaign.phases[0]->label(), "sediment(S2)");
}

TEST(Sediment, WithoutDragIsFreeFall) {
  test::Driver d(test::campaign_from(sediment(1, 0.0, 400.0, R"(,"velocity_spread":0.0,"time":5.0)")));
  d.run_phase(0);
  EXPECT_NEAR(d.sim.particles().velocity[0].z, -5.0, 1e-9);  // g t
  EXPECT_EQ(d.campaign.phases[0]->label(), "sediment(S1)");
}

}  // namespace
}  // namespace granpack
