// The study summary: seed means and sample deviations per group, untrusted (null) values
// left out with the count saying so.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "analysis/study.hpp"

namespace granpack::analysis {
namespace {

CaseResult one(const std::string& group, int seed, double phi, json kappa) {
  json report = {{"phi_core", phi},
                 {"coordination_core", 4.0 + seed},
                 {"height", 30.0},
                 {"fits", {{"vanel_clement", {{"kappa", kappa}, {"a", 1.0}, {"l", 2.0}}}}}};
  return {
      group + "-seed" + std::to_string(seed), group, {{"contact.mu_wall", 0.5}, {"seed", seed}}, report, 10.0 * seed};
}

TEST(Study, SeedMeansAndDeviationsPerGroup) {
  std::vector<CaseResult> cases = {one("a", 1, 0.60, 1.0), one("a", 2, 0.62, 3.0), one("a", 3, 0.64, nullptr),
                                   one("b", 1, 0.58, 2.0)};
  const json s = summarize_study(cases, {"contact.mu_wall", "seed"});
  ASSERT_EQ(s["groups"].size(), 2u);
  const json& a = s["groups"][0];
  EXPECT_EQ(a["group"], "a");
  EXPECT_EQ(a["seeds"], 3);
  EXPECT_NEAR(a["phi_core"]["mean"].get<double>(), 0.62, 1e-12);
  EXPECT_NEAR(a["phi_core"]["std"].get<double>(), 0.02, 1e-12);  // sample deviation of 0.60, 0.62, 0.64
  EXPECT_EQ(a["vanel_clement_kappa"]["n"], 2);                   // the null of seed 3 is left out
  EXPECT_NEAR(a["vanel_clement_kappa"]["mean"].get<double>(), 2.0, 1e-12);
  EXPECT_NEAR(a["vanel_clement_kappa"]["std"].get<double>(), std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(a["wall_seconds"]["mean"].get<double>(), 20.0, 1e-12);
  EXPECT_EQ(a["axes"], json({{"contact.mu_wall", 0.5}}));
  const json& b = s["groups"][1];
  EXPECT_TRUE(b["phi_core"]["std"].is_null());  // one seed: no spread
  EXPECT_EQ(b["phi_section"]["n"], 0);          // absent from the reports

  const auto dir = (std::filesystem::temp_directory_path() / "granpack-study-test").string();
  write_study_summary(s, cases, dir, false);
  std::ifstream csv(dir + "/summary.csv");
  std::string header, row;
  std::getline(csv, header);
  std::getline(csv, row);
  EXPECT_EQ(header.rfind("group,seeds,contact.mu_wall,mu_wall_mean,mu_wall_std,phi_core_mean,phi_core_std", 0), 0u)
      << header;
  EXPECT_EQ(row.rfind("a,3,0.5,,,0.62", 0), 0u) << row;  // the synthetic reports hold no mu_wall
}

}  // namespace
}  // namespace granpack::analysis
