// discharge: opens the container's outlet, removes the particles that fall through it
// and records the mass flow rate over time in discharge.csv (INTERFACE.md); the summary
// gets the steady rate fitted over the middle of the discharge.
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/fsync.hpp"
#include "protocols/discharge.hpp"
#include "protocols/phases.hpp"

namespace granpack {

SteadyRate fit_steady_rate(const std::vector<DischargeSample>& samples, double start_mass, double from_left,
                           double to_left) {
  // Least squares of the mass discharged against time over the samples with a mass left
  // in [to_left, from_left] of the start: the flow has started and the pile still stands
  // well above the outlet (Beverloo's regime, independent of the fill height).
  std::vector<std::pair<double, double>> xy;
  for (const auto& s : samples) {
    const double left = s.mass_left / start_mass;
    if (left <= from_left && left >= to_left) xy.emplace_back(s.time, start_mass - s.mass_left);
  }
  SteadyRate r;
  r.points = static_cast<int64_t>(xy.size());
  if (xy.size() < 3) return r;
  double mx = 0, my = 0;
  for (const auto& [x, y] : xy) mx += x, my += y;
  const auto n = static_cast<double>(xy.size());
  mx /= n, my /= n;
  double sxx = 0, sxy = 0;
  for (const auto& [x, y] : xy) sxx += (x - mx) * (x - mx), sxy += (x - mx) * (y - my);
  if (sxx <= 0) return r;
  r.rate = sxy / sxx;
  double ss = 0;
  for (const auto& [x, y] : xy) {
    const double e = y - (my + r.rate * (x - mx));
    ss += e * e;
  }
  r.error = std::sqrt(ss / (n - 2.0) / sxx);
  r.from_time = xy.front().first;
  r.to_time = xy.back().first;
  return r;
}

namespace {

class DischargePhase : public Phase {
 public:
  struct Params {
    double time = 0.0;
    double sample_interval = 1.0;
    double remove_below = -1.0;  // centres below this have passed the outlet for good
    double particle_mass = 1.0;
  };
  explicit DischargePhase(Params p) : p_(p) {}

  std::string type() const override { return "discharge"; }
  bool opens_outlet() const override { return true; }

  void begin(PhaseContext& ctx) override {
    start_step_ = ctx.sim.step_count();
    samples_.clear();
    start_mass_ = left_mass(ctx);
    samples_.push_back({0.0, ctx.sim.global_particle_count(), start_mass_, 0.0});
  }

  // Removal is checked every few steps (a sphere below the cut falls free; the lag does
  // not bias a rate over many samples), and a sample is taken each interval.
  void before_step(PhaseContext& ctx) override {
    const int64_t s = ctx.sim.step_count() - start_step_;
    if (s % kRemoveEvery == 0) ctx.sim.remove_particles_below(p_.remove_below);
    const int64_t every = sample_steps(ctx);
    if (s > 0 && s % every == 0) {
      const double mass = left_mass(ctx);
      const double t = static_cast<double>(s) * ctx.sim.config().dt;
      const double interval = t - samples_.back().time;
      samples_.push_back({t, ctx.sim.global_particle_count(), mass, (samples_.back().mass_left - mass) / interval});
    }
  }

  bool done(PhaseContext& ctx) override {
    const double elapsed = static_cast<double>(ctx.sim.step_count() - start_step_) * ctx.sim.config().dt;
    return elapsed >= p_.time - 1e-12 || samples_.back().particles == 0;
  }

  void end(PhaseContext& ctx, PhaseResult& r) override {
    const SteadyRate fit = fit_steady_rate(samples_, start_mass_, 0.98, 0.3);
    r.extra["discharged_mass"] = start_mass_ - samples_.back().mass_left;
    r.extra["particles_left"] = samples_.back().particles;
    r.extra["outlet_diameter"] = ctx.sim.config().container->outlet_diameter;
    r.extra["mass_flow_rate"] = fit.points >= 3 ? json(fit.rate) : json(nullptr);
    r.extra["mass_flow_rate_error"] = fit.points >= 3 ? json(fit.error) : json(nullptr);
    r.extra["rate_fit_window"] = {fit.from_time, fit.to_time};
    r.extra["csv"] = "discharge.csv";
    auto write = [&] { write_file_atomically((std::filesystem::path(ctx.out_dir) / "discharge.csv").string(), csv()); };
    if (ctx.sim.domain())
      ctx.sim.domain()->on_root(write);
    else
      write();
  }

  std::string csv() const {
    std::ostringstream s;
    s.precision(10);
    s << "time,particles,mass_flow_rate\n";
    for (const auto& x : samples_) s << x.time << "," << x.particles << "," << x.rate << "\n";
    return s.str();
  }

  std::string progress(const PhaseContext& ctx) const override {
    return "left " + std::to_string(samples_.empty() ? ctx.sim.global_particle_count() : samples_.back().particles);
  }
  std::optional<TimeLeft> time_left(const PhaseContext& ctx) const override {
    const double elapsed = static_cast<double>(ctx.sim.step_count() - start_step_) * ctx.sim.config().dt;
    return TimeLeft{std::max(0.0, p_.time - elapsed), false};
  }
  json save() const override {
    json rows = json::array();
    for (const auto& x : samples_) rows.push_back({x.time, x.particles, x.mass_left, x.rate});
    return {{"start_step", start_step_}, {"start_mass", start_mass_}, {"samples", rows}};
  }
  void restore(const json& j) override {
    start_step_ = j.at("start_step");
    start_mass_ = j.at("start_mass");
    samples_.clear();
    for (const auto& x : j.at("samples")) samples_.push_back({x.at(0), x.at(1), x.at(2), x.at(3)});
    if (samples_.empty()) throw std::invalid_argument("a discharge's progress without samples");
  }

 private:
  static constexpr int64_t kRemoveEvery = 100;
  int64_t sample_steps(const PhaseContext& ctx) const {
    return std::max<int64_t>(1, std::llround(p_.sample_interval / ctx.sim.config().dt));
  }
  double left_mass(const PhaseContext& ctx) const {
    return static_cast<double>(ctx.sim.global_particle_count()) * p_.particle_mass;
  }

  Params p_;
  int64_t start_step_ = 0;
  double start_mass_ = 0.0;
  std::vector<DischargeSample> samples_;
};

}  // namespace

std::shared_ptr<Phase> make_discharge_phase(ObjectReader& in, const CampaignConfig& c) {
  if (!c.container || c.container->outlet_diameter <= 0.0)
    in.fail_here("a discharge needs a container with an outlet (container.outlet_diameter > 0)");
  if (c.gravity <= 0.0) in.fail_here("a discharge needs gravity > 0");
  DischargePhase::Params p;
  p.time = read_duration(in, "time", std::nullopt, c);
  p.sample_interval =
      in.number("sample_interval", 1.0, "a time in tau of at least 100 time steps, at most the phase's time",
                [&](double v) { return v >= 100.0 * c.timestep && v <= p.time; });
  p.remove_below = -c.diameter;
  p.particle_mass = c.particle_mass();
  in.finish({"type"});
  return std::make_shared<DischargePhase>(p);
}

}  // namespace granpack
