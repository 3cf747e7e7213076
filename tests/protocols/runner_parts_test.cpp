// The runner's parts that stand alone: the summary's totals and a finished phase's entry,
// the run log (lines kept across a resume, a torn line dropped, a refused write
// reported), the runner's books at a checkpoint (written and read back, refused with the
// key that is wrong), whether a checkpoint fits the campaign it is resumed with, the
// run's checkpoints (read back for a resume, refused for another campaign, a failed
// write stopping the run, what a stopped run resumes from) and the progress lines. The
// whole runner: tests/apps/resume_test.cpp.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "campaign_helpers.hpp"
#include "core/errors.hpp"
#include "core/checkpoint.hpp"
#include "protocols/progress_line.hpp"
#include "protocols/resume.hpp"
#include "protocols/run_checkpoints.hpp"
#include "protocols/run_log.hpp"
#include "protocols/run_summary.hpp"

namespace granpack {
namespace {

namespace fs = std::filesystem;

std::string read_all(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

fs::path scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("granpack-runner-parts-" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(RunLog, AResumeKeepsTheLinesUpToItsCheckpointAndDropsATornOne) {
  const fs::path dir = scratch("trim");
  RunLog log((dir / "log.jsonl").string());
  log.open();
  for (int step : {100, 200, 300}) log.write(json{{"step", step}, {"phase", "pour"}});
  { std::ofstream(dir / "log.jsonl", std::ios::app) << "{\"step\": 4"; }  // killed mid-line

  log.trim_after(200);
  EXPECT_EQ(read_all(dir / "log.jsonl"), "{\"step\":100,\"phase\":\"pour\"}\n{\"step\":200,\"phase\":\"pour\"}\n");
  RunLog resumed((dir / "log.jsonl").string());
  resumed.open();
  resumed.write(json{{"step", 250}});
  EXPECT_EQ(read_all(dir / "log.jsonl"),  // appended after the kept lines
            "{\"step\":100,\"phase\":\"pour\"}\n{\"step\":200,\"phase\":\"pour\"}\n{\"step\":250}\n");

  resumed.start_fresh();
  EXPECT_FALSE(fs::exists(dir / "log.jsonl"));
  EXPECT_NO_THROW(resumed.trim_after(10));  // no log: nothing to trim
}

TEST(RunLog, ALogThatCannotBeWrittenIsARunErrorNamingIt) {
  const fs::path dir = scratch("blocked");
  fs::create_directories(dir / "log.jsonl");  // a folder where the file should be
  RunLog log((dir / "log.jsonl").string());
  try {
    log.open();
    FAIL() << "opened a folder as the log";
  } catch (const RunError& e) {
    EXPECT_NE(std::string(e.what()).find("log.jsonl: cannot write"), std::string::npos) << e.what();
  }
}

TEST(RunnerState, IsReadBackAsWrittenAndRefusedWithTheKeyThatIsWrong) {
  RunnerState s;
  s.phases = json::array({json{{"index", 0}, {"steps", 10}}});
  s.wall_seconds = 12.5;
  s.particle_steps = 4e6;
  s.relax_timed_out = true;
  s.current = json{{"start_step", 10}, {"wall_at_start", 1.0}, {"max_overlap", 0.001}, {"particle_steps", 5.0}};
  const RunnerState r = RunnerState::parse(s.dump());
  EXPECT_EQ(r.phases, s.phases);
  EXPECT_EQ(r.wall_seconds, 12.5);
  EXPECT_EQ(r.particle_steps, 4e6);
  EXPECT_TRUE(r.relax_timed_out);
  EXPECT_EQ(r.current, s.current);

  s.current = nullptr;  // between phases
  EXPECT_TRUE(RunnerState::parse(s.dump()).current.is_null());

  auto refusal = [](const json& j) {
    try {
      (void)RunnerState::parse(j.dump());
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  const json good = json::parse(s.dump());
  for (const char* key : {"phases", "wall_seconds", "particle_steps", "relax_timed_out"}) {
    json missing = good;
    missing.erase(key);
    EXPECT_NE(refusal(missing).find(key), std::string::npos) << refusal(missing);
    json wrong = good;
    wrong[key] = "x";
    EXPECT_NE(refusal(wrong).find(key), std::string::npos) << refusal(wrong);
  }
  json no_current = good;
  no_current.erase("current");
  EXPECT_NE(refusal(no_current).find("current"), std::string::npos);
  json bad_entry = good;
  bad_entry["current"] = json{{"start_step", 1}, {"wall_at_start", 0.0}, {"max_overlap", 0.0}};
  EXPECT_NE(refusal(bad_entry).find("particle_steps"), std::string::npos) << refusal(bad_entry);
  EXPECT_THROW(RunnerState::parse("{\"phases\": ["), std::exception);  // torn
}

TEST(CheckResumable, RefusesAPhaseIndexOrAProgressThatIsNotTheCampaigns) {
  const CampaignConfig c = test::campaign_from(R"({"name":"cr","seed":1,"container":{"radius":3.0},
    "phases":[{"type":"run","steps":20},{"type":"relax","ke_per_particle":1e-8,"max_time":1.0}]})");
  Checkpoint ck;
  ck.meta.runner_state = RunnerState{}.dump();
  ck.meta.phase_index = 0;
  ck.meta.phase_progress = c.phases[0]->save().dump();
  EXPECT_NO_THROW(check_resumable(ck, c));

  ck.meta.phase_index = 2;
  EXPECT_THROW(check_resumable(ck, c), std::runtime_error);
  ck.meta.phase_index = -1;
  EXPECT_THROW(check_resumable(ck, c), std::runtime_error);
  ck.meta.phase_index = 0;
  ck.meta.runner_state = "{}";
  EXPECT_THROW(check_resumable(ck, c), std::runtime_error);
  ck.meta.runner_state = RunnerState{}.dump();
  ck.meta.phase_progress = "{\"unexpected\": true}";
  EXPECT_THROW(check_resumable(ck, c), std::exception);
}

TEST(RunSummary, TotalsThePhasesAndCarriesTheFiguresItIsGiven) {
  RunFigures f;
  f.campaign = "sum";
  f.status = "running";
  f.phases = json::array({json{{"type", "pour"}, {"steps", 10}, {"max_overlap", 0.001}},
                          json{{"type", "relax"}, {"steps", 20}, {"max_overlap", 0.003}}});
  f.notes = {"resumed from the checkpoint at step 10"};
  f.time = 0.003;
  f.wall_seconds = 2.0;
  f.particle_steps = 3000.0;
  f.particles = 100;
  f.ranks = 2;
  f.threads = 1;
  f.stages = {"initial_integrate", "pair_forces"};
  f.stage_seconds = {{"initial_integrate", 0.25}, {"pair_forces", 1.5}};
  const std::string text = summary_text(f);
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');
  const json s = json::parse(text);
  EXPECT_EQ(s["campaign"], "sum");
  EXPECT_EQ(s["status"], "running");
  EXPECT_TRUE(s["version"].is_string() && !s["version"].get<std::string>().empty());
  EXPECT_EQ(s["phases"], f.phases);
  EXPECT_EQ(s["notes"][0], f.notes[0]);
  const json& t = s["totals"];
  EXPECT_EQ(t["steps"].get<double>(), 30.0);
  EXPECT_EQ(t["max_overlap_over_d"].get<double>(), 0.003);
  EXPECT_EQ(t["particle_steps_per_second"].get<double>(), 1500.0);
  EXPECT_EQ(t["particles"], 100);
  EXPECT_EQ(t["ranks"], 2);
  EXPECT_EQ(t["stage_seconds"]["pair_forces"].get<double>(), 1.5);
  EXPECT_EQ(t["stages"].size(), 2u);
  EXPECT_FALSE(t.contains("stage_seconds_over_ranks"));  // one rank

  f.wall_seconds = 0.0;  // written at the very start
  f.stage_seconds_over_ranks = json{{"pair_forces", {{"min", 1.0}, {"mean", 1.5}, {"max", 2.0}}}};
  const json again = json::parse(summary_text(f));
  EXPECT_EQ(again["totals"]["particle_steps_per_second"].get<double>(), 0.0);
  EXPECT_EQ(again["totals"]["stage_seconds_over_ranks"]["pair_forces"]["max"].get<double>(), 2.0);
}

TEST(PhaseEntry, DropsTheRunningBooksAndCarriesTheOutcomeItsErrorsAndThePhasesFigures) {
  const json started = {{"index", 1},           {"type", "measure"},    {"label", "measure"},   {"start_step", 100},
                        {"wall_at_start", 3.0}, {"max_overlap", 0.001}, {"particle_steps", 0.0}};
  PhaseOutcome o;
  o.steps = 50;
  o.time = 0.005;
  o.wall_seconds = 2.0;
  o.particle_steps = 5000.0;
  o.particles = 100;
  o.max_overlap = 0.002;
  o.energy.kinetic = 1.5;
  o.energy.relative_residual = 1e-6;
  o.extra = {{"force_balance", {{"residual", 0.01}}}, {"phi", 0.6}};
  const json e = finished_phase_entry(started, o);
  EXPECT_FALSE(e.contains("start_step"));
  EXPECT_FALSE(e.contains("wall_at_start"));
  EXPECT_EQ(e["index"], 1);
  EXPECT_EQ(e["type"], "measure");
  EXPECT_EQ(e["steps"], 50);
  EXPECT_EQ(e["particle_steps_per_second"].get<double>(), 2500.0);
  EXPECT_EQ(e["max_overlap"].get<double>(), 0.002);
  EXPECT_EQ(e["energy"]["kinetic"].get<double>(), 1.5);
  EXPECT_EQ(e["errors"]["max_overlap_over_d"].get<double>(), 0.002);
  EXPECT_EQ(e["errors"]["energy_balance_residual"].get<double>(), 1e-6);
  EXPECT_EQ(e["errors"]["force_balance_residual"].get<double>(), 0.01);
  EXPECT_EQ(e["phi"].get<double>(), 0.6);

  o.extra = json::object();  // no force balance measured
  o.wall_seconds = 0.0;
  const json plain = finished_phase_entry(started, o);
  EXPECT_FALSE(plain["errors"].contains("force_balance_residual"));
  EXPECT_EQ(plain["particle_steps_per_second"].get<double>(), 0.0);
}

TEST(ProgressLine, SaysTheStepTheRateAndTheTimeLeftAndLeavesOutWhatIsNotKnown) {
  ProgressFigures f;
  f.phase_index = 1;
  f.phases = 3;
  f.label = "relax";
  f.step = 1200;
  f.time = 0.12;
  f.phase_progress = "ke 1e-6";
  f.phase_steps = 1000;
  f.phase_wall = 4.0;  // 250 steps/s
  f.run_wall = 10.0;
  f.timestep = 1e-4;                     // 0.1 tau done in 4 s
  f.left = Phase::TimeLeft{0.5, false};  // 20 s more
  EXPECT_EQ(time_left_text(f), "~20 s left");
  EXPECT_EQ(live_progress_line(f), "\r[2/3 relax] step 1200  ke 1e-6  250 steps/s  ~20 s left   ");
  EXPECT_EQ(plain_progress_line(f),
            "granpack: [2/3 relax] step 1200, t = 0.12 tau, ke 1e-6, 250 steps/s, 10 s so far, ~20 s left\n");
  f.left->guess = true;
  EXPECT_EQ(time_left_text(f), "~20 s left (a guess)");

  f.phase_progress.clear();  // not known on this rank
  f.left.reset();
  EXPECT_EQ(plain_progress_line(f), "granpack: [2/3 relax] step 1200, t = 0.12 tau, 250 steps/s, 10 s so far\n");
  f.left = Phase::TimeLeft{0.5, false};
  f.phase_steps = 0;  // nothing done yet: no rate to scale by
  EXPECT_EQ(time_left_text(f), "");
}

Checkpoint checkpoint_of(const CampaignConfig& c, int64_t step) {
  Simulation sim(c.scene(), ParticleStore{});
  Checkpoint ck;
  ck.state = sim.capture();
  ck.state.step = step;  // the store refuses a checkpoint whose meta and state disagree
  ck.meta.step = step;
  ck.meta.phase_index = 0;
  ck.meta.phase_progress = c.phases[0]->save().dump();
  ck.meta.runner_state = RunnerState{}.dump();
  ck.meta.campaign = c.filled.dump();
  return ck;
}

TEST(RunCheckpoints, AResumeReadsTheNewestBackAndRefusesThoseOfAnotherCampaign) {
  const fs::path dir = scratch("checkpoints");
  const char* text = R"({"name":"ck","seed":1,"container":{"radius":3.0},"phases":[{"type":"run","steps":20}]})";
  const CampaignConfig c = test::campaign_from(text);
  {
    RunCheckpoints run(dir.string(), c, nullptr);
    EXPECT_EQ(run.resume_point(std::nullopt), "no checkpoint was written: a new run starts from the beginning");
    EXPECT_FALSE(run.load_for_resume([](const std::string&) {}).has_value());
    for (int64_t step : {10, 20}) run.submit(std::make_shared<Checkpoint>(checkpoint_of(c, step)));
    run.drain();
    EXPECT_TRUE(run.take_errors().empty());
    EXPECT_NE(run.resume_point(std::nullopt).find("the checkpoint at step 20"), std::string::npos);
    EXPECT_NE(run.resume_point(30).find("the checkpoint at step 30"), std::string::npos);  // resumed from a later one
  }
  RunCheckpoints again(dir.string(), c, nullptr);
  std::string skipped;
  const auto back = again.load_for_resume([&](const std::string& m) { skipped += m + "\n"; });
  ASSERT_TRUE(back.has_value()) << skipped;
  EXPECT_EQ(back->meta.step, 20);

  const CampaignConfig other =
      test::campaign_from(R"({"name":"ck","seed":2,"container":{"radius":3.0},"phases":[{"type":"run","steps":20}]})");
  RunCheckpoints foreign(dir.string(), other, nullptr);
  try {
    (void)foreign.load_for_resume([](const std::string&) {});
    FAIL() << "resumed another campaign's checkpoint";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("belong to a different campaign"), std::string::npos) << e.what();
  }
}

TEST(RunCheckpoints, ACheckpointThatCouldNotBeWrittenStopsTheRunAtTheNextSubmission) {
  const fs::path dir = scratch("unwritable");
  const CampaignConfig c =
      test::campaign_from(R"({"name":"ck","seed":1,"container":{"radius":3.0},"phases":[{"type":"run","steps":20}]})");
  RunCheckpoints run(dir.string(), c, nullptr);
  fs::remove_all(dir / "checkpoints");
  { std::ofstream(dir / "checkpoints") << "a file where the folder should be"; }
  // The writer is another thread: the failure surfaces at the submission that follows it,
  // which may be the failing one itself when the writer is quick.
  std::string stop;
  for (int64_t step : {10, 20}) {
    try {
      run.submit(std::make_shared<Checkpoint>(checkpoint_of(c, step)));
      run.drain();
    } catch (const RunError& e) {
      stop = e.what();
      break;
    }
  }
  EXPECT_NE(stop.find("checkpoint at step 10 was not written"), std::string::npos) << stop;
}

}  // namespace
}  // namespace granpack
