// P1 and P2: pouring from a fixed or a rising insertion region (SPEC.md section 4).
#include <cmath>
#include <sstream>

#include "core/random.hpp"
#include "protocols/insertion.hpp"
#include "protocols/phases.hpp"

namespace granpack {

namespace {

// Where a pour stands: its schedule's groups so far, what they placed, what they owe.
struct PourProgress {
  int64_t start_step = 0, group = 0, inserted = 0, deficit = 0, short_groups = 0, empty_groups = 0;
  bool stalled = false;
  static PourProgress from_json(const json& j) {
    return {saved::count(j, "start_step"), saved::count(j, "group"), saved::count(j, "inserted"),
            saved::count(j, "deficit"),    saved::count(j, "short"), saved::count(j, "empty"),
            saved::flag(j, "stalled")};
  }
  json to_json() const {
    return {{"start_step", start_step}, {"group", group},        {"inserted", inserted}, {"deficit", deficit},
            {"short", short_groups},    {"empty", empty_groups}, {"stalled", stalled}};
  }
};

class PourPhase : public PhaseWithProgress<PourProgress> {
 public:
  struct Params {
    bool rising = false;
    int64_t count = 0;
    double height = 0, fill_fraction = 0.13, thickness = 1.0, interval = std::sqrt(2.0), rise_velocity = 0.15;
    double diameter = 1.0, mass = 1.0, radius = 9.0, gravity = 1.0;
    uint64_t seed = 1;
    size_t phase_index = 0;
  };
  explicit PourPhase(Params p) : p_(p) {
    const double vp = M_PI / 6.0 * p_.diameter * p_.diameter * p_.diameter;
    per_group_ = p_.fill_fraction * M_PI * p_.radius * p_.radius * p_.thickness / vp;
  }

  std::string type() const override { return "pour"; }
  int64_t particles_added() const override { return p_.count; }
  std::string label() const override { return p_.rising ? "pour(rising)" : "pour(fixed)"; }

  void begin(PhaseContext& ctx) override { state_.start_step = ctx.sim.step_count(); }

  // Top of the insertion region at time t since the phase began.
  double region_top(double t) const { return p_.height + (p_.rising ? p_.rise_velocity * t : 0.0); }

  void before_step(PhaseContext& ctx) override {
    if (state_.inserted >= p_.count || state_.stalled) return;
    const double dt = ctx.sim.config().dt;
    const int64_t due = state_.start_step + std::llround(static_cast<double>(state_.group) * p_.interval / dt);
    if (ctx.sim.step_count() < due) return;
    // Group g inserts floor((g+1) M) - floor(g M), so the mean rate is exactly M per interval.
    const auto target = static_cast<int64_t>(std::floor((state_.group + 1) * per_group_)) -
                        static_cast<int64_t>(std::floor(state_.group * per_group_));
    const int64_t want = std::min<int64_t>(target + state_.deficit, p_.count - state_.inserted);
    const double top = region_top(static_cast<double>(ctx.sim.step_count() - state_.start_step) * dt);
    const CylinderRegion region{p_.radius, top - p_.thickness, top};
    const CounterRandom rng(p_.seed, RandomPurpose::pour);
    const uint64_t group_key = (static_cast<uint64_t>(p_.phase_index) << 40) | static_cast<uint64_t>(state_.group);
    auto spots =
        place_random(ctx.sim.particles_between(region.zlo - 2.0 * p_.diameter, region.zhi + 2.0 * p_.diameter), region,
                     static_cast<size_t>(want), p_.diameter, rng, group_key, static_cast<size_t>(100 * want + 100));
    std::vector<ParticleStore::NewParticle> added;
    int64_t next_id = ctx.sim.global_max_id() + 1;
    for (const Vec3& x : spots) {
      const double vz = -std::sqrt(2.0 * p_.gravity * (top - x.z));
      added.push_back({next_id++, x, Vec3{0, 0, vz}, Vec3{}, p_.diameter, p_.mass, false});
    }
    ctx.sim.insert(added);
    const auto placed = static_cast<int64_t>(spots.size());
    state_.inserted += placed;
    if (placed < want) {
      ++state_.short_groups;
      std::ostringstream msg;
      msg << "pour: group " << state_.group << " placed " << placed << " of " << want
          << " particles (insertion region crowded); the rest follow in later groups";
      ctx.note(msg.str());
    }
    state_.deficit = want - placed;
    state_.empty_groups = placed == 0 ? state_.empty_groups + 1 : 0;
    if (state_.empty_groups >= 10) {
      state_.stalled = true;
      ctx.note("pour: 10 groups in a row placed nothing; the pour stops with " + std::to_string(state_.inserted) +
               " of " + std::to_string(p_.count) + " particles");
    }
    ++state_.group;
  }

  bool done(PhaseContext&) override { return state_.inserted >= p_.count || state_.stalled; }

  void end(PhaseContext& ctx, PhaseResult& r) override {
    r.extra["inserted"] = state_.inserted;
    r.extra["requested"] = p_.count;
    r.extra["groups"] = state_.group;
    r.extra["groups_short"] = state_.short_groups;
    r.extra["particles_per_group"] = per_group_;
    r.extra["final_region_top"] =
        region_top(static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt);
  }

  std::string progress(const PhaseContext&) const override {
    return "inserted " + std::to_string(state_.inserted) + "/" + std::to_string(p_.count);
  }
  // The groups still to come, one interval each: the schedule, known (a crowded region
  // that places fewer adds groups, hence the time is a guess once that has happened).
  // The phase ends with the group that completes the count.
  std::optional<TimeLeft> time_left(const PhaseContext& ctx) const override {
    if (state_.inserted >= p_.count || state_.stalled) return TimeLeft{0.0, false};
    const double groups = std::ceil(static_cast<double>(p_.count - state_.inserted) / per_group_);
    const double elapsed = static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt;
    const double last = (static_cast<double>(state_.group) + groups - 1.0) * p_.interval;
    return TimeLeft{std::max(0.0, last - elapsed), state_.short_groups > 0};
  }

 private:
  Params p_;
  double per_group_ = 0;
};

}  // namespace

std::shared_ptr<Phase> make_pour_phase(ObjectReader& in, const CampaignConfig& c) {
  PourPhase::Params p;
  if (!c.container) in.fail_here("a pour needs a container (the campaign has no \"container\")");
  p.rising = in.choice("mode", std::nullopt, {"fixed", "rising"}) == "rising";
  p.count = read_count(in, "count");
  p.height = in.number("height", std::nullopt, "a number in (0, 1e6]", [](double v) { return v > 0.0 && v <= 1e6; });
  p.fill_fraction = in.number("fill_fraction", 0.13, "a number in (0, 0.64) (random close packing is 0.64)",
                              [](double v) { return v > 0.0 && v < 0.64; });
  p.thickness =
      in.number("thickness", 1.0, "a number >= the particle diameter", [&](double v) { return v >= c.diameter; });
  p.interval = in.number("interval", std::sqrt(2.0), "a time in tau of at least one time step and at most 1e6",
                         [&](double v) { return v >= c.timestep && v <= 1e6; });
  p.rise_velocity = in.number("rise_velocity", 0.15, "a number in [0, 1000] (d/tau)",
                              [](double v) { return v >= 0.0 && v <= 1000.0; });
  if (!p.rising && in.has("rise_velocity"))
    in.fail("rise_velocity", "no rise_velocity for mode \"fixed\" (it applies to mode \"rising\")", "a value");
  if (!p.rising) in.forget("rise_velocity");
  p.diameter = c.diameter;
  p.mass = c.particle_mass();
  p.radius = c.container->radius - c.diameter;
  p.gravity = c.gravity;
  p.seed = c.seed;
  p.phase_index = c.phases.size();
  if (c.gravity <= 0.0) in.fail_here("a pour needs gravity > 0");
  const double base = c.container->floor();
  const double pile = c.container->pile_top(p.count, c.diameter, 0.6);
  if (p.height - p.thickness < base + c.diameter)
    in.fail("height",
            std::string("an insertion region above the ") + (c.container->hopper ? "cone" : "base") + " (height > " +
                std::to_string(base + c.diameter + p.thickness) + ")",
            describe(in.raw("height")));
  if (!p.rising && p.height - p.thickness < pile) {
    std::ostringstream e;
    e << "a height above the pile's expected final height (" << pile << " d for " << p.count
      << " particles at phi = 0.6, plus the region thickness " << p.thickness << ")";
    in.fail("height", e.str(), describe(in.raw("height")));
  }
  in.finish({"type"});
  return std::make_shared<PourPhase>(p);
}

}  // namespace granpack
