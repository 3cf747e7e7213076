// The measurements on hand-built snapshots whose answers are known.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <map>

#include "analysis/analyze.hpp"

namespace granpack::analysis {
namespace {

const double kMass = 1.0;

// Simple cubic lattice of touching unit spheres (spacing 1) inside a cylinder, with every
// nearest-neighbour contact listed. Columns at integer (x, y) with x^2 + y^2 < rmax^2.
Snapshot cubic_lattice(double R, double rmax, int layers) {
  Snapshot s;
  s.container_radius = R;
  std::map<std::tuple<int, int, int>, int64_t> ids;
  int64_t id = 1;
  const int n = static_cast<int>(rmax) + 1;
  for (int k = 0; k < layers; ++k)
    for (int i = -n; i <= n; ++i)
      for (int j = -n; j <= n; ++j) {
        if (i * i + j * j >= rmax * rmax) continue;
        s.particles.append({id, {double(i), double(j), 0.5 + k}, {}, {}, 1.0, kMass, false});
        ids[{i, j, k}] = id++;
      }
  for (const auto& [key, a] : ids) {
    const auto [i, j, k] = key;
    for (auto [di, dj, dk] : {std::tuple{1, 0, 0}, std::tuple{0, 1, 0}, std::tuple{0, 0, 1}}) {
      auto it = ids.find({i + di, j + dj, k + dk});
      if (it == ids.end()) continue;
      // Force on a (the lower) from its upper neighbour: the weight above, for vertical pairs.
      Vec3 f{};
      if (dk == 1) f = Vec3{0, 0, -(layers - 1.0 - k) * kMass};
      s.contacts.push_back({a, it->second, f, {}, {i + 0.5 * di, j + 0.5 * dj, 0.5 + k + 0.5 * dk}, {}});
    }
    if (k == 0) s.contacts.push_back({a, kBaseId, Vec3{0, 0, layers * kMass}, {}, {double(i), double(j), 0.0}, {}});
  }
  return s;
}

TEST(Analyze, CubicLatticePackingFractionAndCoordination) {
  const auto s = cubic_lattice(12.0, 11.0, 40);
  size_t columns = s.particles.size() / 40;
  // Between mid-planes each column holds exactly one sphere volume per unit height.
  const double exact = columns * (M_PI / 6.0) / (M_PI * 144.0);
  EXPECT_NEAR(packing_fraction_between(s, 10.0, 30.0), exact, 1e-12);
  Options o;
  o.plots = false;
  const auto r = analyze({s}, o);
  EXPECT_NEAR(r["phi_bulk"].get<double>(), exact, 1e-3);
  EXPECT_NEAR(r["height"].get<double>(), 40.0, 0.5);
  // Core particles (more than 5 d from the wall, in the bulk heights) have 6 contacts.
  EXPECT_DOUBLE_EQ(r["coordination_core"].get<double>(), 6.0);
  EXPECT_DOUBLE_EQ(r["coordination_core_no_rattlers"].get<double>(), 6.0);
  // In the interior the radial profile averages to pi/6.
  const auto rr = r["phi_radial"]["r"].get<std::vector<double>>();
  const auto phi = r["phi_radial"]["phi"].get<std::vector<double>>();
  double num = 0, den = 0;
  for (size_t b = 0; b < rr.size(); ++b)
    if (rr[b] > 3.0 && rr[b] < 9.0) num += phi[b] * rr[b], den += rr[b];
  EXPECT_NEAR(num / den, M_PI / 6.0, 0.01);
}

TEST(Analyze, StressOfAStaticColumnAndTheForceBalance) {
  // One column of 30 spheres on the base: contact k-(k+1) carries (29 - k) m g; slab b
  // holds half of the branch of each contact it cuts: sigma_b = (F_{b-1} + F_b) / 2 / A.
  const int n = 30;
  const auto s = cubic_lattice(3.0, 0.5, n);
  ASSERT_EQ(s.particles.size(), static_cast<size_t>(n));
  const auto sp = stress_profile({s}, 1.0, 0.0);
  const double area = M_PI * 9.0;
  for (int b = 0; b < n; ++b) {
    const double below = b == 0 ? n * kMass * 0.5 / 0.5 : (n - b) * kMass;  // base branch spans 0..0.5
    const double above = (n - 1 - b) * kMass;
    const double expect = b == 0 ? (n * kMass * 0.5 + 0.5 * above) / area : 0.5 * (below + above) / area;
    EXPECT_NEAR(sp.sigma[b], expect, 1e-12) << "slab " << b;
  }
  Options o;
  o.plots = false;
  const auto r = analyze({s}, o);
  EXPECT_DOUBLE_EQ(r["force_balance"]["weight"].get<double>(), n * kMass);
  EXPECT_DOUBLE_EQ(r["force_balance"]["base"].get<double>(), n * kMass);
  EXPECT_DOUBLE_EQ(r["force_balance"]["wall"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(r["force_balance"]["residual"].get<double>(), 0.0);
}

TEST(Analyze, SeveralSnapshotsAreAveraged) {
  const auto a = cubic_lattice(8.0, 7.0, 20);
  Options o;
  o.plots = false;
  const auto one = analyze({a}, o), two = analyze({a, a}, o);
  EXPECT_DOUBLE_EQ(one["phi_bulk"].get<double>(), two["phi_bulk"].get<double>());
  EXPECT_EQ(two["snapshots"], 2);
  EXPECT_DOUBLE_EQ(one["stress_zz"]["sigma"][5].get<double>(), two["stress_zz"]["sigma"][5].get<double>());
}

TEST(Analyze, ReportHasTheInterfaceKeys) {
  const auto s = cubic_lattice(8.0, 7.0, 40);
  Options o;
  o.bottom_exclusion = 5.0;
  const auto r = analyze({s}, o);
  for (const char* k : {"particles", "height", "phi_bulk", "phi_radial", "wall_decay_length", "phi_vertical",
                        "coordination_core", "coordination_core_no_rattlers", "stress_zz", "force_balance", "fits",
                        "force_distributions", "zeta"})
    EXPECT_TRUE(r.contains(k)) << k;
  for (const char* k : {"janssen", "modified_janssen", "vanel_clement", "saturation_depth_over_R"})
    EXPECT_TRUE(r["fits"].contains(k)) << k;
  for (const char* k : {"bulk", "side_wall", "base"}) EXPECT_TRUE(r["force_distributions"][k].contains("fn")) << k;
  const auto dir = (std::filesystem::temp_directory_path() / "granpack-report-test").string();
  write_report(r, {s}, dir, false);
  EXPECT_TRUE(std::filesystem::exists(dir + "/report.json"));
}

}  // namespace
}  // namespace granpack::analysis

namespace granpack::analysis {
namespace {

TEST(Analyze, AShallowHydrostaticColumnIsNotCalledSaturated) {
  // The single column carries its full weight: sigma grows as rho g h all the way down.
  const auto s = cubic_lattice(3.0, 0.5, 60);
  Options o;
  o.plots = false;
  o.bottom_exclusion = 2.0;
  const auto r = analyze({s}, o);
  EXPECT_FALSE(r["fits"]["saturated"].get<bool>());
  EXPECT_TRUE(r["fits"].contains("note"));
}

}  // namespace
}  // namespace granpack::analysis
