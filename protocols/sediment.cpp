// S1 and S2: sedimentation of a random dilute cloud, without or with Stokes drag.
#include <cmath>
#include <sstream>

#include "core/random.hpp"
#include "protocols/insertion.hpp"
#include "protocols/phases.hpp"

namespace granpack {

namespace {

// Where a sedimentation stands: the step it began at and the particles it placed.
struct SedimentProgress {
  int64_t start_step = 0, placed = 0;
  static SedimentProgress from_json(const json& j) {
    return {saved::count(j, "start_step"), saved::count(j, "placed")};
  }
  json to_json() const { return {{"start_step", start_step}, {"placed", placed}}; }
};

class SedimentPhase : public PhaseWithProgress<SedimentProgress> {
 public:
  struct Params {
    int64_t count = 0;
    double fill_fraction = 0.13, bottom = 10.0, drag = 0.0, spread = 10.0, time = 0.0;
    double diameter = 1.0, mass = 1.0, radius = 9.0;
    uint64_t seed = 1;
    size_t phase_index = 0;
  };
  explicit SedimentPhase(Params p) : p_(p) {}

  std::string type() const override { return "sediment"; }
  int64_t particles_added() const override { return p_.count; }
  std::string label() const override { return p_.drag > 0.0 ? "sediment(S2)" : "sediment(S1)"; }
  double drag() const override { return p_.drag; }

  // Height of the cloud's region: the volume that holds count particles at fill_fraction.
  double cloud_top() const {
    return p_.bottom + expected_pack_height(p_.count, p_.diameter, p_.radius, p_.fill_fraction);
  }

  void begin(PhaseContext& ctx) override {
    state_.start_step = ctx.sim.step_count();
    const CylinderRegion region{p_.radius, p_.bottom, cloud_top()};
    const CounterRandom place_rng(p_.seed, RandomPurpose::sediment);
    const CounterRandom vel_rng(p_.seed, RandomPurpose::velocity);
    auto spots = place_random(ctx.sim.particles_between(region.zlo - 2.0 * p_.diameter, region.zhi + 2.0 * p_.diameter),
                              region, static_cast<size_t>(p_.count), p_.diameter, place_rng, p_.phase_index,
                              static_cast<size_t>(50 * p_.count + 1000));
    std::vector<ParticleStore::NewParticle> added;
    int64_t next_id = ctx.sim.global_max_id() + 1;
    for (size_t k = 0; k < spots.size(); ++k) {
      double u[4];
      vel_rng.uniform4(p_.phase_index, static_cast<uint32_t>(k), 0, u);
      const Vec3 v{p_.spread * (2.0 * u[0] - 1.0), p_.spread * (2.0 * u[1] - 1.0), -p_.spread * u[2]};
      added.push_back({next_id++, spots[k], v, Vec3{}, p_.diameter, p_.mass, false});
    }
    ctx.sim.insert(added);
    state_.placed = static_cast<int64_t>(spots.size());
    if (state_.placed < p_.count)
      ctx.note("sediment: placed " + std::to_string(state_.placed) + " of " + std::to_string(p_.count) +
               " particles (region crowded)");
  }

  bool done(PhaseContext& ctx) override {
    return static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt >= p_.time - 1e-12;
  }

  void end(PhaseContext&, PhaseResult& r) override {
    r.extra["placed"] = state_.placed;
    r.extra["requested"] = p_.count;
    r.extra["cloud_bottom"] = p_.bottom;
    r.extra["cloud_top"] = cloud_top();
  }

  std::string progress(const PhaseContext& ctx) const override {
    std::ostringstream s;
    s << "ke/particle " << ctx.sim.kinetic_energy_per_particle();
    return s.str();
  }
  // The fall time the phase was given: known.
  std::optional<TimeLeft> time_left(const PhaseContext& ctx) const override {
    const double elapsed = static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt;
    return TimeLeft{std::max(0.0, p_.time - elapsed), false};
  }

 private:
  Params p_;
};

}  // namespace

std::shared_ptr<Phase> make_sediment_phase(ObjectReader& in, const CampaignConfig& c) {
  if (!c.container) in.fail_here("a sedimentation needs a container (the campaign has no \"container\")");
  SedimentPhase::Params p;
  p.count = read_count(in, "count");
  p.fill_fraction = in.number("fill_fraction", 0.13, "a number in (0, 0.3] (a dilute cloud)",
                              [](double v) { return v > 0.0 && v <= 0.3; });
  const double base = c.container->floor();
  p.bottom = in.number("bottom", std::max(10.0, base + 10.0),
                       std::string("a number above the ") + (c.container->hopper ? "cone" : "base") + " (> " +
                           std::to_string(base + c.diameter) + ") and <= 1e6",
                       [&](double v) { return v > base + c.diameter && v <= 1e6; });
  p.drag = read_drag(in, "drag", 0.0, c);
  p.spread =
      in.number("velocity_spread", 10.0, "a number in [0, 1e4] (d/tau)", [](double v) { return v >= 0.0 && v <= 1e4; });
  p.diameter = c.diameter;
  p.mass = c.particle_mass();
  p.radius = c.container->radius - c.diameter;
  p.seed = c.seed;
  p.phase_index = c.phases.size();
  // Long enough to fall from the top of the cloud at the slower of free fall and the
  // terminal velocity, plus a margin; a relax phase then brings the pack to rest.
  const double top = p.bottom + expected_pack_height(p.count, p.diameter, p.radius, p.fill_fraction);
  const double vterm = p.drag > 0.0 ? p.mass * c.gravity / p.drag : INFINITY;
  const double fall = std::max(std::sqrt(2.0 * top / std::max(c.gravity, 1e-12)), top / vterm);
  p.time = read_duration(in, "time", std::ceil(fall + 10.0), c);
  in.finish({"type"});
  return std::make_shared<SedimentPhase>(p);
}

}  // namespace granpack
