// Refusal of unresolved contact times and run-time instability detection.
#include <gtest/gtest.h>

#include "core/errors.hpp"
#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

TEST(TimestepGuard, LargestSafeStepResolvesTheContact) {
  ContactParams c;
  const double safe = largest_safe_timestep(c, test::unit_mass());
  EXPECT_NEAR(safe, hooke_contact_time(c.kn, c.gamma_n, 0.5 * test::unit_mass()) / 10, 1e-12);
  EXPECT_GT(safe, 1e-4);  // the study's dt is safe
  c.kn = 1e10;
  const double stiff = largest_safe_timestep(c, test::unit_mass());
  // t_c = pi sqrt(meff / kn) = 2.2e-5: the study's 1e-4 would take two steps per contact.
  EXPECT_NEAR(stiff, M_PI * std::sqrt(0.5 * test::unit_mass() / 1e10) / 10, 1e-9);
  EXPECT_LT(stiff, 1e-4);
}

TEST(RuntimeGuard, NonFiniteVelocityStopsTheRun) {
  Simulation sim(test::free_scene(), test::store_of({test::sphere(1, {0, 0, 0}, {NAN, 0, 0})}));
  EXPECT_THROW(sim.step(1), InstabilityError);
}

TEST(RuntimeGuard, ParticleLeavingTheContainerStopsTheRun) {
  SceneConfig s = test::free_scene();
  s.container = Container{3.0};
  s.contact.kn = 10.0;  // soft walls: a fast particle passes through
  s.contact.kt = 1.0;
  s.dt = 1e-3;
  s.max_overlap = 0.99;
  Simulation sim(s, test::store_of({test::sphere(1, {0, 0, 5}, {200, 0, 0})}));
  try {
    sim.step(1000);
    FAIL() << "no instability reported";
  } catch (const InstabilityError& e) {
    EXPECT_NE(std::string(e.what()).find("left the container"), std::string::npos) << e.what();
  }
}

TEST(RuntimeGuard, OverlapBeyondTheBoundStopsTheRun) {
  SceneConfig s = test::free_scene();
  s.contact.kn = 100.0;
  s.contact.kt = 10.0;
  s.dt = 1e-3;
  s.max_overlap = 0.2;
  Simulation sim(
      s, test::store_of({test::sphere(1, {-0.6, 0, 0}, {20, 0, 0}), test::sphere(2, {0.6, 0, 0}, {-20, 0, 0})}));
  try {
    sim.step(200);
    FAIL() << "no instability reported";
  } catch (const InstabilityError& e) {
    EXPECT_NE(std::string(e.what()).find("overlap"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace granpack
