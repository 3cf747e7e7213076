// measure: write snapshots/NAME.h5 of the pack with every contact and analyze it into
// report/NAME/.
#include <filesystem>

#include "analysis/analyze.hpp"
#include "core/errors.hpp"
#include "core/fsync.hpp"
#include "core/snapshot.hpp"
#include "protocols/phases.hpp"

namespace granpack {

namespace {

class MeasurePhase : public Phase {
 public:
  MeasurePhase(std::string name, analysis::Options opt) : name_(std::move(name)), options_(opt) {}
  std::string type() const override { return "measure"; }
  std::string label() const override { return "measure(" + name_ + ")"; }

  void begin(PhaseContext& ctx) override {
    // The snapshot's contacts are those of the present particles (a measure right after a
    // pour, whose last group has not yet been stepped, recorded none against the walls).
    if (!ctx.sim.forces_current()) ctx.sim.setup();
    const Snapshot snap = take_snapshot(ctx.sim, ctx.campaign.filled.dump(), name_);  // gathered to rank 0
    // Rank 0 writes and analyzes; every rank learns whether that worked.
    if (ctx.sim.domain())
      ctx.sim.domain()->on_root([&] { write_and_analyze(ctx, snap); });
    else
      write_and_analyze(ctx, snap);
  }
  void write_and_analyze(PhaseContext& ctx, const Snapshot& snap) {
    namespace fs = std::filesystem;
    fs::create_directories(fs::path(ctx.out_dir) / "snapshots");
    const std::string path = (fs::path(ctx.out_dir) / "snapshots" / (name_ + ".h5")).string();
    write_snapshot(path, snap);
    write_xdmf(path, snap);
    const std::string report_dir = (fs::path(ctx.out_dir) / "report" / name_).string();
    try {
      report_ = analysis::analyze({snap}, options_);
    } catch (const InputError& e) {
      // The snapshot is written; a pack that cannot be measured (no mobile particle, say)
      // gets a report that says why instead of ending the campaign.
      ctx.note(std::string("measure ") + name_ + ": " + e.what());
      fs::create_directories(report_dir);
      write_file_atomically(report_dir + "/report.json", json{{"particles", 0}, {"error", e.what()}}.dump(2) + "\n");
      return;
    }
    analysis::write_report(report_, {snap}, report_dir, options_.plots);
  }

  bool done(PhaseContext&) override { return true; }
  void end(PhaseContext&, PhaseResult& r) override {
    r.extra["snapshot"] = "snapshots/" + name_ + ".h5";
    r.extra["report"] = "report/" + name_ + "/report.json";
    if (report_.contains("force_balance")) r.extra["force_balance"] = report_["force_balance"];
    for (const char* k : {"phi_core", "phi_section", "phi_bulk"})
      if (report_.contains(k)) r.extra[k] = report_[k];
    if (report_.contains("coordination_core")) r.extra["coordination_core"] = report_["coordination_core"];
  }

 private:
  std::string name_;
  analysis::Options options_;
  json report_;
};

}  // namespace

std::shared_ptr<Phase> make_measure_phase(ObjectReader& in, const CampaignConfig&) {
  const std::string name = in.string("name", "final");
  if (!is_plain_name(name))
    in.fail("name", "1 to 100 letters, digits, '.', '_' or '-', not starting with '.' (it names files)",
            describe(in.raw("name")));
  analysis::Options opt;
  // Unset: the base region is chosen from the stress profile; the key overrides it.
  if (in.has("bottom_exclusion")) opt.bottom_exclusion = in.non_negative("bottom_exclusion", std::nullopt);
  opt.plots = in.choice("plots", "png", {"png", "none"}) == "png";
  in.finish({"type"});
  return std::make_shared<MeasurePhase>(name, opt);
}

}  // namespace granpack
