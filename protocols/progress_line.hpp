#pragma once
// The progress a run shows while it steps: a live line rewritten in place on a terminal,
// or a plain line every so many seconds for a log or a batch job. Built from plain
// figures, so that its wording is tested without running anything.
#include <cstdint>
#include <optional>
#include <string>

#include "protocols/phase.hpp"

namespace granpack {

struct ProgressFigures {
  size_t phase_index = 0;  // from 0
  size_t phases = 1;
  std::string label;  // the phase's
  int64_t step = 0;
  double time = 0.0;                    // simulated, tau
  std::string phase_progress;           // the phase's own words; empty: not known on this rank
  double phase_steps = 0.0;             // steps of this phase so far (this run and those it resumed)
  double phase_wall = 0.0;              // wall seconds of this phase so far
  double run_wall = 0.0;                // wall seconds of the run so far
  double timestep = 0.0;                // tau per step
  std::optional<Phase::TimeLeft> left;  // the phase's simulated time left, if known on this rank
};

// "~N s left": the phase's simulated time left at this phase's wall seconds per tau so
// far, "(a guess)" when the phase only guesses; empty when nothing can be said yet.
std::string time_left_text(const ProgressFigures& f);

// "\r[k/n label] step S  <progress>  R steps/s  ~N s left   " (no newline).
std::string live_progress_line(const ProgressFigures& f);

// "granpack: [k/n label] step S, t = T tau, <progress>, R steps/s, W s so far, ~N s left\n",
// the phase's parts left out where they are not known.
std::string plain_progress_line(const ProgressFigures& f);

}  // namespace granpack
