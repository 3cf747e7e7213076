// kill -9 at random moments and --resume: the final snapshot equals, to the bit, that of
// a run never interrupted (also with another thread count). scripts/kill_resume.sh runs
// many more rounds than this bounded test.
#include <gtest/gtest.h>

#include "test_paths.hpp"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "core/snapshot.hpp"
#include "process.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

std::string temp(const std::string& name) { return test::scratch("resume", name); }

// Pour, sediment-free relax and measure; checkpoints every 1500 steps.
const char* kCampaign = R"({"name":"kr","seed":5,"container":{"radius":3.0},"phases":[
  {"type":"pour","mode":"fixed","count":70,"height":12.0,"fill_fraction":0.3},
  {"type":"relax","ke_per_particle":1e-5,"max_time":60.0},
  {"type":"run","steps":3000},
  {"type":"measure","name":"final","plots":"none"}],
  "checkpoint":{"every_steps":1500,"keep":2},"output":{"log_every_steps":1000}})";

bool same_snapshots(const Snapshot& a, const Snapshot& b, std::string& why) {
  if (snapshots_identical(a, b)) return true;
  why = a.step != b.step ? "steps differ" : "particles or contacts differ";
  return false;
}

// A sedimentation (S2 on a rough base) and a relax with drag.
const char* kSedimentCampaign = R"({"name":"ks","seed":9,"container":{"radius":3.0,"base":"rough"},"phases":[
  {"type":"sediment","count":60,"drag":0.2,"time":6.0},
  {"type":"relax","ke_per_particle":1e-5,"max_time":60.0,"drag":0.2},
  {"type":"measure","name":"final","plots":"none"}],
  "checkpoint":{"every_steps":1500,"keep":2},"output":{"log_every_steps":1000}})";

class KillAndResumeCampaigns : public ::testing::TestWithParam<const char*> {};

TEST_P(KillAndResumeCampaigns, BitIdenticalAfterRandomKills) {
  const std::string tag = GetParam() == kCampaign ? "pour" : "sediment";
  const std::string campaign = temp("kr-" + tag + ".json");
  std::ofstream(campaign) << GetParam();
  const std::string ref_dir = temp("reference-" + tag);
  fs::remove_all(ref_dir);
  const auto t0 = std::chrono::steady_clock::now();
  auto ref = test::run_granpack({"run", campaign, "--out", ref_dir, "--threads", "1"});
  ASSERT_EQ(ref.status, 0) << ref.output;
  const double total_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const Snapshot expect = read_snapshot(ref_dir + "/snapshots/final.h5");

  std::mt19937 gen(2026);
  std::uniform_real_distribution<double> when(0.1, 0.7);
  int resumed = 0, identical = 0;
  // Three interrupted rounds (a round whose run finished before its kill is not counted).
  for (int round = 0; round < 10 && resumed < 3; ++round) {
    const std::string dir = temp(tag + "-round" + std::to_string(round));
    fs::remove_all(dir);
    auto first = test::run_granpack({"run", campaign, "--out", dir, "--threads", "1"},
                                    static_cast<int>(when(gen) * total_ms));
    if (first.status == 0) continue;  // finished before the kill
    ASSERT_EQ(first.status, -SIGKILL) << first.output;
    // Resume, with another thread count on odd rounds.
    auto second = test::run_granpack({"run", campaign, "--out", dir, "--resume", "--threads", round % 2 ? "2" : "1"});
    ASSERT_EQ(second.status, 0) << second.output;
    ++resumed;
    std::string why;
    if (same_snapshots(expect, read_snapshot(dir + "/snapshots/final.h5"), why)) ++identical;
    else ADD_FAILURE() << "round " << round << ": " << why << "\n" << second.output;
  }
  EXPECT_EQ(resumed, 3);
  EXPECT_EQ(identical, resumed);
}

INSTANTIATE_TEST_SUITE_P(PourAndSediment, KillAndResumeCampaigns, ::testing::Values(kCampaign, kSedimentCampaign),
                         [](const ::testing::TestParamInfo<const char*>& info) {
                           return std::string(info.param == kCampaign ? "pour" : "sediment");
                         });

TEST(KillAndResume, DamagedNewestCheckpointFallsBackToTheOlderOne) {
  const std::string campaign = temp("kr2.json");
  std::ofstream(campaign) << kCampaign;
  const std::string dir = temp("damaged");
  fs::remove_all(dir);
  ASSERT_EQ(test::run_granpack({"run", campaign, "--out", dir}).status, 0);
  const Snapshot expect = read_snapshot(dir + "/snapshots/final.h5");
  // Damage the newest checkpoint and resume: it is rejected with a message naming it, the
  // older one is used, and the result is the same.
  std::vector<fs::path> cks;
  for (auto& e : fs::directory_iterator(dir + "/checkpoints"))
    if (e.path().extension() == ".h5") cks.push_back(e.path());
  std::sort(cks.begin(), cks.end());
  ASSERT_EQ(cks.size(), 2u);
  fs::resize_file(cks.back(), fs::file_size(cks.back()) / 2);
  fs::remove(dir + "/snapshots/final.h5");
  const auto r = test::run_granpack({"run", campaign, "--out", dir, "--resume"});
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find(cks.back().filename().string()), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("truncated"), std::string::npos) << r.output;
  std::string why;
  EXPECT_TRUE(same_snapshots(expect, read_snapshot(dir + "/snapshots/final.h5"), why)) << why;
}

TEST(KillAndResume, ResumeRefusesCheckpointsOfAnotherCampaign) {
  const std::string a = temp("ka.json"), b = temp("kb.json");
  std::ofstream(a) << kCampaign;
  std::string other = kCampaign;
  other.replace(other.find("\"seed\":5"), 8, "\"seed\":6");
  std::ofstream(b) << other;
  const std::string dir = temp("other");
  fs::remove_all(dir);
  ASSERT_EQ(test::run_granpack({"run", a, "--out", dir}).status, 0);
  const auto r = test::run_granpack({"run", b, "--out", dir, "--resume"});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("different campaign"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace granpack
