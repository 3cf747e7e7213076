#include "protocols/runner.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <map>
#include <iostream>
#include <optional>
#include <sstream>

#include "core/checkpoint.hpp"
#include "core/errors.hpp"
#include "core/fsync.hpp"
#include "core/random.hpp"
#include "core/snapshot.hpp"
#include "protocols/insertion.hpp"
#include "protocols/json_reader.hpp"
#include "protocols/rough_base.hpp"
#include "protocols/phase.hpp"
#include "protocols/resume.hpp"
#include "protocols/run_log.hpp"
#include "protocols/run_summary.hpp"
#include "protocols/trajectory.hpp"

namespace granpack {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

int64_t peak_rss_bytes() {
  struct rusage u {};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<int64_t>(u.ru_maxrss) * 1024;
}

SceneConfig scene_of(const CampaignConfig& c, const RunOptions& o) {
  SceneConfig s = c.scene();
  s.threads_from_particles = o.threads_from_particles;
  return s;
}

class Runner {
 public:
  Runner(const CampaignConfig& c, const RunOptions& o)
      : c_(c),
        o_(o),
        sim_(scene_of(c, o), ParticleStore{}, o.domain),
        root_(!o.domain || o.domain->rank() == 0),
        store_((fs::path(o.out_dir) / "checkpoints").string(), static_cast<int>(c.checkpoint_keep)),
        trajectory_(o.out_dir, c.trajectory_every),
        log_((fs::path(o.out_dir) / "log.jsonl").string()) {
    if (sim_.parallel()) o_.progress_line = false;  // its figures would need collectives at random times
  }

  int run() {
    on_root([&] {
      fs::create_directories(o_.out_dir);
      refuse_a_folder_of_another_campaign();
    });
    const std::string campaign_text = c_.filled.dump(2) + "\n";
    size_t first_phase = 0;
    bool resumed_mid_phase = false;
    json phase_progress;
    if (o_.resume) {
      // Rank 0 reads; every rank learns what it found.
      std::optional<Checkpoint> ck;
      on_root([&] {
        ck = store_.load_newest_valid([&](const std::string& m) { note(m); },
                                      [&](const Checkpoint& c) { check_resumable(c, c_); });
      });
      const bool found = o_.domain ? o_.domain->broadcast(ck.has_value()) : ck.has_value();
      if (found) {
        // The same campaign, even when written by a version with fewer keys (filled alike).
        const bool foreign =
            root_ && ck->meta.campaign != c_.filled.dump() && !same_campaign(json::parse(ck->meta.campaign), c_.filled);
        if (o_.domain ? o_.domain->broadcast(foreign) : foreign)
          throw InputError(o_.out_dir +
                           ": its checkpoints belong to a different campaign (or one with other "
                           "settings); resume with the campaign that wrote them");
        if (!root_) ck.emplace();
        if (o_.domain && o_.domain->parallel()) share_checkpoint(*ck, *o_.domain);
        sim_.restore(std::move(ck->state));
        first_phase = static_cast<size_t>(ck->meta.phase_index);
        phase_progress = json::parse(ck->meta.phase_progress);
        const RunnerState books = RunnerState::parse(ck->meta.runner_state);
        summary_phases_ = books.phases;
        wall_before_ = books.wall_seconds;
        particle_steps_before_ = books.particle_steps;
        timed_out_ = books.relax_timed_out;
        restored_entry_ = books.current;
        resumed_mid_phase = true;
        resumed_from_ = sim_.step_count();
        on_root([&] {
          log_.trim_after(sim_.step_count());
          trajectory_.resume_at(sim_.step_count());
        });
        note("resumed from the checkpoint at step " + std::to_string(sim_.step_count()) + " (phase " +
             std::to_string(first_phase) + ", " + c_.phases[first_phase]->label() + ")");
      } else {
        note("no usable checkpoint in " + store_.dir() + "; starting from the beginning");
      }
    }
    if (!resumed_mid_phase) {
      if (root_) log_.start_fresh();  // rank 0 alone owns the files
      on_root([&] { trajectory_.start_fresh(); });
      if (c_.container && c_.container->rough) {
        sim_.insert(settle_rough_layer(c_));
        note("rough base: " + std::to_string(sim_.global_particle_count()) +
             " frozen particles up to z = " + std::to_string(c_.container->rough_height));
      }
    }
    on_root([&] {
      write_file_atomically((fs::path(o_.out_dir) / "campaign.json").string(), campaign_text);
      log_.open();
    });
    // A summary that says "running" from the start: a run killed before its first phase
    // ends leaves that, never the summary of an earlier run in the same folder.
    start_ = Clock::now();
    write_summary(false);
    particles_now_ = sim_.global_particle_count();

    PhaseContext ctx{sim_, c_, o_.out_dir, [this](const std::string& m) { note(m); },
                     [this](ParticleStore p) { sim_.replace_particles(std::move(p)); }};
    try {
      for (size_t k = first_phase; k < c_.phases.size(); ++k)
        run_phase(k, ctx, resumed_mid_phase && k == first_phase ? &phase_progress : nullptr);
    } catch (const InstabilityError& e) {
      throw InstabilityError(record_stop("unstable", e.what()));
    } catch (const RunError& e) {
      throw RunError(record_stop("failed", e.what()));  // a full disk, say: the summary says so even then
    } catch (const std::bad_alloc&) {
      throw RunError(record_stop("failed", "out of memory", false));
    }
    store_.drain();
    report_checkpoint_errors();
    write_summary(true);
    if (o_.progress_line) std::fprintf(stderr, "\n");
    return timed_out_ ? 4 : 0;
  }

 private:
  // One output folder holds one campaign's run: a run of another campaign there would
  // mix the two (its checkpoints pruned as older than the first's, the first's snapshots
  // beside its summary). The same campaign (output settings and analysis options aside)
  // may start over or resume there.
  void refuse_a_folder_of_another_campaign() const {
    const fs::path earlier = fs::path(o_.out_dir) / "campaign.json";
    if (!fs::exists(earlier)) return;
    json ran;
    try {
      ran = read_json_file(earlier.string());
    } catch (const std::exception&) {
      ran = nullptr;
    }
    if (!ran.is_null() && same_campaign(ran, c_.filled)) return;
    const std::string name = ran.is_object() && ran.contains("name") && ran["name"].is_string()
                                 ? "campaign \"" + ran["name"].get<std::string>() + "\""
                                 : "a campaign whose campaign.json cannot be read";
    throw InputError(o_.out_dir + " holds the outputs of another run (" + name +
                     ", or one with other settings); give this run another --out (or output.dir), or remove "
                     "that folder first");
  }

  // Rank 0's file work, its outcome agreed by every rank (a failure stops them all).
  void on_root(const std::function<void()>& f) const {
    if (o_.domain)
      o_.domain->on_root(f);
    else
      f();
  }

  // Every rank takes part in gathering the frame; rank 0 writes it once the checkpoint
  // writer is idle (one thread on HDF5 at a time).
  void write_trajectory_frame() {
    const Snapshot snap = take_snapshot(sim_, c_.filled.dump(), "trajectory");
    on_root([&] {
      store_.drain();
      trajectory_.write(snap);
    });
  }

  double wall_seconds() const { return wall_before_ + std::chrono::duration<double>(Clock::now() - start_).count(); }

  void note(const std::string& m) {
    notes_.push_back(m);
    if (!root_) return;
    if (o_.progress_line) std::fprintf(stderr, "\n");
    std::fprintf(stderr, "granpack: %s\n", m.c_str());
  }

  void run_phase(size_t index, PhaseContext& ctx, const json* progress) {
    Phase& ph = *c_.phases[index];
    phase_index_ = index;
    sim_.set_drag(ph.drag());
    sim_.set_kinetic_each_step(ph.reads_kinetic_energy_each_step());
    bool outlet_open = false;  // opened by this phase or one before it
    for (size_t k = 0; k <= index; ++k) outlet_open = outlet_open || c_.phases[k]->opens_outlet();
    sim_.set_outlet_open(outlet_open);
    if (progress)
      ph.restore(*progress);
    else {
      store_.drain();  // the writer is the only thread on HDF5 while it runs
      ph.begin(ctx);
    }
    phase_label_ = ph.label();
    json entry = progress ? json(restored_phase_entry_or_new(index, ph)) : new_phase_entry(index, ph);
    const int64_t start_step = entry["start_step"];
    const double wall_at_start = entry["wall_at_start"];
    double phase_overlap = entry["max_overlap"];
    double window_particle_steps = 0;
    auto window_start = Clock::now();
    auto last_progress = Clock::now();
    particle_steps_phase_ = entry["particle_steps"];

    for (;;) {
      ph.before_step(ctx);
      if (ph.done(ctx)) break;
      sim_.step();
      const auto n = static_cast<double>(sim_.owned_count());  // summed over ranks when reported
      window_particle_steps += n;
      particle_steps_phase_ += n;
      phase_overlap = std::max(phase_overlap, sim_.max_overlap());
      const int64_t step = sim_.step_count();
      if (step % c_.log_every == 0) {
        log_line(window_particle_steps, window_start);
        window_particle_steps = 0;
        window_start = Clock::now();
      }
      if (c_.checkpoint_every > 0 && step % c_.checkpoint_every == 0) {
        entry["max_overlap"] = phase_overlap;
        entry["particle_steps"] = particle_steps_phase_;
        checkpoint(ph, entry);
      }
      if (trajectory_.due(step)) write_trajectory_frame();
      if (o_.progress_line && Clock::now() - last_progress > std::chrono::milliseconds(500)) {
        progress_line(ph, ctx, start_step);
        last_progress = Clock::now();
      } else if (!o_.progress_line && o_.progress_every_seconds > 0 && root_ &&
                 std::chrono::duration<double>(Clock::now() - last_progress).count() >= o_.progress_every_seconds) {
        plain_progress_line(ph, ctx, start_step);
        last_progress = Clock::now();
      }
    }
    PhaseResult result;
    ph.end(ctx, result);
    if (result.relax_timed_out) timed_out_ = true;
    log_line(window_particle_steps, window_start);

    const int64_t steps = sim_.step_count() - start_step;
    if (o_.domain) particle_steps_phase_ = o_.domain->sum(particle_steps_phase_);
    particles_now_ = sim_.global_particle_count();
    const double wall = wall_seconds() - wall_at_start;
    entry.erase("wall_at_start");
    entry.erase("start_step");
    entry["steps"] = steps;
    entry["time"] = static_cast<double>(steps) * c_.timestep;
    entry["wall_seconds"] = wall;
    entry["particle_steps"] = particle_steps_phase_;
    entry["particle_steps_per_second"] = wall > 0 ? particle_steps_phase_ / wall : 0.0;
    entry["particles"] = particles_now_;
    entry["max_overlap"] = std::max(phase_overlap, sim_.max_overlap());
    const EnergyBalance e = sim_.energy_balance();
    entry["energy"] = {{"kinetic", e.kinetic},
                       {"elastic", e.elastic},
                       {"dissipated_contacts", e.dissipated_contacts},
                       {"dissipated_drag", e.dissipated_drag},
                       {"gravity_work", e.gravity_work},
                       {"inserted_kinetic", e.inserted_kinetic},
                       {"initial", e.initial},
                       {"removed", e.removed},
                       {"residual", e.residual}};
    entry["errors"] = {{"max_overlap_over_d", entry["max_overlap"]}, {"energy_balance_residual", e.relative_residual}};
    if (result.extra.contains("force_balance"))
      entry["errors"]["force_balance_residual"] = result.extra["force_balance"]["residual"];
    for (auto it = result.extra.begin(); it != result.extra.end(); ++it) entry[it.key()] = it.value();
    summary_phases_.push_back(entry);
    particle_steps_before_ += particle_steps_phase_;
    particle_steps_phase_ = 0;
    current_entry_ = json();
    write_summary(false);
  }

  json new_phase_entry(size_t index, const Phase& ph) {
    current_entry_ = {{"index", index},
                      {"type", ph.type()},
                      {"label", ph.label()},
                      {"start_step", sim_.step_count()},
                      {"wall_at_start", wall_seconds()},
                      {"max_overlap", 0.0},
                      {"particle_steps", 0.0}};
    return current_entry_;
  }
  json restored_phase_entry_or_new(size_t index, const Phase& ph) {
    if (!restored_entry_.is_null()) return restored_entry_;
    return new_phase_entry(index, ph);
  }

  // Collective under MPI: every rank takes part in the gather; rank 0 writes.
  void checkpoint(const Phase& ph, const json& entry) {
    auto c = std::make_shared<Checkpoint>();
    c->state = sim_.capture();
    on_root([&] { submit_checkpoint(ph, entry, std::move(c)); });
  }

  void submit_checkpoint(const Phase& ph, const json& entry, std::shared_ptr<Checkpoint> c) {
    c->meta.step = sim_.step_count();
    c->meta.phase_index = static_cast<int64_t>(phase_index_);
    c->meta.phase_progress = ph.save().dump();
    c->meta.runner_state =
        RunnerState{summary_phases_, wall_seconds(), particle_steps_before_, timed_out_, entry}.dump();
    c->meta.campaign = c_.filled.dump();
    store_.submit(std::move(c));
    stop_on_checkpoint_errors();
  }

  // A checkpoint that could not be written ends the run: it would go on unable to resume.
  void stop_on_checkpoint_errors() {
    const auto errors = store_.take_errors();
    if (!errors.empty()) throw RunError(errors.front());
  }

  // After the last phase a failed checkpoint costs nothing: the results are written.
  void report_checkpoint_errors() {
    for (const auto& e : store_.take_errors()) note(e);
  }

  // A run that stops: pending checkpoints (earlier, sound states) land first, then the
  // summary records the status and why, with what a resume continues from. collective:
  // false where this rank may be failing alone (out of memory). Returns the reason.
  std::string record_stop(const char* status, const std::string& what, bool collective = true) {
    store_.drain();
    const std::string why = what + "; " + resume_point();
    status_ = status;
    notes_.push_back(why);
    write_summary_even_when_full(collective);
    return why;
  }

  // What a stopped run can be resumed from, as the user should be told.
  std::string resume_point() {
    std::optional<int64_t> step = store_.newest_written_step();
    if (resumed_from_) step = std::max(step.value_or(*resumed_from_), *resumed_from_);
    if (!step) return "no checkpoint was written: a new run starts from the beginning";
    return "the checkpoint at step " + std::to_string(*step) + " in " + store_.dir() +
           " is kept: `--resume` continues from it";
  }

  // Collective under MPI (every rank calls it at the same steps); rank 0 writes.
  void log_line(double window_particle_steps, Clock::time_point window_start) {
    const double window = std::chrono::duration<double>(Clock::now() - window_start).count();
    const double ke = sim_.kinetic_energy_per_particle();
    const int64_t particles = sim_.global_particle_count();
    const RunObservables seen = sim_.observables();
    if (o_.domain) window_particle_steps = o_.domain->sum(window_particle_steps);
    on_root([&] { write_log_line(window > 0 ? window_particle_steps / window : 0.0, ke, particles, seen); });
  }

  void write_log_line(double particle_steps_per_second, double ke, int64_t particles, const RunObservables& seen) {
    json line = {{"step", sim_.step_count()},
                 {"time", sim_.time()},
                 {"phase", phase_label_},
                 {"phase_index", phase_index_},
                 {"particles", particles},
                 {"ke_per_particle", ke},
                 {"max_overlap", sim_.max_overlap()},
                 {"wall_seconds", wall_seconds()},
                 {"particle_steps_per_second", particle_steps_per_second},
                 {"max_speed", seen.max_speed},
                 {"coordination", seen.coordination},
                 {"pile_top", seen.pile_top}};
    if (sim_.parallel()) {
      line["imbalance"] = sim_.domain()->imbalance();
      line["imbalance_particles"] = sim_.domain()->particle_imbalance();
    }
    log_.write(line);
  }

  void progress_line(const Phase& ph, const PhaseContext& ctx, int64_t start_step) {
    const double wall = wall_seconds();
    const std::string left = time_left_text(ph, ctx, start_step);
    std::ostringstream s;
    s << "\r[" << phase_index_ + 1 << "/" << c_.phases.size() << " " << ph.label() << "] step " << sim_.step_count()
      << "  " << ph.progress(ctx);
    const double steps_done = static_cast<double>(sim_.step_count() - start_step);
    const double rate = steps_done / std::max(1e-9, wall - phase_wall_start());
    s << "  " << static_cast<long>(rate) << " steps/s";
    if (!left.empty()) s << "  " << left;
    s << "   ";
    std::fprintf(stderr, "%s", s.str().c_str());
    std::fflush(stderr);
  }
  // For a log or a batch job: one line at a time, rank 0 only, from what this rank knows
  // (under MPI the phase's own figures would need the other ranks, so they are left out).
  void plain_progress_line(const Phase& ph, const PhaseContext& ctx, int64_t start_step) {
    const double wall = wall_seconds();
    const double steps_done = static_cast<double>(sim_.step_count() - start_step);
    const double rate = steps_done / std::max(1e-9, wall - phase_wall_start());
    std::ostringstream s;
    s << "granpack: [" << phase_index_ + 1 << "/" << c_.phases.size() << " " << ph.label() << "] step "
      << sim_.step_count() << ", t = " << sim_.time() << " tau";
    if (!sim_.parallel()) s << ", " << ph.progress(ctx);
    s << ", " << static_cast<long>(rate) << " steps/s, " << static_cast<long>(wall) << " s so far";
    if (!sim_.parallel()) {
      const std::string left = time_left_text(ph, ctx, start_step);
      if (!left.empty()) s << ", " << left;
    }
    s << "\n";
    std::fprintf(stderr, "%s", s.str().c_str());
    std::fflush(stderr);
  }
  // "~N s left" from the phase's simulated time left and this phase's wall seconds per
  // simulated tau so far; "(a guess)" when the phase can only guess its time left.
  std::string time_left_text(const Phase& ph, const PhaseContext& ctx, int64_t start_step) const {
    const auto left = ph.time_left(ctx);
    const double tau_done = static_cast<double>(sim_.step_count() - start_step) * c_.timestep;
    const double wall_done = wall_seconds() - phase_wall_start();
    if (!left || tau_done <= 0.0 || wall_done <= 0.0) return "";
    std::ostringstream s;
    s << "~" << static_cast<long>(left->tau * wall_done / tau_done) << " s left" << (left->guess ? " (a guess)" : "");
    return s.str();
  }

  double phase_wall_start() const {
    return current_entry_.is_object() && current_entry_.contains("wall_at_start")
               ? current_entry_["wall_at_start"].get<double>()
               : 0.0;
  }

  // Collective under MPI (every rank calls it at the same points); rank 0 writes.
  void write_summary_even_when_full(bool collective) {
    const json over_ranks = collective && sim_.parallel() ? stage_seconds_over_ranks() : json();
    // Not through on_root: the run is stopping with this error already, whatever the disk says.
    if (root_)
      write_small_file_even_when_full((fs::path(o_.out_dir) / "summary.json").string(), summary_now(false, over_ranks));
  }

  void write_summary(bool final) {
    const json over_ranks = sim_.parallel() ? stage_seconds_over_ranks() : json();
    on_root([&] { write_summary_file(final, over_ranks); });
  }

  // Seconds per stage over the ranks, min, mean and max: the spread is the imbalance in
  // time (the log's `imbalance` is the one in cost), and ghost_exchange is the waiting.
  json stage_seconds_over_ranks() const {
    const Domain& d = *o_.domain;
    const auto mine = sim_.stage_seconds();
    std::string names;  // rank 0's stages; a rank without one counts zero
    for (const auto& [name, sec] : mine) names += name + "\n";
    d.broadcast(names);
    std::vector<std::string> list;
    for (size_t a = 0, b; (b = names.find('\n', a)) != std::string::npos; a = b + 1)
      list.push_back(names.substr(a, b - a));
    const std::map<std::string, double> seconds(mine.begin(), mine.end());
    const int n = static_cast<int>(list.size());
    std::vector<double> hi(n, 0.0), neg_lo(n, 0.0), total(n, 0.0);
    for (int k = 0; k < n; ++k) {
      const auto it = seconds.find(list[k]);
      const double v = it == seconds.end() ? 0.0 : it->second;
      hi[k] = v, neg_lo[k] = -v, total[k] = v;
    }
    d.max(hi.data(), n);
    d.max(neg_lo.data(), n);
    d.sum(total.data(), n);
    json j = json::object();
    for (int k = 0; k < n; ++k) j[list[k]] = {{"min", -neg_lo[k]}, {"mean", total[k] / d.size()}, {"max", hi[k]}};
    return j;
  }

  void write_summary_file(bool final, const json& stage_seconds_over_ranks) {
    write_file_atomically((fs::path(o_.out_dir) / "summary.json").string(),
                          summary_now(final, stage_seconds_over_ranks));
  }

  std::string summary_now(bool final, const json& stage_seconds_over_ranks) {
    RunFigures f;
    f.campaign = c_.name;
    f.status = final ? (timed_out_ ? "relax_time_limit" : "completed") : status_;
    f.phases = summary_phases_;
    f.notes = notes_;
    f.time = sim_.time();
    f.wall_seconds = wall_seconds();
    f.particle_steps = particle_steps_before_;
    f.particles = particles_now_;
    f.ranks = o_.domain ? o_.domain->size() : 1;
    f.threads = o_.threads;
    f.state_bytes = sim_.state_bytes();
    f.neighbor_rebuilds = sim_.neighbor_rebuilds();
    f.peak_rss_bytes = peak_rss_bytes();
    f.stages = sim_.stage_names();
    f.stage_seconds = sim_.stage_seconds();
    f.stage_seconds_over_ranks = stage_seconds_over_ranks;
    return summary_text(f);
  }

  const CampaignConfig& c_;
  RunOptions o_;
  Simulation sim_;
  bool root_ = true;
  int64_t particles_now_ = 0;
  CheckpointStore store_;
  TrajectoryWriter trajectory_;
  RunLog log_;
  Clock::time_point start_;
  std::optional<int64_t> resumed_from_;  // the step of the checkpoint this run resumed from
  double wall_before_ = 0;
  double particle_steps_before_ = 0, particle_steps_phase_ = 0;
  json summary_phases_ = json::array();
  json current_entry_, restored_entry_;
  std::vector<std::string> notes_;
  std::string phase_label_;
  size_t phase_index_ = 0;
  bool timed_out_ = false;
  std::string status_ = "running";
};

}  // namespace

int run_campaign(const CampaignConfig& campaign, const RunOptions& options) {
  Runner r(campaign, options);
  return r.run();
}

}  // namespace granpack
