#include "protocols/runner.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <optional>

#include "core/checkpoint.hpp"
#include "core/errors.hpp"
#include "core/fsync.hpp"
#include "core/random.hpp"
#include "core/snapshot.hpp"
#include "protocols/insertion.hpp"
#include "protocols/json_reader.hpp"
#include "protocols/rough_base.hpp"
#include "protocols/phase.hpp"
#include "protocols/progress_line.hpp"
#include "protocols/resume.hpp"
#include "protocols/run_checkpoints.hpp"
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
        checkpoints_(o.out_dir, c, o.domain),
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
      std::optional<Checkpoint> ck = checkpoints_.load_for_resume([&](const std::string& m) { note(m); });
      if (ck) {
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
        note("no usable checkpoint in " + checkpoints_.dir() + "; starting from the beginning");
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
    checkpoints_.drain();
    // After the last phase a failed checkpoint costs nothing: the results are written.
    for (const auto& e : checkpoints_.take_errors()) note(e);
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
      checkpoints_.drain();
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

  static void show(const std::string& line) {
    std::fprintf(stderr, "%s", line.c_str());
    std::fflush(stderr);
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
      checkpoints_.drain();  // the writer is the only thread on HDF5 while it runs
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
        show(live_progress_line(progress_figures(ph, ctx, start_step)));
        last_progress = Clock::now();
      } else if (!o_.progress_line && o_.progress_every_seconds > 0 && root_ &&
                 std::chrono::duration<double>(Clock::now() - last_progress).count() >= o_.progress_every_seconds) {
        show(plain_progress_line(progress_figures(ph, ctx, start_step)));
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
    PhaseOutcome outcome;
    outcome.steps = steps;
    outcome.time = static_cast<double>(steps) * c_.timestep;
    outcome.wall_seconds = wall_seconds() - wall_at_start;
    outcome.particle_steps = particle_steps_phase_;
    outcome.particles = particles_now_;
    outcome.max_overlap = std::max(phase_overlap, sim_.max_overlap());
    outcome.energy = sim_.energy_balance();
    outcome.extra = result.extra;
    summary_phases_.push_back(finished_phase_entry(entry, outcome));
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
    checkpoints_.submit(std::move(c));
  }

  // A run that stops: pending checkpoints (earlier, sound states) land first, then the
  // summary records the status and why, with what a resume continues from. collective:
  // false where this rank may be failing alone (out of memory). Returns the reason.
  std::string record_stop(const char* status, const std::string& what, bool collective = true) {
    checkpoints_.drain();
    const std::string why = what + "; " + checkpoints_.resume_point(resumed_from_);
    status_ = status;
    notes_.push_back(why);
    write_summary_even_when_full(collective);
    return why;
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
      line["balance_rebuilds"] = sim_.balance_rebuilds();
    }
    log_.write(line);
  }

  // What this rank knows of the phase's progress (under MPI the phase's own figures
  // would need the other ranks, so they are left out).
  ProgressFigures progress_figures(const Phase& ph, const PhaseContext& ctx, int64_t start_step) const {
    ProgressFigures f;
    f.phase_index = phase_index_;
    f.phases = c_.phases.size();
    f.label = ph.label();
    f.step = sim_.step_count();
    f.time = sim_.time();
    f.phase_steps = static_cast<double>(sim_.step_count() - start_step);
    f.run_wall = wall_seconds();
    f.phase_wall = f.run_wall - phase_wall_start();
    f.timestep = c_.timestep;
    if (!sim_.parallel()) {
      f.phase_progress = ph.progress(ctx);
      f.left = ph.time_left(ctx);
    }
    return f;
  }

  double phase_wall_start() const {
    return current_entry_.is_object() && current_entry_.contains("wall_at_start")
               ? current_entry_["wall_at_start"].get<double>()
               : 0.0;
  }

  // Collective under MPI (every rank calls it at the same points); rank 0 writes.
  void write_summary_even_when_full(bool collective) {
    const json over_ranks =
        collective && sim_.parallel() ? stage_seconds_over_ranks(*o_.domain, sim_.stage_seconds()) : json();
    // Not through on_root: the run is stopping with this error already, whatever the disk says.
    if (root_)
      write_small_file_even_when_full((fs::path(o_.out_dir) / "summary.json").string(), summary_now(false, over_ranks));
  }

  void write_summary(bool final) {
    const json over_ranks = sim_.parallel() ? stage_seconds_over_ranks(*o_.domain, sim_.stage_seconds()) : json();
    on_root([&] { write_summary_file(final, over_ranks); });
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
    if (f.ranks > 1) f.mpi_exchange = o_.domain->shares_memory() ? "shared" : "messages";
    f.threads = o_.threads;
    f.state_bytes = sim_.state_bytes();
    f.neighbor_rebuilds = sim_.neighbor_rebuilds();
    f.balance_rebuilds = sim_.balance_rebuilds();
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
  RunCheckpoints checkpoints_;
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
