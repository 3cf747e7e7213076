// granpack batch: twelve small campaigns two at a time; killed with -9 mid-way and
// started again, it ends with the snapshots of an uninterrupted batch, to the bit; a
// completed batch runs nothing again; the summary groups the seeds.
#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/snapshot.hpp"
#include "protocols/batch.hpp"
#include "protocols/campaign.hpp"
#include "process.hpp"
#include "test_paths.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

// 4 wall frictions x 3 seeds: a short pour, a relax, a measurement; checkpoints often
// enough that a kill lands between them.
const char* kSweep = R"({"sweep":"bt","base":{"name":"bt","seed":1,"container":{"radius":3.0},
  "phases":[{"type":"pour","mode":"fixed","count":30,"height":8.0,"fill_fraction":0.3},
            {"type":"relax","ke_per_particle":1e-4,"max_time":8.0},
            {"type":"measure","name":"final","plots":"none"}],
  "checkpoint":{"every_steps":1000,"keep":2},"output":{"log_every_steps":1000}},
  "axes":{"contact.mu_wall":[0.0,0.5,1.0,2.0],"seed":[1,2,3]}})";

std::string sweep_file() {
  const std::string path = test::scratch("batch", "sweep.json");
  std::ofstream(path) << kSweep;
  return path;
}

nlohmann::json read_json(const std::string& path) {
  std::ifstream in(path);
  return nlohmann::json::parse(in);
}

// Cases of a batch still running after the batch itself was killed.
int orphans_writing_into(const std::string& dir) {
  int n = 0;
  for (const auto& e : fs::directory_iterator("/proc")) {
    std::ifstream in(e.path() / "cmdline");
    std::stringstream ss;
    ss << in.rdbuf();
    if (ss.str().find(dir + "/cases/") != std::string::npos) ++n;
  }
  return n;
}

TEST(Batch, KilledAndStartedAgainItEndsWithTheUninterruptedSnapshots) {
  const std::string sweep = sweep_file();
  const std::string ref = test::scratch("batch", "reference"), cut = test::scratch("batch", "killed");
  fs::remove_all(ref);
  fs::remove_all(cut);
  const auto whole = test::run_granpack({"batch", sweep, "--out", ref, "--jobs", "2", "--threads", "1"});
  ASSERT_EQ(whole.status, 0) << whole.output;

  // Killed part-way (some cases done, one caught after its first checkpoint and before its
  // end), then started again.
  auto some_cases_done_and_one_mid_run = [&] {
    int done = 0;
    bool mid_run = false;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(cut, ec)) {
      if (!fs::exists(e.path() / "campaign.json")) continue;
      if (fs::exists(e.path() / "snapshots" / "final.h5"))
        ++done;
      else if (fs::exists(e.path() / "checkpoints" / "manifest.json"))
        mid_run = true;
    }
    return done >= 2 && mid_run;
  };
  const auto killed = test::run_granpack_killed_when({"batch", sweep, "--out", cut, "--jobs", "2", "--threads", "1"},
                                                     some_cases_done_and_one_mid_run);
  ASSERT_EQ(killed.status, -SIGKILL) << killed.output;
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(orphans_writing_into(cut), 0) << "cases outlived their batch";
  const auto again = test::run_granpack({"batch", sweep, "--out", cut, "--jobs", "2", "--threads", "1"});
  ASSERT_EQ(again.status, 0) << again.output;
  EXPECT_NE(again.output.find("already completed"), std::string::npos) << again.output;

  const auto status = read_json(cut + "/batch.json");
  ASSERT_EQ(status["cases"].size(), 12u);
  int resumed = 0;
  for (const auto& c : status["cases"]) {
    const std::string name = c["name"];
    EXPECT_TRUE(c["status"] == "completed" || c["status"] == "relax_time_limit") << name << ": " << c["status"];
    const Snapshot a = read_snapshot(ref + "/" + name + "/snapshots/final.h5");
    const Snapshot b = read_snapshot(cut + "/" + name + "/snapshots/final.h5");
    EXPECT_TRUE(snapshots_identical(a, b)) << name;
    std::ifstream log(cut + "/logs/" + name + ".log");
    std::stringstream ss;
    ss << log.rdbuf();
    resumed += ss.str().find("resumed from the checkpoint") != std::string::npos;
  }
  EXPECT_GE(resumed, 1) << "no case was caught mid-run by the kill";

  // A completed batch runs nothing.
  const auto third = test::run_granpack({"batch", sweep, "--out", cut, "--jobs", "2"});
  ASSERT_EQ(third.status, 0) << third.output;
  EXPECT_NE(third.output.find("12 already completed, 0 to run"), std::string::npos) << third.output;

  // The summary: four groups of three seeds, the CSV one row each.
  const auto summary = read_json(cut + "/summary.json");
  ASSERT_EQ(summary["groups"].size(), 4u);
  for (const auto& g : summary["groups"]) {
    EXPECT_EQ(g["seeds"], 3);
    EXPECT_EQ(g["coordination_core"]["n"], 3);
    EXPECT_TRUE(g["axes"].contains("contact.mu_wall"));
    EXPECT_FALSE(g["axes"].contains("seed"));
  }
  EXPECT_EQ(summary["groups"][1]["group"], "bt-mu_wall0.5");
  std::ifstream csv(cut + "/summary.csv");
  std::string line;
  int rows = 0;
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, 5);
}

TEST(Batch, AFolderReusedForAnotherCampaignIsNotTakenForThisCase) {
  namespace fs = std::filesystem;
  const fs::path dir = test::scratch("batch", "reused");
  fs::create_directories(dir);
  const json campaign = json::parse(R"({"name": "c", "container": {"radius": 3.0},
      "phases": [{"type": "run", "steps": 10}]})");
  std::ofstream(dir / "summary.json") << R"({"status": "completed"})";
  // The same campaign as an older version wrote it (without a key added since, and
  // another output folder): still this case.
  auto older = parse_campaign(campaign, "c.json").filled;
  older["output"].erase("trajectory_every_steps");
  older["output"]["dir"] = "elsewhere";
  std::ofstream(dir / "campaign.json") << older.dump(2);
  EXPECT_TRUE(case_completed(dir.string(), &campaign));
  // Another campaign's results: not this case's.
  auto other = older;
  other["container"]["radius"] = 4.0;
  std::ofstream(dir / "campaign.json") << other.dump(2);
  EXPECT_FALSE(case_completed(dir.string(), &campaign));
  std::ofstream(dir / "campaign.json") << "{ not json";
  EXPECT_FALSE(case_completed(dir.string(), &campaign));
  // One this version no longer reads (a key it now refuses): the case's own when it bears
  // the case's name, as an older version wrote it.
  auto unreadable = older;
  unreadable["retired_key"] = 1;
  std::ofstream(dir / "campaign.json") << unreadable.dump(2);
  EXPECT_TRUE(case_completed(dir.string(), &campaign));
  unreadable["name"] = "another";
  std::ofstream(dir / "campaign.json") << unreadable.dump(2);
  EXPECT_FALSE(case_completed(dir.string(), &campaign));
}

TEST(Runner, ASummarySaysRunningUntilTheRunEnds) {
  namespace fs = std::filesystem;
  const fs::path out = test::scratch("batch", "running");
  fs::remove_all(out);
  fs::create_directories(out);
  std::ofstream(out / "summary.json") << R"({"status": "completed"})";  // an earlier run's
  const std::string campaign = test::scratch("batch", "long.json");
  std::ofstream(campaign) << R"({"name": "long", "container": {"radius": 3.0},
      "phases": [{"type": "pour", "mode": "fixed", "count": 60, "height": 8.0, "fill_fraction": 0.3},
                 {"type": "run", "steps": 100000000}], "checkpoint": {"every_steps": 0}})";
  // Killed after 6 s: long enough for a loaded machine (both cores busy with other tests)
  // to have started the run and written its summary.
  const auto r = test::run_granpack({"run", campaign, "--out", out.string()}, 6000);
  EXPECT_NE(r.status, 0);
  std::ifstream in(out / "summary.json");
  const auto summary = nlohmann::json::parse(in);
  EXPECT_EQ(summary["status"], "running");
}

TEST(Batch, OneCaseForAJobArrayAndTheSlurmScript) {
  const std::string sweep = sweep_file();
  const std::string out = test::scratch("batch", "array");
  fs::remove_all(out);
  const std::string script = out + "-job.sh";
  auto r = test::run_granpack({"batch", sweep, "--out", out, "--emit-slurm", script});
  ASSERT_EQ(r.status, 0) << r.output;
  std::ifstream in(script);
  std::stringstream ss;
  ss << in.rdbuf();
  EXPECT_NE(ss.str().find("#SBATCH --array=0-11"), std::string::npos) << ss.str();
  EXPECT_NE(ss.str().find("--case ${SLURM_ARRAY_TASK_ID}"), std::string::npos) << ss.str();
  // What one array task runs: case 4 alone.
  r = test::run_granpack({"batch", sweep, "--out", out, "--case", "4", "--threads", "1"});
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(fs::exists(out + "/bt-mu_wall0.5-seed2/snapshots/final.h5"));
  EXPECT_FALSE(fs::exists(out + "/bt-mu_wall0-seed1"));
  r = test::run_granpack({"batch", sweep, "--out", out, "--case", "nosuch"});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("no case named or numbered \"nosuch\""), std::string::npos) << r.output;
  // The summary of what is done so far.
  r = test::run_granpack({"batch", sweep, "--out", out, "--summary-only"});
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(read_json(out + "/summary.json")["cases"], 1);
}

TEST(Batch, ValidateNamesTheCaseOfABadSweep) {
  const std::string path = test::scratch("batch", "bad-sweep.json");
  std::string text = kSweep;
  text.replace(text.find("[0.0,0.5,1.0,2.0]"), 17, "[0.5,-2.0]");
  std::ofstream(path) << text;
  const auto r = test::run_granpack({"validate", path});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("(case bt-mu_wall-2-seed1): /contact/mu_wall: expected"), std::string::npos) << r.output;
  const auto ok = test::run_granpack({"validate", sweep_file()});
  EXPECT_EQ(ok.status, 0) << ok.output;
  EXPECT_NE(ok.output.find("valid sweep \"bt\" of 12 cases"), std::string::npos) << ok.output;
}

}  // namespace
}  // namespace granpack
