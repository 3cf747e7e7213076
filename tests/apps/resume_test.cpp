// kill -9 at random moments and --resume: the final snapshot equals, to the bit, that of
// a run never interrupted (also with another thread count). scripts/kill_resume.sh runs
// many more rounds than this bounded test.
#include <gtest/gtest.h>

#include "test_paths.hpp"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <chrono>
#include <functional>
#include <sstream>
#include <vector>

#include "core/checkpoint.hpp"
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

// A hopper with an outlet and rolling resistance: pour, relax, a discharge (particles
// removed while it runs), measure. The cone's wall history, the rolling history and the
// discharge's samples go through checkpoints.
const char* kDischargeCampaign = R"({"name":"kd","seed":4,"timestep":4e-4,"contact":{"rolling_friction":0.1},
  "container":{"radius":4.0,"shape":"hopper","hopper_half_angle":30,"cone_top":2.0,"outlet_diameter":4.0},
  "phases":[
  {"type":"sediment","count":80,"bottom":4.0,"velocity_spread":1.0,"time":4.0},
  {"type":"discharge","time":4.0,"sample_interval":0.5},
  {"type":"measure","name":"final","plots":"none"}],
  "checkpoint":{"every_steps":1500,"keep":2},"output":{"log_every_steps":1000}})";

std::string file_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string tag_of(const char* campaign) {
  return campaign == kCampaign ? "pour" : campaign == kSedimentCampaign ? "sediment" : "discharge";
}

class KillAndResumeCampaigns : public ::testing::TestWithParam<const char*> {};

TEST_P(KillAndResumeCampaigns, BitIdenticalAfterRandomKills) {
  const std::string tag = tag_of(GetParam());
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
    auto first =
        test::run_granpack({"run", campaign, "--out", dir, "--threads", "1"}, static_cast<int>(when(gen) * total_ms));
    if (first.status == 0) continue;  // finished before the kill
    ASSERT_EQ(first.status, -SIGKILL) << first.output;
    // Resume, with another thread count on odd rounds.
    auto second = test::run_granpack(
        {"run", campaign, "--out", dir, "--resume", "--threads", round % 2 ? "2" : "1", "--threads-from", "0"});
    ASSERT_EQ(second.status, 0) << second.output;
    ++resumed;
    std::string why;
    if (file_text(dir + "/discharge.csv") != file_text(ref_dir + "/discharge.csv")) why = "discharge.csv differs";
    if (why.empty() && same_snapshots(expect, read_snapshot(dir + "/snapshots/final.h5"), why))
      ++identical;
    else
      ADD_FAILURE() << "round " << round << ": " << why << "\n" << second.output;
  }
  EXPECT_EQ(resumed, 3);
  EXPECT_EQ(identical, resumed);
}

INSTANTIATE_TEST_SUITE_P(PourSedimentDischarge, KillAndResumeCampaigns,
                         ::testing::Values(kCampaign, kSedimentCampaign, kDischargeCampaign),
                         [](const ::testing::TestParamInfo<const char*>& info) { return tag_of(info.param); });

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

// A corpus of damaged checkpoint folders, made from a finished run: each kind of damage
// to the newest checkpoint or the manifest. Every resume ends by itself (no signal, well
// under 10 s past the run's own time), from an older checkpoint or from the start, to the
// same bits as the undamaged run, and touches nothing outside its folder.
struct Damage {
  const char* name;
  std::function<void(const fs::path& dir, const fs::path& newest, const fs::path& outside)> apply;
};

void flip_byte(const fs::path& file, double where) {
  std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
  const auto at = static_cast<std::streamoff>(where * static_cast<double>(fs::file_size(file)));
  f.seekg(at);
  char c = 0;
  f.get(c);
  f.seekp(at);
  f.put(static_cast<char>(c ^ 0x5a));
}

void edit_manifest(const fs::path& dir, const std::function<void(std::string&)>& edit) {
  const fs::path m = dir / "checkpoints" / "manifest.json";
  std::stringstream ss;
  ss << std::ifstream(m).rdbuf();
  std::string text = ss.str();
  edit(text);
  std::ofstream(m, std::ios::trunc) << text;
}

// Rewrites a checkpoint through granpack's own writer (so its CRC is valid) with its
// meta changed, and drops the manifest: only the contents can tell it is unusable.
void rewrite_meta(const fs::path& dir, const fs::path& newest, const std::function<void(CheckpointMeta&)>& edit) {
  Checkpoint c = read_checkpoint_file(newest.string());
  edit(c.meta);
  write_checkpoint_file(newest.string(), c);
  fs::remove(dir / "checkpoints" / "manifest.json");
}

const std::vector<Damage>& damages() {
  static const std::vector<Damage> list = {
      {"truncated to half", [](auto&, auto& newest, auto&) { fs::resize_file(newest, fs::file_size(newest) / 2); }},
      {"truncated to nothing", [](auto&, auto& newest, auto&) { fs::resize_file(newest, 0); }},
      {"one byte flipped in the data", [](auto&, auto& newest, auto&) { flip_byte(newest, 0.6); }},
      {"one byte flipped in the header", [](auto&, auto& newest, auto&) { flip_byte(newest, 0.001); }},
      {"flipped, manifest gone",
       [](auto& dir, auto& newest, auto&) {
         flip_byte(newest, 0.6);
         fs::remove(dir / "checkpoints" / "manifest.json");
       }},
      {"flipped, manifest without CRC",
       [](auto& dir, auto& newest, auto&) {
         flip_byte(newest, 0.6);
         edit_manifest(dir, [](std::string& t) {
           for (size_t at; (at = t.find("\"crc32\"")) != std::string::npos;) t.replace(at, 7, "\"crc_0\"");
         });
       }},
      {"manifest not JSON",
       [](auto& dir, auto&, auto&) { edit_manifest(dir, [](std::string& t) { t = "{\"checkpoints\": ["; }); }},
      {"manifest names a file outside the folder",
       [](auto& dir, auto& newest, auto& outside) {
         const std::string name = newest.filename().string();
         edit_manifest(dir, [&](std::string& t) { t.replace(t.find(name), name.size(), outside.string()); });
       }},
      {"manifest names the wrong step",
       [](auto& dir, auto& newest, auto&) {
         const std::string name = newest.filename().string();
         edit_manifest(dir, [&](std::string& t) { t.replace(t.find(name), name.size(), "ckpt-000000000001.h5"); });
       }},
      {"newest replaced by a folder",
       [](auto&, auto& newest, auto&) {
         fs::remove(newest);
         fs::create_directories(newest);
       }},
      {"newest is a link to a file outside",
       [](auto&, auto& newest, auto& outside) {
         fs::remove(newest);
         fs::create_symlink(outside, newest);
       }},
      {"valid CRC, runner state not JSON",
       [](auto& dir, auto& newest, auto&) {
         rewrite_meta(dir, newest, [](CheckpointMeta& m) { m.runner_state = "{"; });
       }},
      {"valid CRC, runner state without its phase entry",
       [](auto& dir, auto& newest, auto&) {
         rewrite_meta(dir, newest, [](CheckpointMeta& m) { m.runner_state = R"({"phases": [], "wall_seconds": 1})"; });
       }},
      {"valid CRC, phase index past the campaign's phases",
       [](auto& dir, auto& newest, auto&) {
         rewrite_meta(dir, newest, [](CheckpointMeta& m) { m.phase_index = 99; });
       }},
      {"every checkpoint truncated",
       [](auto& dir, auto&, auto&) {
         for (auto& e : fs::directory_iterator(dir / "checkpoints"))
           if (e.path().extension() == ".h5") fs::resize_file(e.path(), 100);
       }},
  };
  return list;
}

TEST(KillAndResume, EveryKindOfDamageResumesToTheSameBitsAndTouchesNothingOutside) {
  const std::string campaign = temp("damage.json");
  std::ofstream(campaign) << kCampaign;
  const fs::path good = temp("undamaged");
  fs::remove_all(good);
  ASSERT_EQ(test::run_granpack({"run", campaign, "--out", good.string()}).status, 0);
  const Snapshot expect = read_snapshot(good.string() + "/snapshots/final.h5");
  const fs::path outside = temp("outside-sentinel.h5");
  const std::string sentinel = "a file of the user's, outside every output folder";
  for (const auto& d : damages()) {
    SCOPED_TRACE(d.name);
    std::ofstream(outside, std::ios::trunc) << sentinel;
    const fs::path dir = temp("damaged-copy");
    fs::remove_all(dir);
    fs::copy(good, dir, fs::copy_options::recursive);
    fs::remove(dir / "snapshots" / "final.h5");
    std::vector<fs::path> cks;
    for (auto& e : fs::directory_iterator(dir / "checkpoints"))
      if (e.path().extension() == ".h5") cks.push_back(e.path());
    std::sort(cks.begin(), cks.end());
    ASSERT_FALSE(cks.empty());
    d.apply(dir, cks.back(), outside);
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = test::run_granpack({"run", campaign, "--out", dir.string(), "--resume"});
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_EQ(r.status, 0) << r.output;
    EXPECT_LT(s, 30.0) << "a resume that takes this long hangs";
    std::string why;
    if (r.status == 0) {
      EXPECT_TRUE(same_snapshots(expect, read_snapshot(dir.string() + "/snapshots/final.h5"), why)) << why;
    }
    std::stringstream left;
    left << std::ifstream(outside).rdbuf();
    EXPECT_EQ(left.str(), sentinel) << "a file outside the output folder was changed";
    EXPECT_TRUE(fs::exists(outside)) << "a file outside the output folder was deleted";
  }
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
  // The folder's campaign.json says whose run it holds: refused before anything is read.
  auto r = test::run_granpack({"run", b, "--out", dir, "--resume"});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("holds the outputs of another run"), std::string::npos) << r.output;
  // Without it, the checkpoints themselves say which campaign wrote them.
  fs::remove(dir + "/campaign.json");
  r = test::run_granpack({"run", b, "--out", dir, "--resume"});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("different campaign"), std::string::npos) << r.output;
}

}  // namespace
}  // namespace granpack
