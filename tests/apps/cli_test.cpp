// The command line as a user meets it: exit statuses and one clear message.
#include <gtest/gtest.h>

#include "test_paths.hpp"

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/snapshot.hpp"
#include "process.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

std::string temp(const std::string& name) { return test::scratch("cli", name); }
using test::read_text;

std::string write(const std::string& name, const std::string& text) {
  const std::string p = temp(name);
  std::ofstream(p) << text;
  return p;
}

const std::string kBad = std::string(GRANPACK_SOURCE_DIR) + "/tests/protocols/bad_campaigns/";

TEST(Cli, ValidateAcceptsTheDemo) {
  const auto r = test::run_granpack({"validate", std::string(GRANPACK_SOURCE_DIR) + "/campaigns/demo.json"});
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("valid campaign"), std::string::npos);
}

TEST(Cli, BadCampaignsExitTwoWithOneMessage) {
  for (const char* f : {"04-unknown-top-key.json", "01-not-json.json", "21-stiff-kn-default-dt.json",
                        "38-pour-height-below-pile.json"}) {
    for (const bool run : {false, true}) {
      const auto r = run ? test::run_granpack({"run", kBad + f, "--out", temp("bad-out")})
                         : test::run_granpack({"validate", kBad + f});
      EXPECT_EQ(r.status, 2) << f << ": " << r.output;
      EXPECT_NE(r.output.find("granpack: error: " + kBad + f), std::string::npos) << r.output;
    }
  }
}

TEST(Cli, StiffContactRefusedWithTheLargestSafeTimestep) {
  const auto r = test::run_granpack({"validate", kBad + "21-stiff-kn-default-dt.json"});
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("largest safe dt"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("2.2214"), std::string::npos) << r.output;  // pi sqrt(0.5/1e10)/10
}

TEST(Cli, BadArgumentsAndFilesExitTwo) {
  EXPECT_EQ(test::run_granpack({"frobnicate"}).status, 2);
  EXPECT_EQ(test::run_granpack({"run"}).status, 2);
  EXPECT_EQ(test::run_granpack({"run", temp("missing.json")}).status, 2);
  const auto r = test::run_granpack({"analyze", write("not.h5", "plain text")});
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_NE(r.output.find("cannot open as an HDF5 file"), std::string::npos) << r.output;
  EXPECT_EQ(test::run_granpack({"info", temp("nothing.h5")}).status, 2);
  const auto negative = test::run_granpack({"run", temp("missing.json"), "--threads-from", "-3"});
  EXPECT_EQ(negative.status, 2);
  EXPECT_NE(negative.output.find("--threads-from"), std::string::npos) << negative.output;
}

TEST(Cli, RunWritesTheInterfaceOutputsAndInfoReadsThem) {
  const std::string out = temp("small");
  fs::remove_all(out);
  const auto c = write("small.json", R"({"name":"small","container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":40,"height":10.0,"fill_fraction":0.3},
    {"type":"run","steps":4000},{"type":"measure","name":"final","plots":"none"}],
    "checkpoint":{"every_steps":2000,"keep":2},"output":{"log_every_steps":1000}})");
  const auto r = test::run_granpack({"run", c, "--out", out, "--threads", "2"});
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* f : {"campaign.json", "log.jsonl", "summary.json", "snapshots/final.h5", "snapshots/final.xdmf",
                        "report/final/report.json", "checkpoints/manifest.json"})
    EXPECT_TRUE(fs::exists(out + "/" + f)) << f;
  std::ifstream log(out + "/log.jsonl");
  std::string line;
  std::getline(log, line);
  for (const char* k : {"step", "time", "phase", "particles", "ke_per_particle", "max_overlap", "wall_seconds",
                        "particle_steps_per_second"})
    EXPECT_NE(line.find(std::string("\"") + k + "\""), std::string::npos) << k;
  const auto info = test::run_granpack({"info", out + "/snapshots/final.h5"});
  EXPECT_EQ(info.status, 0);
  EXPECT_NE(info.output.find("particles 40"), std::string::npos) << info.output;
  std::string newest;
  for (auto& e : fs::directory_iterator(out + "/checkpoints"))
    if (e.path().extension() == ".h5") newest = std::max(newest, e.path().string());
  const auto ck = test::run_granpack({"info", newest});
  EXPECT_EQ(ck.status, 0) << ck.output;
  EXPECT_NE(ck.output.find("granpack checkpoint"), std::string::npos) << ck.output;
  const auto an = test::run_granpack({"analyze", out + "/snapshots/final.h5", "--out", out + "/re"});
  EXPECT_EQ(an.status, 0) << an.output;
  EXPECT_TRUE(fs::exists(out + "/re/report.json"));
  // Without --out: report-NAME in the current folder, not beside the snapshot.
  const std::string here = temp("analyze-here");
  fs::remove_all(here);
  fs::create_directories(here);
  const auto def = test::run_program("/bin/sh", {"-c", "cd '" + here + "' && exec '" + std::string(GRANPACK_EXE) +
                                                           "' analyze '" + out + "/snapshots/final.h5'"});
  EXPECT_EQ(def.status, 0) << def.output;
  EXPECT_TRUE(fs::exists(here + "/report-final/report.json"));
  EXPECT_FALSE(fs::exists(out + "/snapshots/report-final"));
}

TEST(Cli, VersionAndSetOverridesRecordedInTheOutputs) {
  const auto v = test::run_granpack({"--version"});
  EXPECT_EQ(v.status, 0) << v.output;
  EXPECT_EQ(v.output.rfind("granpack 0.", 0), 0u) << v.output;
  const std::string out = temp("set");
  fs::remove_all(out);
  const auto c = write("set.json", R"({"name":"set","container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":20,"height":10.0,"fill_fraction":0.3},
    {"type":"measure","name":"final","plots":"none"}],"checkpoint":{"every_steps":0}})");
  const auto r = test::run_granpack(
      {"run", c, "--out", out, "--set", "contact.mu_wall=2.0", "--set", "seed=3", "--set", "phases.0.count=25"});
  ASSERT_EQ(r.status, 0) << r.output;
  std::ifstream in(out + "/campaign.json");
  const auto written = nlohmann::json::parse(in);
  EXPECT_EQ(written["contact"]["mu_wall"].get<double>(), 2.0);
  EXPECT_EQ(written["seed"].get<int>(), 3);
  EXPECT_EQ(written["phases"][0]["count"].get<int>(), 25);
  std::ifstream sin(out + "/summary.json");
  const auto summary = nlohmann::json::parse(sin);
  EXPECT_EQ(summary["version"].get<std::string>().rfind("0.", 0), 0u) << summary["version"];
  EXPECT_EQ(read_snapshot(out + "/snapshots/final.h5").particles.size(), 25u);
  // A bad override is invalid input, named.
  const auto bad = test::run_granpack({"run", c, "--out", out, "--set", "contact.mu_wall=-1"});
  EXPECT_EQ(bad.status, 2) << bad.output;
  EXPECT_NE(bad.output.find("(with --set): /contact/mu_wall"), std::string::npos) << bad.output;
  const auto form = test::run_granpack({"run", c, "--out", out, "--set", "novalue"});
  EXPECT_EQ(form.status, 2) << form.output;
  EXPECT_NE(form.output.find("expected KEY=VALUE"), std::string::npos) << form.output;
}

TEST(Cli, RedirectedOutputGetsPlainProgressLines) {
  const std::string out = temp("progress");
  fs::remove_all(out);
  const auto c = write("progress.json", R"({"name":"progress","container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":20,"height":10.0,"fill_fraction":0.3},{"type":"run","steps":250000}],
    "checkpoint":{"every_steps":0}})");
  // The run phase lasts some 0.25 s (20 spheres at about 1e6 steps/s): several lines.
  const auto r = test::run_granpack({"run", c, "--out", out, "--threads", "1", "--progress-every", "0.05"});
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("granpack: [2/2 run] step "), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find('\r'), std::string::npos) << "no terminal line in a log";
}

TEST(Cli, RelaxTimeLimitExitsFourAfterWritingItsOutputs) {
  const std::string out = temp("relax4");
  fs::remove_all(out);
  const auto c = write("relax4.json", R"({"name":"r4","container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":30,"height":10.0,"fill_fraction":0.3},
    {"type":"relax","max_time":0.2},{"type":"measure","name":"final","plots":"none"}],"checkpoint":{"every_steps":0}})");
  const auto r = test::run_granpack({"run", c, "--out", out});
  EXPECT_EQ(r.status, 4) << r.output;
  EXPECT_NE(r.output.find("time limit"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(out + "/snapshots/final.h5"));
  EXPECT_TRUE(fs::exists(out + "/summary.json"));
}

TEST(Cli, UnstableRunExitsThreeAndKeepsItsLastGoodCheckpoint) {
  // Soft contacts under a heavy pour: overlaps grow past the bound.
  const std::string out = temp("unstable");
  fs::remove_all(out);
  const auto c = write("unstable.json", R"({"name":"u","contact":{"kn":5.0,"kt":1.0,"gamma_n":0.5},
    "container":{"radius":3.0},"timestep":0.005,"phases":[
    {"type":"pour","mode":"fixed","count":60,"height":12.0,"fill_fraction":0.3},{"type":"run","steps":40000}],
    "checkpoint":{"every_steps":200,"keep":2}})");
  const auto r = test::run_granpack({"run", c, "--out", out});
  EXPECT_EQ(r.status, 3) << r.output;
  EXPECT_NE(r.output.find("unstable"), std::string::npos) << r.output;
  const auto ck = test::run_granpack({"info", out + "/checkpoints/" + [&] {
                                        for (auto& e : fs::directory_iterator(out + "/checkpoints"))
                                          if (e.path().extension() == ".h5") return e.path().filename().string();
                                        return std::string("none");
                                      }()});
  EXPECT_EQ(ck.status, 0) << ck.output;  // a checkpoint that reads back
  EXPECT_NE(r.output.find("is kept: `--resume` continues from it"), std::string::npos) << r.output;
  // Without checkpoints the message promises none.
  std::string text = read_text(c);
  text.replace(text.find("\"every_steps\":200"), 17, "\"every_steps\":0");
  const std::string out2 = temp("unstable-no-checkpoints");
  fs::remove_all(out2);
  const auto r2 = test::run_granpack({"run", write("unstable-0.json", text), "--out", out2});
  EXPECT_EQ(r2.status, 3) << r2.output;
  EXPECT_NE(r2.output.find("no checkpoint was written"), std::string::npos) << r2.output;
  EXPECT_EQ(r2.output.find("is kept"), std::string::npos) << r2.output;
}

TEST(Cli, AFolderOfAnotherCampaignIsRefusedAndKeptWhole) {
  const std::string a = write("first.json", R"({"name":"first","seed":1,"container":{"radius":3.0},
    "phases":[{"type":"pour","mode":"fixed","count":20,"height":6.0,"fill_fraction":0.3},{"type":"run","steps":2000},
    {"type":"measure","name":"final","plots":"none"}],"checkpoint":{"every_steps":1000,"keep":2}})");
  std::string other = read_text(a);
  other.replace(other.find("\"seed\":1"), 8, "\"seed\":2");
  const std::string b = write("second.json", other);
  const std::string dir = temp("shared-out");
  fs::remove_all(dir);
  ASSERT_EQ(test::run_granpack({"run", a, "--out", dir}).status, 0);
  const std::string summary = read_text(dir + "/summary.json"),
                    manifest = read_text(dir + "/checkpoints/manifest.json");
  // Another campaign (another seed) into the same folder: refused before anything is written.
  for (const bool resume : {false, true}) {
    std::vector<std::string> args{"run", b, "--out", dir};
    if (resume) args.push_back("--resume");
    const auto r = test::run_granpack(args);
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_NE(r.output.find("holds the outputs of another run (campaign \"first\""), std::string::npos) << r.output;
    EXPECT_EQ(read_text(dir + "/summary.json"), summary);
    EXPECT_EQ(read_text(dir + "/checkpoints/manifest.json"), manifest);
  }
  // The same campaign may start over there.
  EXPECT_EQ(test::run_granpack({"run", a, "--out", dir}).status, 0);
}

}  // namespace
}  // namespace granpack
