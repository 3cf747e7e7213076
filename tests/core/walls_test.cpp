// The walls of the hopper and the open outlet against brute-force distances, and one
// collision with each against the analytic restitution.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

using test::free_scene;
using test::sphere;
using test::store_of;

Container hopper(double R, double cone_top, double angle, double outlet) {
  Container c{R};
  c.shape = ContainerShape::hopper;
  c.cone_top = cone_top;
  c.hopper_half_angle = angle;
  c.outlet_diameter = outlet;
  return c;
}

// The smallest value of f on [lo, hi]: dense sampling, then golden section around the best.
template <class F>
double minimum_of(F f, double lo, double hi) {
  constexpr int kSamples = 100000;
  double best_x = lo, best = INFINITY;
  for (int k = 0; k <= kSamples; ++k) {
    const double x = lo + (hi - lo) * k / kSamples;
    if (f(x) < best) best = f(x), best_x = x;
  }
  const double step = (hi - lo) / kSamples;
  double a = std::max(lo, best_x - step), b = std::min(hi, best_x + step);
  for (int it = 0; it < 200; ++it) {
    const double c = a + 0.382 * (b - a), d = a + 0.618 * (b - a);
    if (f(c) < f(d))
      b = d;
    else
      a = c;
  }
  return std::min(best, f(0.5 * (a + b)));
}

// Brute force: the nearest point of the cone's surface lies in the point's azimuthal
// half-plane (a surface of revolution), on the generatrix rho = r(z).
double distance_to_cone(const HopperCone& cone, const Vec3& x) {
  const double rho = std::hypot(x.x, x.y);
  return minimum_of([&](double z) { return std::hypot(rho - cone.cone_radius(z), x.z - z); }, -20.0, 40.0);
}

TEST(HopperCone, GapIsTheDistanceToTheConeAndThePointLiesOnIt) {
  const Container box = hopper(6.0, 5.0, 30.0, 3.0);
  const HopperCone cone = box.cone();
  std::mt19937 gen(4);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const double z = 6.0 * u(gen), phi = 2 * M_PI * u(gen);
    const double rho = cone.cone_radius(z) * (0.5 + 0.5 * u(gen));  // inside, near the wall
    const Vec3 x{rho * std::cos(phi), rho * std::sin(phi), z};
    const WallTouch t = cone.touch(x);
    EXPECT_NEAR(t.gap, distance_to_cone(cone, x), 1e-9) << "at rho " << rho << ", z " << z;
    EXPECT_NEAR(std::sqrt(t.rsq), t.gap, 1e-12);
    const Vec3 p = cone.point(x);
    EXPECT_NEAR(std::hypot(p.x, p.y), cone.cone_radius(p.z), 1e-12);  // on the cone
    EXPECT_DOUBLE_EQ(cone.gap(x), t.gap);
    // touches() decides exactly when the gap is below the radius (no square root there).
    for (double rad : {0.5, 1.0, 2.0})
      if (std::fabs(t.gap - rad) > 1e-9) {
        EXPECT_EQ(cone.touches(x, rad), t.gap < rad) << rho << " " << z;
      }
  }
}

// Brute force over the annulus rho' >= r_out of the plane z = 0, in the azimuthal half-plane.
double distance_to_annulus(double r_out, const Vec3& x) {
  const double rho = std::hypot(x.x, x.y);
  return minimum_of([&](double r) { return std::hypot(rho - r, x.z); }, r_out, r_out + 20.0);
}

TEST(BaseWithOutlet, GapIsTheDistanceToThePlateOrItsRim) {
  const BaseWithOutlet base{1.5};
  std::mt19937 gen(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const Vec3 x{3.0 * u(gen), 3.0 * u(gen), 0.8 * u(gen)};
    const WallTouch t = base.touch(x);
    EXPECT_NEAR(t.gap, distance_to_annulus(1.5, x), 1e-9);
    EXPECT_NEAR(std::sqrt(t.rsq), t.gap, 1e-12);
    if (std::fabs(t.gap - 0.5) > 1e-9) {
      EXPECT_EQ(base.touches(x, 0.5), t.gap < 0.5);
    }
  }
  // Over the plate the open base is the flat base, to the bit.
  const Vec3 x{2.0, 1.0, 0.3};
  const WallTouch a = base.touch(x), b = FlatBase{}.touch(x);
  EXPECT_EQ(a.del.x, b.del.x);
  EXPECT_EQ(a.del.z, b.del.z);
  EXPECT_EQ(a.rsq, b.rsq);
  EXPECT_EQ(a.gap, b.gap);
}

TEST(Container, ListsItsWallsBySlot) {
  size_t count = 0;
  Container{4.0}.for_each_wall([&](const auto&, size_t slot) { EXPECT_EQ(slot, count++); });
  EXPECT_EQ(count, 2u);
  count = 0;
  hopper(6.0, 5.0, 30.0, 3.0).for_each_wall([&](const auto& wall, size_t slot) {
    EXPECT_EQ(slot, count++);
    EXPECT_EQ(Container::wall_slot(wall.kId), slot);
  });
  EXPECT_EQ(count, 3u);
  EXPECT_STREQ(Container::wall_name(kConeSlot), "cone");
  EXPECT_EQ(Container::wall_slot(7), kMaxWalls);
  // The interior's radius follows the cone below cone_top.
  const Container h = hopper(6.0, 5.0, 30.0, 3.0);
  EXPECT_NEAR(h.radius_at(0.0), 6.0 - 5.0 * std::tan(M_PI / 6), 1e-12);
  EXPECT_EQ(h.radius_at(7.0), 6.0);
}

// A sphere thrown along the cone's inward normal at the wall, without gravity and
// friction, comes back along the normal with the restitution of a sphere on a flat wall
// (m_eff = m): the cone's contact is the same law as every other wall's.
TEST(HopperCone, NormalImpactReboundsWithTheWallRestitution) {
  SceneConfig scene = free_scene(2e-6);
  scene.contact.mu = scene.contact.mu_wall = 0.0;
  scene.container = hopper(6.0, 5.0, 30.0, 3.0);
  const HopperCone cone = scene.container->cone();
  // Start 0.05 d off the cone, at z = 3 on the x axis, moving along -n.
  const Vec3 n{-cone.cos_t, 0.0, cone.sin_t};  // inward normal at azimuth 0
  const double z0 = 3.0, rho_wall = cone.cone_radius(z0);
  const Vec3 start = Vec3{rho_wall, 0.0, z0} + (0.55) * n;
  const double v = 1.0;
  Simulation sim(scene, store_of({sphere(1, start, -v * n)}));
  ASSERT_NEAR(sim.config().container->cone().gap(start), 0.55, 1e-12);
  sim.step(static_cast<int64_t>(0.2 / 2e-6));  // well past the contact
  const Vec3 out = sim.particles().velocity[0];
  const double e = hooke_restitution(scene.contact.kn, scene.contact.gamma_n, test::unit_mass());
  EXPECT_NEAR(dot(out, n) / v, e, 2e-3);
  EXPECT_NEAR(norm(out - dot(out, n) * n), 0.0, 1e-12);  // no tangential part
}

// The same against the outlet's rim: a sphere in the outlet moving horizontally at the rim
// (centre in the plane of the plate) bounces back along the radius with the same e.
TEST(BaseWithOutlet, ImpactOnTheRimReboundsWithTheWallRestitution) {
  SceneConfig scene = free_scene(2e-6);
  scene.contact.mu = scene.contact.mu_wall = 0.0;
  Container box{6.0};
  box.outlet_diameter = 4.0;
  box.outlet_open = true;
  scene.container = box;
  Simulation sim(scene, store_of({sphere(1, {1.45, 0.0, 0.0}, {1.0, 0.0, 0.0})}));
  sim.step(static_cast<int64_t>(0.2 / 2e-6));
  const Vec3 out = sim.particles().velocity[0];
  const double e = hooke_restitution(scene.contact.kn, scene.contact.gamma_n, test::unit_mass());
  EXPECT_NEAR(-out.x, e, 2e-3);
  EXPECT_NEAR(std::hypot(out.y, out.z), 0.0, 1e-12);
}

// Closed, the same sphere moving down onto the plate stops on it; opened, it falls through.
TEST(BaseWithOutlet, TheOpenOutletLetsASphereThroughAndRemovalBooksItsEnergy) {
  SceneConfig scene = free_scene(1e-4);
  scene.gravity = 1.0;
  Container box{6.0};
  box.outlet_diameter = 3.0;
  scene.container = box;
  Simulation sim(scene, store_of({sphere(1, {0.2, 0.0, 0.6}), sphere(2, {3.5, 0.0, 0.6})}));
  sim.step(50000);
  EXPECT_GT(sim.particles().position[0].z, 0.49);  // on the closed plate
  sim.set_outlet_open(true);
  sim.step(30000);
  const auto& p = sim.particles();
  double z1 = 0, z2 = 0;
  for (size_t k = 0; k < p.size(); ++k) (p.id[k] == 1 ? z1 : z2) = p.position[k].z;
  EXPECT_LT(z1, -1.0);  // fell through the outlet
  EXPECT_GT(z2, 0.49);  // still on the plate
  EXPECT_EQ(sim.remove_particles_below(-1.0), 1);
  ASSERT_EQ(sim.particles().size(), 1u);
  EXPECT_EQ(sim.particles().id[0], 2);
  sim.step(1000);
  const EnergyBalance b = sim.energy_balance();
  EXPECT_GT(b.removed, 0.0);
  EXPECT_LT(std::fabs(b.relative_residual), 1e-6);
}

}  // namespace
}  // namespace granpack
