#pragma once
// `granpack batch`: runs every case of a sweep, K at a time, each as its own
// `granpack run --resume` process, so that a case that crashes takes nothing else down
// and a batch stopped at any moment (kill -9 included: the cases die with it) finishes,
// when started again, with the results an uninterrupted batch gives: completed cases
// are skipped, interrupted ones resume from their checkpoints to the bit.
//
//   DIR/cases/CASE.json    the case's campaign (runnable on its own)
//   DIR/CASE/              the case's outputs (summary.json, snapshots, report)
//   DIR/logs/CASE.log      what the case printed
//   DIR/batch.json         every case's status, exit code, attempts and wall seconds
//   DIR/summary.{csv,json} DIR/figures/   the study's summary (analysis/study.hpp)
#include <optional>
#include <string>

#include "protocols/sweep.hpp"

namespace granpack {

struct BatchOptions {
  std::string executable;  // the granpack binary that runs each case
  int jobs = 1;            // cases at once
  int threads = 1;         // threads of each case
  bool reanalyze = false;  // analyze every case's stored snapshots again before the summary
  bool plots = true;
  std::optional<std::string> only_case;  // a case name or index: run that one only (job arrays)
};

// True when DIR/CASE/summary.json says the case ran to its end (completed, or a relax
// that hit its time limit after writing its outputs) and, given the case's campaign, the
// folder's campaign.json is that campaign (a folder reused for another campaign is not
// taken for this one's result).
bool case_completed(const std::string& case_dir, const json* campaign = nullptr);

// Writes DIR/cases/*.json; runs what is not completed; writes the summary when every
// case is done. Returns 0 when every case completed, 1 otherwise (the message names
// the cases that did not).
int run_batch(const Sweep& sweep, const BatchOptions& options);

// The study summary of whatever cases are completed (no case is run).
void summarize_batch(const Sweep& sweep, const BatchOptions& options);

// A Slurm job-array script: one array task per case, each `granpack batch SWEEP --case
// $SLURM_ARRAY_TASK_ID` (the same skip and resume logic); the summary afterwards with
// `granpack batch SWEEP --summary-only`.
std::string slurm_array_script(const Sweep& sweep, const std::string& sweep_path, const BatchOptions& options);

}  // namespace granpack
