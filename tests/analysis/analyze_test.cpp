// The measurements on hand-built snapshots whose answers are known.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>

#include "analysis/fits.hpp"
#include "core/errors.hpp"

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
  EXPECT_EQ(r["phi_bulk"], r["phi_section"]);
  EXPECT_EQ(r["core_radius"].get<double>(), 7.0);  // R - 5 d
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
  for (const char* k : {"particles", "height", "phi_bulk", "phi_core", "phi_section", "phi_radial", "wall_decay_length",
                        "phi_vertical", "coordination_core", "coordination_core_no_rattlers", "stress_zz",
                        "force_balance", "fits", "force_distributions", "zeta"})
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

namespace granpack::analysis {
namespace {

TEST(Analyze, CoreFractionAgainstAPointGridOracle) {
  // The cubic lattice again; the fraction inside the core cylinder r < 3.3, 2 < z < 6 by
  // Monte Carlo: 4e6 uniform points in the cylinder, each tested against its nearest
  // lattice sphere (an oracle independent of the exact sphere-cylinder volumes); its
  // standard error is sqrt(p (1 - p) / N) = 2.5e-4, the tolerance 4 of them.
  const auto s = cubic_lattice(12.0, 11.0, 8);
  const double rc = 3.3, z1 = 2.0, z2 = 6.0;
  std::mt19937_64 gen(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const size_t total = 4000000;
  size_t inside = 0;
  for (size_t n = 0; n < total; ++n) {
    const double r = rc * std::sqrt(u(gen)), t = 2.0 * M_PI * u(gen), z = z1 + (z2 - z1) * u(gen);
    const double x = r * std::cos(t), y = r * std::sin(t);
    const double cx = std::round(x), cy = std::round(y), cz = std::floor(z) + 0.5;
    if ((x - cx) * (x - cx) + (y - cy) * (y - cy) + (z - cz) * (z - cz) < 0.25) ++inside;
  }
  EXPECT_NEAR(packing_fraction_in_cylinder(s, rc, z1, z2), double(inside) / total, 1e-3);
  // A narrow container takes the inner half of the radius as its core.
  Options o;
  o.plots = false;
  EXPECT_EQ(analyze({cubic_lattice(8.0, 7.0, 30)}, o)["core_radius"].get<double>(), 4.0);
}

TEST(Analyze, LayeringDecayOfAKnownProfile) {
  // phi(r) = phi_core + A exp(-xi / lambda) cos(2 pi xi / 0.9) with shell noise, xi = R - r.
  const double R = 15.0, phi_core = 0.6, lambda = 1.5;
  std::mt19937 gen(7);
  std::normal_distribution<double> noise(0.0, 0.004);
  std::vector<double> r, phi;
  for (double x = 0.05; x < R; x += 0.1) {
    const double xi = R - x;
    r.push_back(x);
    phi.push_back(phi_core + 0.4 * std::exp(-xi / lambda) * std::cos(2 * M_PI * xi / 0.9) + noise(gen));
  }
  const auto d = layering_decay(r, phi, phi_core, R, R - 5.0);
  ASSERT_TRUE(d.length) << d.reason;
  EXPECT_NEAR(*d.length, lambda, 0.15 * lambda);
  // The noise estimate holds the shell noise and what layering is left in the core shells.
  EXPECT_GT(d.noise, 0.0035);
  EXPECT_LT(d.noise, 0.007);
  EXPECT_GE(d.windows, 4u);
  // The envelope reaches twice the noise where 0.4 exp(-xi/1.5) = 0.008: xi = 5.9 d.
  EXPECT_NEAR(d.extent, 5.5, 1.5);
  // No layering at all: no length, and the reason says so.
  std::vector<double> flat(phi.size(), phi_core);
  for (auto& v : flat) v += noise(gen);
  const auto none = layering_decay(r, flat, phi_core, R, R - 5.0);
  EXPECT_FALSE(none.length);
  EXPECT_FALSE(none.reason.empty());
}

TEST(Analyze, BaseRegionEndsWhereTheUptickEnds) {
  // A Vanel-Clement profile (a = 3, l = 8, rho g = 1.1) over 50 d with an uptick of 30 %
  // of the saturated stress in the lowest 6 d above the base at z = 2.
  const double rho_g = 1.1, a = 3.0, l = 8.0, base = 2.0, height = 52.0;
  StressProfile sp;
  std::mt19937 gen(3);
  std::normal_distribution<double> noise(0.0, 0.02);
  for (double z = base + 0.5; z < height; z += 1.0) {
    double s = vanel_clement(a, l, rho_g, height - z) + noise(gen);
    if (z - base < 6.0) s += 0.3 * rho_g * (a + l);
    sp.z.push_back(z);
    sp.sigma.push_back(s);
  }
  EXPECT_EQ(base_region_height(sp, base, height, rho_g), 6.0);
  // Without an uptick the base region is the minimum.
  for (size_t k = 0; k < sp.z.size(); ++k)
    if (sp.z[k] - base < 6.0) sp.sigma[k] -= 0.3 * rho_g * (a + l);
  EXPECT_LE(base_region_height(sp, base, height, rho_g), 1.0);
}

TEST(Analyze, AStraySphereHighAboveDoesNotMoveThePackHeight) {
  auto s = cubic_lattice(8.0, 7.0, 30);
  Options o;
  o.plots = false;
  const double before = analyze({s}, o)["height"].get<double>();
  s.particles.append({999999, {0.0, 0.0, 200.0}, {}, {}, 1.0, kMass, false});
  EXPECT_NEAR(analyze({s}, o)["height"].get<double>(), before, 1e-9);
  EXPECT_NEAR(before, 30.0, 0.5);
}

TEST(Analyze, RefusesWhatCannotBeMeasured) {
  Options o;
  o.plots = false;
  auto bad = cubic_lattice(4.0, 3.0, 5);
  bad.particles.position[3].z = std::nan("");
  EXPECT_THROW(analyze({bad}, o), InputError);
  bad = cubic_lattice(4.0, 3.0, 5);
  bad.particles.diameter[2] = 0.0;
  EXPECT_THROW(analyze({bad}, o), InputError);
  // Outside the container, or beyond any height or radius a campaign can make: the
  // profiles would be binned over it (found by tests/fuzz/fuzz_stored_state).
  for (const Vec3 where : {Vec3{0.0, 0.0, -1e300}, Vec3{0.0, 0.0, 1e300}, Vec3{9.0, 0.0, 2.0}}) {
    bad = cubic_lattice(4.0, 3.0, 5);
    bad.particles.position[1] = where;
    EXPECT_THROW(analyze({bad}, o), InputError) << where.x << " " << where.z;
  }
  bad = cubic_lattice(4.0, 3.0, 5);
  bad.container_radius = 1e300;
  EXPECT_THROW(analyze({bad}, o), InputError);
  // A wall contact whose point lies far off the walls (the stress profile bins its branch
  // vector: found by tests/fuzz/fuzz_stored_state), or a contact with a non-finite force.
  const auto lattice = cubic_lattice(4.0, 3.0, 5);
  const int64_t first = lattice.particles.id[0];
  for (const Vec3 point : {Vec3{0.0, 0.0, 1e300}, Vec3{0.0, 0.0, -5.0}, Vec3{40.0, 0.0, 1.0}}) {
    bad = lattice;
    bad.contacts.push_back({first, kBaseId, {0.0, 0.0, 1.0}, {}, point, {}});
    EXPECT_THROW(analyze({bad}, o), InputError) << point.x << " " << point.z;
  }
  bad = lattice;
  bad.contacts.push_back({first, kBaseId, {0.0, 0.0, INFINITY}, {}, {0.0, 0.0, 0.0}, {}});
  EXPECT_THROW(analyze({bad}, o), InputError);
  bad = lattice;
  bad.contacts.push_back({first, kBaseId, {0.0, 0.0, 1.0}, {}, {0.0, 0.0, 0.0}, {}});
  EXPECT_NO_THROW(analyze({bad}, o));
  // A hopper whose cone closes above the base, or has no angle (its slabs there would
  // have no volume); a sound one is measured, and not averaged with a cylinder.
  for (const auto& [angle, top] : {std::pair{80.0, 100.0}, std::pair{0.0, 1.0}, std::pair{30.0, -1.0}}) {
    bad = lattice;
    bad.hopper = true, bad.hopper_half_angle = angle, bad.cone_top = top;
    EXPECT_THROW(analyze({bad}, o), InputError) << angle << " " << top;
  }
  auto hopper = lattice;
  hopper.hopper = true, hopper.hopper_half_angle = 30.0, hopper.cone_top = 1.0;
  EXPECT_NO_THROW(analyze({hopper}, o));
  EXPECT_THROW(analyze({hopper, lattice}, o), InputError);
  hopper.cone_top = 4.0;  // the lattice's 5 layers end below 2 d above it: nothing to measure
  EXPECT_THROW(analyze({hopper}, o), InputError);
  // Snapshots of two different campaigns (not just two seeds) are not averaged.
  auto a = cubic_lattice(4.0, 3.0, 5), b = a;
  a.campaign = R"({"name":"x","seed":1,"contact":{"mu":0.5}})";
  b.campaign = R"({"name":"y","seed":2,"contact":{"mu":0.5}})";
  EXPECT_NO_THROW(analyze({a, b}, o));
  b.campaign = R"({"name":"y","seed":2,"contact":{"mu":1.0}})";
  EXPECT_THROW(analyze({a, b}, o), InputError);
}

TEST(Analyze, UntrustedFitsAreNullWithAReason) {
  // The hydrostatic column: no saturation in the data, so every fit is null with the
  // reason, and the P(zeta) regions say why they are empty.
  const auto s = cubic_lattice(3.0, 0.5, 60);
  Options o;
  o.plots = false;
  const auto r = analyze({s}, o);
  for (const char* k : {"janssen", "modified_janssen", "vanel_clement"}) {
    EXPECT_TRUE(r["fits"][k]["l"].is_null()) << k;
    EXPECT_FALSE(r["fits"][k]["trusted"].get<bool>()) << k;
    EXPECT_FALSE(r["fits"][k]["reason"].get<std::string>().empty()) << k;
  }
  EXPECT_TRUE(r["fits"]["saturation_depth_over_R"].is_null());
  EXPECT_TRUE(r["zeta"]["regions"].contains("saturated_reason"));
  EXPECT_TRUE(r["zeta"]["regions"].contains("hydrostatic_reason"));
}

}  // namespace
}  // namespace granpack::analysis

namespace granpack::analysis {
namespace {

// A pack too shallow for any fit: its stress figure says why (the report's note), not a
// bare curve.
TEST(Analyze, TheStressFigureOfAPackTooShallowForAFitGivesTheReason) {
  const auto s = cubic_lattice(8.0, 7.0, 4);
  const auto r = analyze({s}, Options{});
  ASSERT_FALSE(r["fits"].contains("rho_g")) << "expected a pack without any fit";
  ASSERT_TRUE(r["fits"]["note"].is_string());
  const auto dir = (std::filesystem::temp_directory_path() / "granpack-shallow-figure-test").string();
  std::filesystem::remove_all(dir);
  write_report(r, {s}, dir, true);
  std::ifstream in(dir + "/plots.gp");
  ASSERT_TRUE(in) << "no plot script (is gnuplot installed?)";
  const std::string script((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(script.find("no fit: " + r["fits"]["note"].get<std::string>()), std::string::npos) << script;
}

}  // namespace
}  // namespace granpack::analysis
