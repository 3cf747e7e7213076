#include "protocols/run_checkpoints.hpp"

#include <filesystem>

#include "core/errors.hpp"
#include "protocols/resume.hpp"

namespace granpack {

RunCheckpoints::RunCheckpoints(const std::string& out_dir, const CampaignConfig& campaign, const Domain* domain)
    : out_dir_(out_dir),
      campaign_(campaign),
      domain_(domain),
      store_((std::filesystem::path(out_dir) / "checkpoints").string(), static_cast<int>(campaign.checkpoint_keep)) {}

std::optional<Checkpoint> RunCheckpoints::load_for_resume(const std::function<void(const std::string&)>& note) {
  const bool root = !domain_ || domain_->rank() == 0;
  // Rank 0 reads; every rank learns what it found.
  std::optional<Checkpoint> ck;
  const auto read = [&] {
    ck = store_.load_newest_valid(note, [&](const Checkpoint& c) { check_resumable(c, campaign_); });
  };
  if (domain_)
    domain_->on_root(read);
  else
    read();
  const bool found = domain_ ? domain_->broadcast(ck.has_value()) : ck.has_value();
  if (!found) return std::nullopt;
  // The same campaign, even when written by a version with fewer keys (filled alike).
  const bool foreign = root && ck->meta.campaign != campaign_.filled.dump() &&
                       !same_campaign(json::parse(ck->meta.campaign), campaign_.filled);
  if (domain_ ? domain_->broadcast(foreign) : foreign)
    throw InputError(out_dir_ +
                     ": its checkpoints belong to a different campaign (or one with other "
                     "settings); resume with the campaign that wrote them");
  if (!root) ck.emplace();
  if (domain_ && domain_->parallel()) share_checkpoint(*ck, *domain_);
  return ck;
}

void RunCheckpoints::submit(std::shared_ptr<Checkpoint> c) {
  store_.submit(std::move(c));
  const auto errors = store_.take_errors();
  if (!errors.empty()) throw RunError(errors.front());
}

std::string RunCheckpoints::resume_point(std::optional<int64_t> resumed_from) {
  std::optional<int64_t> step = store_.newest_written_step();
  if (resumed_from) step = std::max(step.value_or(*resumed_from), *resumed_from);
  if (!step) return "no checkpoint was written: a new run starts from the beginning";
  return "the checkpoint at step " + std::to_string(*step) + " in " + store_.dir() +
         " is kept: `--resume` continues from it";
}

}  // namespace granpack
