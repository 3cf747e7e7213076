// The real executable under mpirun at 1, 2, 3 and 4 ranks, with 1 or 2 threads each: the
// final snapshots are identical to the bit (and to a run without mpirun).
#include <gtest/gtest.h>

#include "test_paths.hpp"

#include <algorithm>
#include <cstring>
#include <utility>
#include <filesystem>
#include <fstream>

#include "core/snapshot.hpp"
#include "process.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

std::string temp(const std::string& name) { return test::scratch("mpi", name); }

bool identical(const Snapshot& a, const Snapshot& b) { return snapshots_identical(a, b); }

test::Result mpirun(int ranks, const std::vector<std::string>& args) {
  // More ranks than cores: waiting ranks yield their core instead of spinning.
  std::vector<std::string> all{"--oversubscribe",     "--allow-run-as-root", "--mca", "mpi_yield_when_idle", "1", "-np",
                               std::to_string(ranks), GRANPACK_EXE};
  all.insert(all.end(), args.begin(), args.end());
  return test::run_program("mpirun", all);
}

// A pour on a rough base, a run, a sedimentation on top and a measurement: insertion,
// migration of a growing pile, frozen particles and the gathered snapshot.
const char* kCampaign = R"({"name":"mp","seed":4,"container":{"radius":3.0,"base":"rough"},"phases":[
  {"type":"pour","mode":"fixed","count":120,"height":14.0,"fill_fraction":0.3},
  {"type":"run","steps":15000},
  {"type":"sediment","count":40,"drag":0.2,"bottom":12.0,"time":1.5},
  {"type":"relax","ke_per_particle":1.0,"max_time":5.0},
  {"type":"measure","name":"final","plots":"none"}],
  "checkpoint":{"every_steps":0},"output":{"log_every_steps":5000}})";

// kCampaign written as NAME.json and run in one process: the file, and the final
// snapshot every run of it on ranks must equal.
std::pair<std::string, Snapshot> campaign_and_its_serial_result(const std::string& name) {
  const std::string campaign = temp(name + ".json"), out = temp(name + "-serial");
  std::ofstream(campaign) << kCampaign;
  const auto ref = test::run_granpack({"run", campaign, "--out", out, "--threads", "1"});
  EXPECT_EQ(ref.status, 0) << ref.output;
  return {campaign, read_snapshot(out + "/snapshots/final.h5")};
}

// A whole-number total of a summary's text ("key": N), -1 where it is missing.
long total_in_summary(const std::string& summary, const std::string& key) {
  const size_t at = summary.find("\"" + key + "\": ");
  return at == std::string::npos ? -1 : std::stol(summary.substr(at + key.size() + 4));
}

TEST(Mpi, SameBitsOnOneToFourRanksWithOneOrTwoThreads) {
  const auto [campaign, expect] = campaign_and_its_serial_result("mp");
  for (int ranks : {1, 2, 3, 4})
    for (const char* threads : {"1", "2"}) {
      const std::string out = temp("r" + std::to_string(ranks) + "t" + threads);
      // --threads-from 0: the threads step this small scene too
      const auto r = mpirun(ranks, {"run", campaign, "--out", out, "--threads", threads, "--threads-from", "0"});
      ASSERT_EQ(r.status, 0) << ranks << " ranks: " << r.output;
      EXPECT_TRUE(identical(expect, read_snapshot(out + "/snapshots/final.h5")))
          << ranks << " ranks, " << threads << " threads";
    }
}

// The step's exchanges through shared memory (the default where every rank runs on one
// machine) and as messages: the same bits as one process, and the summary says which.
TEST(Mpi, SharedMemoryAndMessagesCarryTheStepExchangesToTheSameBits) {
  const auto [campaign, expect] = campaign_and_its_serial_result("mx");
  for (const char* exchange : {"shared", "messages"}) {
    const std::string out = temp(std::string("mx-") + exchange);
    const auto r = mpirun(2, {"run", campaign, "--out", out, "--threads", "1", "--mpi-exchange", exchange});
    ASSERT_EQ(r.status, 0) << exchange << ": " << r.output;
    EXPECT_TRUE(identical(expect, read_snapshot(out + "/snapshots/final.h5"))) << exchange;
    const std::string summary = test::read_text(out + "/summary.json");
    EXPECT_NE(summary.find(std::string("\"mpi_exchange\": \"") + exchange + "\""), std::string::npos) << summary;
  }
  const auto bad = mpirun(2, {"run", campaign, "--out", temp("mx-bad"), "--mpi-exchange", "pigeons"});
  EXPECT_NE(bad.status, 0);
  EXPECT_NE(bad.output.find("--mpi-exchange"), std::string::npos) << bad.output;
}

// Rebalancing between the rebuilds the moves call for, at every check (threshold 1: any
// excess over the mean): the same bits, and the summary counts the rebuilds it made.
TEST(Mpi, RebalancingBetweenRebuildsKeepsTheBits) {
  const auto [campaign, expect] = campaign_and_its_serial_result("mb");
  for (int ranks : {2, 3}) {
    const std::string out = temp("mb-r" + std::to_string(ranks));
    const auto r = mpirun(ranks, {"run", campaign, "--out", out, "--threads", "1", "--balance-every", "40",
                                  "--balance-threshold", "1.0"});
    ASSERT_EQ(r.status, 0) << ranks << " ranks: " << r.output;
    EXPECT_TRUE(identical(expect, read_snapshot(out + "/snapshots/final.h5"))) << ranks << " ranks";
    const std::string summary = test::read_text(out + "/summary.json");
    const long balance = total_in_summary(summary, "balance_rebuilds");
    EXPECT_GT(balance, 20) << summary;
    EXPECT_GE(total_in_summary(summary, "neighbor_rebuilds"), balance) << summary;
  }
  const auto bad = mpirun(2, {"run", campaign, "--out", temp("mb-bad"), "--balance-threshold", "0.5"});
  EXPECT_NE(bad.status, 0);
  EXPECT_NE(bad.output.find("--balance-threshold"), std::string::npos) << bad.output;
}

// A hopper with rolling resistance and a discharge: the cone's contacts, the rolling
// history of pairs and walls migrating with their particles, and particles removed on
// every rank while they leave through the outlet.
const char* kHopperCampaign = R"({"name":"mh","seed":6,"timestep":4e-4,
  "contact":{"rolling_friction":0.1},
  "container":{"radius":4.0,"shape":"hopper","hopper_half_angle":30,"cone_top":2.0,"outlet_diameter":4.0},
  "phases":[
  {"type":"sediment","count":80,"bottom":4.0,"velocity_spread":1.0,"time":4.0},
  {"type":"discharge","time":3.0,"sample_interval":0.5},
  {"type":"measure","name":"final","plots":"none"}],
  "checkpoint":{"every_steps":0},"output":{"log_every_steps":5000}})";

TEST(Mpi, HopperWithRollingAndDischargeHasTheSameBitsOnOneToThreeRanks) {
  const std::string campaign = temp("mh.json");
  std::ofstream(campaign) << kHopperCampaign;
  const auto ref =
      test::run_granpack({"run", campaign, "--out", temp("mh-serial"), "--threads", "2", "--threads-from", "0"});
  ASSERT_EQ(ref.status, 0) << ref.output;
  const Snapshot expect = read_snapshot(temp("mh-serial") + "/snapshots/final.h5");
  const std::string expect_csv = test::read_text(temp("mh-serial") + "/discharge.csv");
  EXPECT_GT(std::count(expect_csv.begin(), expect_csv.end(), '\n'), 5);
  for (int ranks : {2, 3}) {
    const std::string out = temp("mh-r" + std::to_string(ranks));
    const auto r = mpirun(ranks, {"run", campaign, "--out", out, "--threads", "1"});
    ASSERT_EQ(r.status, 0) << ranks << " ranks: " << r.output;
    EXPECT_TRUE(identical(expect, read_snapshot(out + "/snapshots/final.h5"))) << ranks << " ranks";
    EXPECT_EQ(test::read_text(out + "/discharge.csv"), expect_csv);
  }
}

TEST(Mpi, SettledPackOnFourRanksReportsItsImbalance) {
  const std::string campaign = temp("settled.json");
  std::ofstream(campaign) << R"({"name":"st","container":{"radius":10.0},"phases":[
    {"type":"load","file":")" + std::string(GRANPACK_TEST_DATA) +
                                 R"(/settled-s2-n8000-r10.data"},
    {"type":"run","steps":200},{"type":"measure","name":"final","plots":"none"}],
    "checkpoint":{"every_steps":0},"output":{"log_every_steps":100}})";
  ASSERT_EQ(test::run_granpack({"run", campaign, "--out", temp("st1")}).status, 0);
  const auto r = mpirun(4, {"run", campaign, "--out", temp("st4"), "--threads", "1"});
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_TRUE(identical(read_snapshot(temp("st1") + "/snapshots/final.h5"),
                        read_snapshot(temp("st4") + "/snapshots/final.h5")));
  std::ifstream log(temp("st4") + "/log.jsonl");
  std::string line, last;
  while (std::getline(log, line)) last = line;
  EXPECT_NE(last.find("\"imbalance\""), std::string::npos) << last;
  EXPECT_NE(last.find("\"particles\":8000"), std::string::npos) << last;
  // The ghost update travels while the interior pairs and the walls are evaluated.
  const std::string summary = test::read_text(temp("st4") + "/summary.json");
  std::vector<size_t> at;
  for (const char* stage : {"\"neighbors\"", "\"pair_forces(interior)\"", "\"wall_forces\"", "\"ghost_exchange\"",
                            "\"pair_forces(boundary)\"", "\"gather\""}) {
    at.push_back(summary.find(stage));
    ASSERT_NE(at.back(), std::string::npos) << stage << " missing from the stages of " << summary;
  }
  EXPECT_TRUE(std::is_sorted(at.begin(), at.end())) << summary;
}

TEST(Mpi, AWriteFailureOnRankZeroEndsEveryRankWithOneMessage) {
  // The snapshot folder is blocked by a file: rank 0 cannot write the measurement. Every
  // rank must stop with the same error instead of waiting for rank 0 in the next step.
  const std::string campaign = temp("blocked.json");
  std::ofstream(campaign) << R"({"name":"bl","seed":2,"container":{"radius":3.0},"phases":[
    {"type":"pour","mode":"fixed","count":30,"height":8.0,"fill_fraction":0.3},
    {"type":"measure","name":"mid","plots":"none"},{"type":"run","steps":2000}],
    "checkpoint":{"every_steps":0},"output":{"log_every_steps":1000}})";
  const std::string out = temp("blocked");
  fs::remove_all(out);
  fs::create_directories(out);
  std::ofstream(out + "/snapshots") << "not a folder";
  const auto r = test::run_program("mpirun",
                                   {"--oversubscribe", "--allow-run-as-root", "-np", "2", GRANPACK_EXE, "run", campaign,
                                    "--out", out, "--threads", "1"},
                                   /*kill_after_ms=*/120000);
  EXPECT_EQ(r.status, 1) << r.output;  // not killed by the time limit: no rank hung
  EXPECT_NE(r.output.find("granpack: error:"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("snapshots"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("MPI_ABORT"), std::string::npos) << "agreed, not aborted: " << r.output;
  const std::string text = test::read_text(out + "/summary.json");
  EXPECT_NE(text.find("\"status\": \"failed\""), std::string::npos) << text;
}

TEST(Mpi, CheckpointsOfOneRankCountResumeOnAnother) {
  // Written on 2 ranks, resumed on 3 and on 1 (and written on 1, resumed on 2): the final
  // snapshot equals that of an uninterrupted run. Each run completes, then all but its
  // oldest kept checkpoint are removed, so the resume replays the steps after that one.
  std::string text = kCampaign;
  text.replace(text.find(R"("checkpoint":{"every_steps":0})"), 30, R"("checkpoint":{"every_steps":4000,"keep":3})");
  const std::string campaign = temp("ck.json");
  std::ofstream(campaign) << text;
  ASSERT_EQ(test::run_granpack({"run", campaign, "--out", temp("ck-ref"), "--threads", "1"}).status, 0);
  const Snapshot expect = read_snapshot(temp("ck-ref") + "/snapshots/final.h5");
  struct Case {
    int write, resume;
  };
  for (const Case c : {Case{2, 3}, Case{2, 1}, Case{1, 2}}) {
    const std::string out = temp("ck-" + std::to_string(c.write) + "-" + std::to_string(c.resume));
    fs::remove_all(out);
    auto w = c.write == 1 ? test::run_granpack({"run", campaign, "--out", out, "--threads", "1"})
                          : mpirun(c.write, {"run", campaign, "--out", out, "--threads", "1"});
    ASSERT_EQ(w.status, 0) << w.output;
    // Drop the finished run's outputs and the newest checkpoint's successors: resume from
    // the oldest kept checkpoint, which lies inside the pour.
    fs::remove(out + "/snapshots/final.h5");
    std::vector<fs::path> cks;
    for (auto& e : fs::directory_iterator(out + "/checkpoints"))
      if (e.path().extension() == ".h5") cks.push_back(e.path());
    std::sort(cks.begin(), cks.end());
    ASSERT_GE(cks.size(), 2u);
    for (size_t k = 1; k < cks.size(); ++k) fs::remove(cks[k]);
    auto r = c.resume == 1 ? test::run_granpack({"run", campaign, "--out", out, "--resume", "--threads", "1"})
                           : mpirun(c.resume, {"run", campaign, "--out", out, "--resume", "--threads", "1"});
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_NE(r.output.find("resumed from the checkpoint at step"), std::string::npos) << r.output;
    EXPECT_TRUE(identical(expect, read_snapshot(out + "/snapshots/final.h5")))
        << "written on " << c.write << ", resumed on " << c.resume;
  }
}

}  // namespace
}  // namespace granpack
