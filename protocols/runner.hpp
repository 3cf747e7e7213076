#pragma once
// Runs a campaign's phases in order: the step loop, log.jsonl, summary.json, the
// progress line, checkpoints and resume.
#include <string>

#include "core/domain.hpp"
#include "protocols/campaign.hpp"

namespace granpack {

struct RunOptions {
  std::string out_dir;
  bool resume = false;
  bool progress_line = false;           // a live line on a terminal
  double progress_every_seconds = 0.0;  // > 0: a plain progress line this often (output not a terminal)
  int threads = 1;
  size_t threads_from_particles = 2500;  // SceneConfig::threads_from_particles
  Domain* domain = nullptr;              // MPI ranks; null or one rank: this process does everything
};

// Exit status of a completed run: 0, or 4 when a relax phase hit its time limit.
int run_campaign(const CampaignConfig& campaign, const RunOptions& options);

}  // namespace granpack
