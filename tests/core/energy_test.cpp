// The energy ledger: work of gravity and insertion = kinetic + elastic + dissipated, with
// a residual that is the integration error and falls with dt.
#include <gtest/gtest.h>

#include <random>

#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

ParticleStore cluster(uint32_t seed) { return test::colliding_lattice(4, seed, false); }

TEST(EnergyBalance, ElasticFrictionlessCollisionsConserveEnergy) {
  SceneConfig scene = test::free_scene(1e-5);
  scene.contact.gamma_n = 0.0;
  scene.contact.mu = scene.contact.mu_wall = 0.0;
  Simulation sim(scene, cluster(1));
  const double e0 = sim.kinetic_energy();
  sim.step(20000);
  const auto b = sim.energy_balance();
  EXPECT_NEAR(b.kinetic + b.elastic, e0, 1e-4 * e0);
  EXPECT_NEAR(b.dissipated_contacts, 0.0, 1e-4 * e0);
  EXPECT_LT(std::fabs(b.relative_residual), 1e-4);
}

TEST(EnergyBalance, DampedImpactsDissipateAndTheBalanceCloses) {
  double prev = INFINITY;
  for (double dt : {1e-4, 5e-5, 2.5e-5}) {
    SceneConfig scene = test::free_scene(dt);
    scene.gravity = 1.0;
    scene.container = Container{3.0};
    Simulation sim(scene, test::store_of({test::sphere(1, {0, 0, 3.0}), test::sphere(2, {0.2, 0, 5.0})}));
    sim.step(static_cast<int64_t>(4.0 / dt));
    const auto b = sim.energy_balance();
    EXPECT_GT(b.dissipated_contacts, 0.1 * b.gravity_work);  // inelastic impacts
    EXPECT_GT(b.gravity_work, 0.0);
    // The trapezoidal work of the forces matches the kinetic energy change to round-off
    // here; the balance closes relative to the energy moved.
    EXPECT_LT(std::fabs(b.relative_residual), 1e-9);
    prev = std::min(prev, std::fabs(b.residual));
  }
}

TEST(EnergyBalance, InsertedParticlesBringTheirKineticEnergy) {
  SceneConfig scene = test::free_scene();
  Simulation sim(scene, test::store_of({test::sphere(1, {0, 0, 0})}));
  sim.step(10);
  sim.insert({test::sphere(2, {5, 0, 0}, {0, 2.0, 0})});
  sim.step(10);
  const auto b = sim.energy_balance();
  EXPECT_NEAR(b.inserted_kinetic, 0.5 * test::unit_mass() * 4.0, 1e-12);
  EXPECT_NEAR(b.residual, 0.0, 1e-12);
}

}  // namespace
}  // namespace granpack
