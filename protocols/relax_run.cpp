// relax (integrate to rest, with a time limit) and run (plain integration).
#include <cmath>
#include <sstream>

#include "protocols/phases.hpp"

namespace granpack {

namespace {

class RelaxPhase : public PhaseWithProgress<StartStep> {
 public:
  RelaxPhase(double threshold, double max_time, double drag, int64_t check_every)
      : threshold_(threshold), max_time_(max_time), drag_(drag), check_every_(check_every) {}
  std::string type() const override { return "relax"; }
  double drag() const override { return drag_; }
  // Checked every step, the kinetic energy is summed in the step's second half-kick;
  // checked every N steps (LAMMPS' fix halt N), it is taken on demand at those steps only
  // (the exact sum costs a settled pack's step some 5 %).
  bool reads_kinetic_energy_each_step() const override { return check_every_ == 1; }
  void begin(PhaseContext& ctx) override { state_.start_step = ctx.sim.step_count(); }
  double elapsed(const PhaseContext& ctx) const {
    return static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt;
  }
  bool done(PhaseContext& ctx) override {
    const bool at_limit = elapsed(ctx) >= max_time_ - 1e-12;
    if ((ctx.sim.step_count() - state_.start_step) % check_every_ == 0 || at_limit) {
      last_ke_ = ctx.sim.kinetic_energy_per_particle();
      if (last_ke_ < threshold_) return true;
    }
    if (at_limit) {
      timed_out_ = true;
      return true;
    }
    return false;
  }
  void end(PhaseContext& ctx, PhaseResult& r) override {
    r.extra["ke_per_particle"] = last_ke_;
    r.extra["threshold"] = threshold_;
    r.extra["reached_threshold"] = !timed_out_;
    r.extra["relax_time"] = elapsed(ctx);
    if (timed_out_) {
      r.relax_timed_out = true;
      std::ostringstream msg;
      msg << "relax: time limit " << max_time_ << " tau reached with kinetic energy per particle " << last_ke_
          << " above the threshold " << threshold_;
      ctx.note(msg.str());
    }
  }
  std::string progress(const PhaseContext&) const override {
    std::ostringstream s;
    s << "ke/particle " << last_ke_ << " (target " << threshold_ << ")";
    return s.str();
  }
  // A guess: the kinetic energy's measured decay rate over the last stretch (about one
  // tau) carried down to the threshold, never beyond the time limit; the limit itself
  // while no decay is seen.
  std::optional<TimeLeft> time_left(const PhaseContext& ctx) const override {
    const double t = elapsed(ctx), limit = std::max(0.0, max_time_ - t);
    if (!(last_ke_ > threshold_) || !std::isfinite(sample_ke_) || !(sample_ke_ > last_ke_) || t <= sample_time_)
      return TimeLeft{limit, true};
    const double rate = std::log(sample_ke_ / last_ke_) / (t - sample_time_);
    return TimeLeft{std::min(limit, std::log(last_ke_ / threshold_) / rate), true};
  }
  void before_step(PhaseContext& ctx) override {
    // Two points one to two tau back: the older gives the decay rate up to now.
    const double t = elapsed(ctx);
    if (t - previous_time_ >= 1.0) {
      sample_time_ = previous_time_, sample_ke_ = previous_ke_;
      previous_time_ = t, previous_ke_ = last_ke_;
    }
  }

 private:
  double threshold_, max_time_, drag_;
  int64_t check_every_;  // steps from the phase's start
  double last_ke_ = INFINITY;
  bool timed_out_ = false;
  // Decay-rate samples for the time-left guess (not part of the run's state).
  double sample_time_ = 0.0, sample_ke_ = INFINITY, previous_time_ = 0.0, previous_ke_ = INFINITY;
};

class RunPhase : public PhaseWithProgress<StartStep> {
 public:
  RunPhase(int64_t steps, double drag) : steps_(steps), drag_(drag) {}
  std::string type() const override { return "run"; }
  double drag() const override { return drag_; }
  void begin(PhaseContext& ctx) override { state_.start_step = ctx.sim.step_count(); }
  bool done(PhaseContext& ctx) override { return ctx.sim.step_count() - state_.start_step >= steps_; }
  std::optional<TimeLeft> time_left(const PhaseContext& ctx) const override {
    return TimeLeft{static_cast<double>(steps_ - (ctx.sim.step_count() - state_.start_step)) * ctx.sim.config().dt,
                    false};
  }
  std::string progress(const PhaseContext& ctx) const override {
    return "step " + std::to_string(ctx.sim.step_count() - state_.start_step) + "/" + std::to_string(steps_);
  }

 private:
  int64_t steps_;
  double drag_;
};

}  // namespace

std::shared_ptr<Phase> make_relax_phase(ObjectReader& in, const CampaignConfig& c) {
  const double ke = in.positive("ke_per_particle", 1.0e-8);
  const double max_time = read_duration(in, "max_time", 500.0, c);
  // By default a relax keeps the drag of the phase before it: an S2 pack settles "in the
  // presence of a viscous damping term" until it is quiescent (SPEC.md section 4).
  const double inherited = c.phases.empty() ? 0.0 : c.phases.back()->drag();
  const double drag = read_drag(in, "drag", inherited, c);
  const int64_t check_every = in.integer("check_every_steps", 1, 1);
  in.finish({"type"});
  return std::make_shared<RelaxPhase>(ke, max_time, drag, check_every);
}

std::shared_ptr<Phase> make_run_phase(ObjectReader& in, const CampaignConfig& c) {
  int64_t steps;
  if (in.has("steps") && in.has("time")) in.fail("time", "either \"steps\" or \"time\", not both", "both");
  if (in.has("time")) {
    const double t = read_duration(in, "time", std::nullopt, c);
    steps = std::llround(t / c.timestep);
    in.record("steps", steps);
  } else if (in.has("steps")) {
    steps = in.integer("steps", std::nullopt, 0, kMaxSteps);
  } else {
    in.fail("steps", "\"steps\" (an integer) or \"time\" (in tau)", "neither");
  }
  const double drag = read_drag(in, "drag", 0.0, c);
  in.finish({"type"});
  return std::make_shared<RunPhase>(steps, drag);
}

}  // namespace granpack
