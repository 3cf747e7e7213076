#pragma once
// What a resumed run reads back beside the simulation's state: the runner's own books
// (RunnerState, the checkpoint's runner_state), whether a checkpoint fits the campaign at
// all (check_resumable: the store then falls back to an older one), and under MPI rank
// 0's checkpoint scalars shared with every rank.
#include <string>

#include "core/checkpoint.hpp"
#include "core/domain.hpp"
#include "protocols/campaign.hpp"
#include "protocols/json_reader.hpp"

namespace granpack {

// The runner's books at a checkpoint: the summary entries of the finished phases, the
// wall seconds and particle-steps of the run so far, whether a relax hit its time limit,
// and the entry of the phase in progress (null between phases).
struct RunnerState {
  json phases = json::array();
  double wall_seconds = 0.0;
  double particle_steps = 0.0;
  bool relax_timed_out = false;
  json current;  // null, or start_step, wall_at_start, max_overlap, particle_steps, ...

  std::string dump() const;
  // Throws std::runtime_error naming the first key that is missing or of the wrong type
  // (nlohmann's parse error on text that is no JSON).
  static RunnerState parse(const std::string& text);
};

// Throws, with the reason, when a checkpoint that verified cannot be continued from: its
// phase index, its phase's progress or the runner's books do not fit this campaign.
void check_resumable(const Checkpoint& c, const CampaignConfig& campaign);

// Rank 0's checkpoint meta and state scalars on every rank (the particles stay on rank 0;
// the first step's rebuild distributes them). Collective.
void share_checkpoint(Checkpoint& ck, const Domain& domain);

}  // namespace granpack
