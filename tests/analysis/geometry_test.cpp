// Exact sphere-slab and sphere-cylinder volumes against closed forms and Monte Carlo.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "analysis/geometry.hpp"

namespace granpack::analysis {
namespace {

TEST(SphereSlab, WholeAndHalves) {
  const double v = 4.0 / 3.0 * M_PI * 0.125;
  EXPECT_NEAR(sphere_slab_volume(0.5, 3.0, 0.0, 10.0), v, 1e-15);
  EXPECT_NEAR(sphere_slab_volume(0.5, 3.0, 0.0, 3.0), 0.5 * v, 1e-15);
  EXPECT_EQ(sphere_slab_volume(0.5, 3.0, 4.0, 5.0), 0.0);
  // A cap of height h: pi h^2 (3a - h) / 3.
  EXPECT_NEAR(sphere_slab_volume(0.5, 3.0, 3.3, 9.0), M_PI * 0.04 * (1.5 - 0.2) / 3.0, 1e-15);
}

TEST(SphereCylinder, AxisCentredSphereMatchesTheClosedForm) {
  // Ball of radius a on the axis inside a cylinder of radius r < a:
  // V = 4/3 pi (a^3 - (a^2 - r^2)^(3/2)).
  const double a = 0.5;
  for (double r : {0.05, 0.2, 0.35, 0.499}) {
    const double exact = 4.0 / 3.0 * M_PI * (a * a * a - std::pow(a * a - r * r, 1.5));
    EXPECT_NEAR(sphere_cylinder_volume(a, 0.0, 0.0, r, -1, 1), exact, 1e-9 * exact) << r;
  }
}

TEST(SphereCylinder, OffAxisAgainstMonteCarlo) {
  std::mt19937_64 gen(11);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  struct Case {
    double rho, r, z1, z2;
  };
  for (const Case& c :
       {Case{4.7, 5.0, -1, 1}, Case{4.9, 5.0, -0.2, 0.3}, Case{0.3, 0.4, -1, 1}, Case{2.0, 2.2, 0.1, 1}}) {
    const int n = 2000000;
    int inside = 0, in_ball = 0;
    for (int k = 0; k < n; ++k) {
      const double x = u(gen), y = u(gen), z = u(gen);
      if (x * x + y * y + z * z > 0.25) continue;
      ++in_ball;
      if (std::hypot(c.rho + x, y) < c.r && z > c.z1 && z < c.z2) ++inside;
    }
    const double ball = 4.0 / 3.0 * M_PI * 0.125;
    const double mc = ball * inside / in_ball;
    const double sigma =
        ball * std::sqrt(std::max(1.0, static_cast<double>(inside)) * (1 - double(inside) / in_ball)) / in_ball;
    EXPECT_NEAR(sphere_cylinder_volume(0.5, c.rho, 0.0, c.r, c.z1, c.z2), mc, 5 * sigma + 1e-12) << c.rho << " " << c.r;
  }
}

TEST(SphereCylinder, ShellsOfAnyWidthAddUpToTheBall) {
  const double ball = 4.0 / 3.0 * M_PI * 0.125;
  for (double rho : {0.0, 0.2, 3.7}) {
    double sum = 0.0, prev = 0.0;
    for (double r = 0.1; r < rho + 0.65; r += 0.1) {
      const double v = sphere_cylinder_volume(0.5, rho, 0.0, r, -1, 1);
      EXPECT_GE(v, prev - 1e-15);  // monotone in r
      sum += v - prev;
      prev = v;
    }
    EXPECT_NEAR(sum, ball, 1e-12);
  }
}

TEST(DiskDisk, Limits) {
  EXPECT_NEAR(disk_disk_area(0.5, 0.0, 2.0), M_PI * 0.25, 1e-15);  // inside
  EXPECT_EQ(disk_disk_area(0.5, 3.0, 2.0), 0.0);                   // apart
  // Two unit disks at distance 1: 2 pi/3 - sqrt(3)/2.
  EXPECT_NEAR(disk_disk_area(1.0, 1.0, 1.0), 2 * M_PI / 3 - std::sqrt(3.0) / 2, 1e-14);
}

}  // namespace
}  // namespace granpack::analysis
