#pragma once
// A run's checkpoints: its state handed to the store's writer thread while the steps go
// on (rank 0 writes), the newest usable one read back for a resume, and what a stopped
// run can be resumed from. The runner keeps the books that go into the meta; this class
// knows the store, the campaign they must fit and the ranks that share them.
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "core/checkpoint.hpp"
#include "core/domain.hpp"
#include "protocols/campaign.hpp"

namespace granpack {

class RunCheckpoints {
 public:
  // out_dir: the run's folder (checkpoints go to out_dir/checkpoints); domain: null or
  // one rank for a run in one process.
  RunCheckpoints(const std::string& out_dir, const CampaignConfig& campaign, const Domain* domain);

  // The newest checkpoint that verifies and fits the campaign, known to every rank (its
  // particles on rank 0 only; the first step distributes them), or none. Throws
  // InputError when the folder's checkpoints belong to another campaign. note() hears
  // of each checkpoint skipped. Collective.
  std::optional<Checkpoint> load_for_resume(const std::function<void(const std::string&)>& note);

  // Rank 0: hands a captured state, its meta filled in, to the writer and returns. A
  // checkpoint that failed to be written before is a RunError here: a run that cannot
  // checkpoint would go on unable to resume.
  void submit(std::shared_ptr<Checkpoint> c);
  // Waits until every submitted checkpoint is written (or failed): before anything else
  // touches HDF5, and before a run's end.
  void drain() { store_.drain(); }
  // The writer's failures not yet reported (after the last phase they cost nothing but a
  // note: the results are written).
  std::vector<std::string> take_errors() { return store_.take_errors(); }

  // What a stopped run can be resumed from, as the user should be told: the newest
  // checkpoint written, or the one this run resumed from.
  std::string resume_point(std::optional<int64_t> resumed_from);

  const std::string& dir() const { return store_.dir(); }

 private:
  std::string out_dir_;
  const CampaignConfig& campaign_;
  const Domain* domain_;
  CheckpointStore store_;
};

}  // namespace granpack
