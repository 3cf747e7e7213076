#pragma once
// summary.json, the campaign's outcome so far: rewritten at the start (status "running"),
// at every phase's end, at the end and when a run stops (with why and what a resume
// continues from). Built from plain figures, so that its keys and totals are tested
// without running anything.
#include <cstdint>
#include <string>
#include <vector>

#include "protocols/json_reader.hpp"

namespace granpack {

// The run's figures at the moment the summary is written.
struct RunFigures {
  std::string campaign;         // the campaign's name
  std::string status;           // running, completed, relax_time_limit, unstable, failed
  json phases = json::array();  // the finished phases' entries
  std::vector<std::string> notes;
  double time = 0.0;            // simulated, tau
  double wall_seconds = 0.0;    // this run's and those of the runs it resumed
  double particle_steps = 0.0;  // of the finished phases, over all ranks
  int64_t particles = 0;
  int ranks = 1, threads = 1;
  size_t state_bytes = 0;
  long neighbor_rebuilds = 0;
  int64_t peak_rss_bytes = 0;
  std::vector<std::string> stages;
  std::vector<std::pair<std::string, double>> stage_seconds;
  json stage_seconds_over_ranks;  // null on one rank
};

// The summary's text (JSON, 2-space indented, a final newline): the figures, plus the
// totals of the phases (steps summed, the largest overlap) and the rate.
std::string summary_text(const RunFigures& f);

}  // namespace granpack
