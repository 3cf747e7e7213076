// Sweep files expand into the product of their axes, with readable names, groups that
// leave the seed out, and every case checked as a campaign.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/errors.hpp"
#include "protocols/sweep.hpp"
#include "test_paths.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

const char* kBase = R"({"name":"tiny","seed":1,"container":{"radius":3.0},
  "phases":[{"type":"pour","mode":"fixed","count":40,"height":10.0,"fill_fraction":0.3},
            {"type":"measure","name":"final","plots":"none"}]})";

json sweep_doc(const json& axes) { return {{"sweep", "s"}, {"base", json::parse(kBase)}, {"axes", axes}}; }

std::string error_of(const json& doc) {
  try {
    parse_sweep(doc, "sweep.json", ".");
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(Sweep, TheProductOfTheAxesWithReadableNamesAndSeedlessGroups) {
  const auto s =
      parse_sweep(sweep_doc({{"contact.mu_wall", {0.0, 0.5, 2.0}}, {"seed", {1, 2}}}), "sweep.json", ".", "/tmp/out");
  ASSERT_EQ(s.cases.size(), 6u);
  EXPECT_EQ(s.cases[0].name, "tiny-mu_wall0-seed1");
  EXPECT_EQ(s.cases[1].name, "tiny-mu_wall0-seed2");  // the last axis varies fastest
  EXPECT_EQ(s.cases[3].name, "tiny-mu_wall0.5-seed2");
  EXPECT_EQ(s.cases[5].name, "tiny-mu_wall2-seed2");
  EXPECT_EQ(s.cases[3].group, "tiny-mu_wall0.5");
  EXPECT_EQ(s.cases[2].group, s.cases[3].group);
  EXPECT_NE(s.cases[1].group, s.cases[2].group);
  EXPECT_EQ(s.cases[3].campaign["contact"]["mu_wall"].get<double>(), 0.5);
  EXPECT_EQ(s.cases[3].campaign["seed"].get<int>(), 2);
  EXPECT_EQ(s.cases[3].campaign["name"], "tiny-mu_wall0.5-seed2");
  EXPECT_EQ(s.cases[3].campaign["output"]["dir"], "/tmp/out/tiny-mu_wall0.5-seed2");
  EXPECT_EQ(s.cases[3].axis_values["contact.mu_wall"].get<double>(), 0.5);
  EXPECT_EQ(s.axes, (std::vector<std::string>{"contact.mu_wall", "seed"}));
}

TEST(Sweep, KeyPathsReachIntoArraysAndCreateObjects) {
  json doc = json::parse(kBase);
  set_by_path(doc, "phases.0.count", 77);
  set_by_path(doc, "numerics.skin", 0.3);
  EXPECT_EQ(doc["phases"][0]["count"], 77);
  EXPECT_EQ(doc["numerics"]["skin"], 0.3);
  EXPECT_THROW(set_by_path(doc, "phases.5.count", 1), std::invalid_argument);
  EXPECT_THROW(set_by_path(doc, "phases.x", 1), std::invalid_argument);
  EXPECT_THROW(set_by_path(doc, "seed.deeper", 1), std::invalid_argument);
  const auto s = parse_sweep(sweep_doc({{"phases.0.count", {30, 50}}}), "sweep.json", ".");
  EXPECT_EQ(s.cases[1].name, "tiny-count50");
  EXPECT_EQ(s.cases[1].campaign["phases"][0]["count"], 50);
}

TEST(Sweep, EveryCaseIsCheckedAsACampaignAndErrorsSayWhere) {
  const std::string bad_value = error_of(sweep_doc({{"contact.mu_wall", {0.5, -1.0}}}));
  EXPECT_NE(bad_value.find("sweep.json (case tiny-mu_wall-1)"), std::string::npos) << bad_value;
  EXPECT_NE(bad_value.find("/contact/mu_wall"), std::string::npos) << bad_value;
  const std::string unknown = error_of(sweep_doc({{"contact.mu_wal", {0.5}}}));
  EXPECT_NE(unknown.find("did you mean \"mu_wall\""), std::string::npos) << unknown;
  const std::string past = error_of(sweep_doc({{"phases.4.count", {1}}}));
  EXPECT_NE(past.find("/axes/phases.4.count"), std::string::npos) << past;
  EXPECT_NE(error_of(sweep_doc(json::object())).find("/axes: expected a non-empty object"), std::string::npos);
  EXPECT_NE(error_of(sweep_doc({{"seed", json::array()}})).find("/axes/seed: expected a non-empty array"),
            std::string::npos);
  EXPECT_NE(error_of(sweep_doc({{"output.dir", {"x"}}})).find("other than name and output"), std::string::npos);
  // The product is bounded: 101 x 100 cases is refused before anything is expanded.
  std::vector<int> many(100), more(101);
  EXPECT_NE(error_of(sweep_doc({{"seed", many}, {"phases.0.count", more}})).find("at most 10000 cases"),
            std::string::npos);
  json doc = sweep_doc({{"seed", {1}}});
  doc["extra"] = 1;
  EXPECT_NE(error_of(doc).find("/extra: unknown key"), std::string::npos) << error_of(doc);
  doc = sweep_doc({{"seed", {1}}});
  doc["sweep"] = "../up";
  EXPECT_NE(error_of(doc).find("/sweep: expected 1 to 100"), std::string::npos) << error_of(doc);
}

TEST(Sweep, AFolderMixesCampaignsAndSweepsIntoOneBatch) {
  const fs::path dir = test::scratch("sweep", "folder");
  fs::remove_all(dir);
  fs::create_directories(dir / "bases");
  std::ofstream(dir / "bases" / "tiny.json") << kBase;
  json a = json::parse(kBase), b = json::parse(kBase);
  a["name"] = "solo-seed1";
  b["name"] = "solo-seed2";
  b["seed"] = 2;
  std::ofstream(dir / "1-a.json") << a.dump();
  std::ofstream(dir / "2-b.json") << b.dump();
  std::ofstream(dir / "3-sweep.json") << R"({"sweep":"sw","base":"bases/tiny.json","axes":{"seed":[1,2]}})";
  const auto s = load_sweep(dir.string(), "/tmp/batch-out");
  ASSERT_EQ(s.cases.size(), 4u);
  EXPECT_EQ(s.name, "folder");
  EXPECT_EQ(s.cases[0].group, "solo");  // equal but for seed and name: one group
  EXPECT_EQ(s.cases[1].group, "solo");
  EXPECT_EQ(s.cases[2].name, "tiny-seed1");
  EXPECT_EQ(s.cases[3].group, "tiny");
  EXPECT_EQ(s.cases[3].campaign["output"]["dir"], "/tmp/batch-out/tiny-seed2");
  // Two files that name the same case are refused.
  std::ofstream(dir / "4-dup.json") << a.dump();
  EXPECT_THROW(load_sweep(dir.string()), InputError);
}

}  // namespace
}  // namespace granpack
