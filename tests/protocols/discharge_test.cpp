// The discharge: its steady-rate fit, and a small silo emptied through its outlet with
// the particles, the mass and the energy accounted for.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "analysis/analyze.hpp"
#include "campaign_helpers.hpp"
#include "core/snapshot.hpp"
#include "protocols/discharge.hpp"

namespace granpack {
namespace {

// Samples of a flow that starts at t = 2 and runs at 12.5 m/tau until the silo is empty.
std::vector<DischargeSample> linear_flow(double start_mass) {
  std::vector<DischargeSample> s;
  for (double t = 0; t <= 40.0; t += 0.5) {
    const double left = std::max(0.0, start_mass - 12.5 * std::max(0.0, t - 2.0));
    s.push_back({t, static_cast<int64_t>(left), left, 0.0});
  }
  return s;
}

TEST(DischargeRate, TheFitRecoversASteadyRateOverItsWindow) {
  const auto samples = linear_flow(400.0);
  const SteadyRate r = fit_steady_rate(samples, 400.0, 0.98, 0.3);
  EXPECT_NEAR(r.rate, 12.5, 1e-12);
  EXPECT_NEAR(r.error, 0.0, 1e-9);
  // The window: from 2 % discharged (after the start at t = 2) to 70 % (t = 24.4).
  EXPECT_GE(r.from_time, 2.5);
  EXPECT_LE(r.to_time, 24.4);
  EXPECT_GT(r.to_time, 23.0);
  // Too few samples in the window: no fit.
  EXPECT_LT(fit_steady_rate({samples[0], samples[10]}, 400.0, 0.98, 0.3).points, 3);
}

TEST(Discharge, EmptiesASiloAndAccountsForEveryParticleAndTheEnergy) {
  test::Driver d(test::campaign_from(R"({"name":"ds","seed":3,"timestep":2e-4,
    "container":{"radius":3.0,"outlet_diameter":4.0},"phases":[
    {"type":"sediment","count":60,"bottom":2.0,"velocity_spread":1.0,"time":3.0},
    {"type":"discharge","time":8.0,"sample_interval":0.5}]})"));
  d.ctx.out_dir = (std::filesystem::temp_directory_path() / "granpack-discharge-test").string();
  std::filesystem::create_directories(d.ctx.out_dir);
  d.run_phase(0);
  ASSERT_EQ(d.sim.global_particle_count(), 60);
  d.run_phase(1);
  const json& r = d.last_result.extra;
  const int64_t left = r["particles_left"];
  EXPECT_EQ(left, static_cast<int64_t>(d.sim.particles().size()));
  EXPECT_LT(left, 40);  // most left through an outlet of 4 d in 8 tau
  EXPECT_NEAR(r["discharged_mass"].get<double>(), (60 - left) * d.campaign.particle_mass(), 1e-9);
  // The file: counts never rise, each rate is the mass that left over its interval.
  std::ifstream csv(d.ctx.out_dir + "/discharge.csv");
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "time,particles,mass_flow_rate");
  double t_prev = -1, n_prev = 60;
  int rows = 0;
  while (std::getline(csv, line)) {
    double t, n, w;
    char c1, c2;
    std::istringstream(line) >> t >> c1 >> n >> c2 >> w;
    EXPECT_LE(n, n_prev);
    if (t_prev >= 0) {
      EXPECT_NEAR(w * (t - t_prev), (n_prev - n) * d.campaign.particle_mass(), 1e-6);
    }
    t_prev = t, n_prev = n;
    ++rows;
  }
  EXPECT_EQ(rows, 17);  // t = 0, 0.5, ..., 8
  EXPECT_EQ(n_prev, left);
  const EnergyBalance b = d.sim.energy_balance();
  EXPECT_GT(b.removed, 0.0);
  EXPECT_LT(std::fabs(b.relative_residual), 1e-6);
}

// A hopper's pack is measured in the cylinder above its cone, the cone's share of the
// weight with the other walls': a pack at rest carries its weight on the walls (static
// equilibrium), and the slabs that reach into the cone are divided by the cone's volume,
// not the cylinder's (which would put phi near the outlet at 0.4 of the pack's).
TEST(HopperPack, IsAnalyzedAboveItsConeWithTheConesShareOfTheWeight) {
  test::Driver d(test::campaign_from(R"({"name":"hp","seed":2,"timestep":2e-4,
    "container":{"radius":4.0,"shape":"hopper","hopper_half_angle":30,"cone_top":3.0},"phases":[
    {"type":"sediment","count":300,"bottom":4.5,"velocity_spread":1.0,"time":6.0},
    {"type":"relax","ke_per_particle":1e-7,"max_time":60.0}]})"));
  d.run_phase(0);
  d.run_phase(1);
  ASSERT_LT(d.sim.kinetic_energy_per_particle(), 1e-7);
  const Snapshot snap = take_snapshot(d.sim, d.campaign.filled.dump(), "final");
  const json r = analysis::analyze({snap}, analysis::Options{});
  EXPECT_EQ(r["container_shape"], "hopper");
  EXPECT_EQ(r["base_height"].get<double>(), 3.0);
  EXPECT_EQ(r["hopper"]["half_angle"].get<double>(), 30.0);
  const json& fb = r["force_balance"];
  // Near rest, not at rest (KE 1e-7 per sphere leaves 0.4 % of the weight accelerating);
  // without the cone's share the residual would be the cone fraction, above 20 %.
  EXPECT_GT(fb["cone_fraction"].get<double>(), 0.2);
  EXPECT_LT(std::fabs(fb["residual"].get<double>()), 0.02);
  EXPECT_NEAR(fb["base"].get<double>() + fb["wall"].get<double>() + fb["cone"].get<double>(),
              fb["weight"].get<double>(), 0.02 * fb["weight"].get<double>());
  // The pack's height is measured from the base up; phi in the cone's slabs (below the
  // cone top, above the first layer) is that of a pack, as in the cylinder above.
  const auto z = r["phi_vertical"]["z"].get<std::vector<double>>();
  const auto phi = r["phi_vertical"]["phi"].get<std::vector<double>>();
  double cone_sum = 0.0, cyl_sum = 0.0;
  int cone_n = 0, cyl_n = 0;
  for (size_t b = 0; b < z.size(); ++b) {
    if (z[b] > 1.0 && z[b] < 2.5) cone_sum += phi[b], ++cone_n;
    if (z[b] > 4.0 && z[b] < r["height"].get<double>() - 2.0) cyl_sum += phi[b], ++cyl_n;
  }
  ASSERT_GT(cone_n, 0);
  ASSERT_GT(cyl_n, 0);
  EXPECT_GT(cone_sum / cone_n, 0.45);
  EXPECT_NEAR(cone_sum / cone_n, cyl_sum / cyl_n, 0.1);
  EXPECT_GT(r["phi_core"].get<double>(), 0.5);
  // The cone's contacts are a population of their own in the force distributions, not
  // counted with the bulk's.
  int64_t cone_contacts = 0, side_contacts = 0, between_particles = 0;
  for (const auto& c : snap.contacts) {
    cone_contacts += c.j == kConeId;
    side_contacts += c.j == kSideWallId;
    between_particles += c.j >= 0;
  }
  const json& fd = r["force_distributions"];
  ASSERT_TRUE(fd.contains("cone"));
  ASSERT_GT(cone_contacts, 20);
  EXPECT_EQ(fd["cone"]["count"].get<int64_t>(), cone_contacts);
  EXPECT_EQ(fd["side_wall"]["count"].get<int64_t>(), side_contacts);
  EXPECT_EQ(fd["bulk"]["count"].get<int64_t>(), between_particles);  // a flat base: no frozen layer
  EXPECT_TRUE(r["zeta"]["saturated"].contains("cone"));
}

}  // namespace
}  // namespace granpack
