// The runner's parts that stand alone: the run log (lines kept across a resume, a torn
// line dropped, a refused write reported), the runner's books at a checkpoint (written
// and read back, refused with the key that is wrong), and whether a checkpoint fits the
// campaign it is resumed with. The whole runner: tests/apps/resume_test.cpp.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "campaign_helpers.hpp"
#include "core/errors.hpp"
#include "protocols/resume.hpp"
#include "protocols/run_log.hpp"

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

}  // namespace
}  // namespace granpack
