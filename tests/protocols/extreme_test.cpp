// Extreme campaigns stay stable: strong wall friction, mu = mu_w = 1, sedimentation without
// drag (fast impacts), a pour from 180 d.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "campaign_helpers.hpp"
#include "core/snapshot.hpp"
#include "protocols/runner.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

json run_and_summarize(const std::string& name, const std::string& text) {
  const std::string dir = (fs::temp_directory_path() / ("granpack-extreme-" + name)).string();
  fs::remove_all(dir);
  auto c = test::campaign_from(text);
  RunOptions o;
  o.out_dir = dir;
  const int rc = run_campaign(c, o);
  EXPECT_EQ(rc, 0) << name;
  std::ifstream in(dir + "/summary.json");
  return json::parse(in);
}

std::string pour_relax(const std::string& contact, double height, int count = 50, double relax_drag = 0.0) {
  return R"({"name":"x","contact":)" + contact + R"(,"container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":)" +
         std::to_string(count) + R"(,"height":)" + std::to_string(height) +
         R"(,"fill_fraction":0.3},{"type":"relax","ke_per_particle":1e-6,"max_time":400,"drag":)" +
         std::to_string(relax_drag) + R"(},
    {"type":"measure","name":"final","plots":"none","bottom_exclusion":0.5}],"checkpoint":{"every_steps":0}})";
}

void expect_sound(const json& s, double overlap_bound) {
  EXPECT_EQ(s["status"], "completed");
  EXPECT_LT(s["totals"]["max_overlap_over_d"].get<double>(), overlap_bound);
  const auto& m = s["phases"].back();
  EXPECT_LT(std::fabs(m["force_balance"]["residual"].get<double>()),
            0.08);  // a small pack at 1e-6 is near rest, not at rest
  for (const auto& p : s["phases"])
    EXPECT_LT(std::fabs(p["errors"]["energy_balance_residual"].get<double>()), 1e-3) << p["label"];
}

TEST(Extreme, StrongWallFriction) {
  expect_sound(run_and_summarize("muw2", pour_relax(R"({"mu":0.5,"mu_wall":2.0})", 12.0)), 0.02);
}

TEST(Extreme, FrictionOneEverywhere) {
  expect_sound(run_and_summarize("mu1", pour_relax(R"({"mu":1.0,"mu_wall":1.0})", 12.0)), 0.02);
}

TEST(Extreme, Frictionless) {
  expect_sound(run_and_summarize("mu0", pour_relax(R"({"mu":0.0,"mu_wall":0.0})", 12.0)), 0.02);
}

TEST(Extreme, PourFrom180Diameters) {
  // Impacts at sqrt(2 g 180) = 19 d/tau: the overlap at impact is v sqrt(m/kn) = 0.04 d.
  // A run without drag lets every sphere land at full speed; fast rebounds can leave a
  // sphere orbiting along the side wall, held up by friction and rolling without slip
  // (nothing dissipates rolling in this model), so the relax after it uses drag.
  const auto s = run_and_summarize("h180", R"({"name":"h180","container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":30,"height":180.0,"fill_fraction":0.3},{"type":"run","time":25.0},
    {"type":"relax","ke_per_particle":1e-6,"max_time":400,"drag":0.5},
    {"type":"measure","name":"final","plots":"none","bottom_exclusion":0.5}],"checkpoint":{"every_steps":0}})");
  expect_sound(s, 0.08);
  EXPECT_GT(s["totals"]["max_overlap_over_d"].get<double>(), 0.02);  // the impacts were fast
}

TEST(Extreme, SedimentationWithoutDrag) {
  const auto s = run_and_summarize("s1", R"({"name":"s1","container":{"radius":3.0,"base":"rough"},"phases":[
    {"type":"sediment","count":80,"drag":0.0},{"type":"run","time":10.0},
    {"type":"relax","ke_per_particle":1e-6,"max_time":400,"drag":0.5},
    {"type":"measure","name":"final","plots":"none","bottom_exclusion":0.5}],"checkpoint":{"every_steps":0}})");
  expect_sound(s, 0.08);
}

}  // namespace
}  // namespace granpack
