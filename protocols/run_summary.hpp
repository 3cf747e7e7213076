#pragma once
// summary.json, the campaign's outcome so far: rewritten at the start (status "running"),
// at every phase's end, at the end and when a run stops (with why and what a resume
// continues from). Built from plain figures, so that its keys and totals are tested
// without running anything.
#include <cstdint>
#include <string>
#include <vector>

#include "core/domain.hpp"
#include "core/simulation.hpp"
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
  long balance_rebuilds = 0;  // of those, made to rebalance the ranks
  int64_t peak_rss_bytes = 0;
  std::vector<std::string> stages;
  std::vector<std::pair<std::string, double>> stage_seconds;
  json stage_seconds_over_ranks;  // null on one rank
  std::string mpi_exchange;       // how the ranks' step exchanges travel; empty on one rank
};

// The summary's text (JSON, 2-space indented, a final newline): the figures, plus the
// totals of the phases (steps summed, the largest overlap) and the rate.
std::string summary_text(const RunFigures& f);

// What a phase did, for its summary entry.
struct PhaseOutcome {
  int64_t steps = 0;
  double time = 0.0;            // simulated, tau
  double wall_seconds = 0.0;    // this phase's, over the runs that made it
  double particle_steps = 0.0;  // over all ranks
  int64_t particles = 0;        // at the phase's end
  double max_overlap = 0.0;     // over d, the phase's largest
  EnergyBalance energy;         // at the phase's end
  json extra = json::object();  // the phase's own figures (PhaseResult::extra)
};

// The summary entry of a finished phase: the entry it started with (index, type, label;
// its running books dropped) with the outcome, its errors (overlap, energy balance, and
// the force balance where the phase measured one) and the phase's own figures.
json finished_phase_entry(json started, const PhaseOutcome& o);

// Seconds per stage over the ranks, min, mean and max (rank 0's stages; a rank without
// one counts zero): the spread is the imbalance in time. Collective.
json stage_seconds_over_ranks(const Domain& d, const std::vector<std::pair<std::string, double>>& mine);

}  // namespace granpack
