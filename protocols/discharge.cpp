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

// Where a discharge stands: the step it began at, the mass then, the samples so far (at
// least the first, taken when it began).
struct DischargeProgress {
  int64_t start_step = 0;
  double start_mass = 0.0;
  std::vector<DischargeSample> samples;
  static DischargeProgress from_json(const json& j) {
    DischargeProgress d{saved::count(j, "start_step"), saved::number(j, "start_mass"), {}};
    const json& rows = saved::at(j, "samples");
    if (!rows.is_array() || rows.empty()) throw std::invalid_argument("a discharge's progress without samples");
    for (const json& x : rows) {
      if (!x.is_array() || x.size() != 4 || !x[1].is_number_integer())
        throw std::invalid_argument("phase progress: a discharge sample is not [time, particles, mass, rate]");
      const json row{{"t", x[0]}, {"n", x[1]}, {"m", x[2]}, {"w", x[3]}};
      d.samples.push_back(
          {saved::number(row, "t"), saved::count(row, "n"), saved::number(row, "m"), saved::number(row, "w")});
    }
    return d;
  }
  json to_json() const {
    json rows = json::array();
    for (const auto& x : samples) rows.push_back({x.time, x.particles, x.mass_left, x.rate});
    return {{"start_step", start_step}, {"start_mass", start_mass}, {"samples", rows}};
  }
};

class DischargePhase : public PhaseWithProgress<DischargeProgress> {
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
    state_.start_step = ctx.sim.step_count();
    state_.samples.clear();
    state_.start_mass = left_mass(ctx);
    state_.samples.push_back({0.0, ctx.sim.global_particle_count(), state_.start_mass, 0.0});
  }

  // Removal is checked every few steps (a sphere below the cut falls free; the lag does
  // not bias a rate over many samples), and a sample is taken each interval.
  void before_step(PhaseContext& ctx) override {
    const int64_t s = ctx.sim.step_count() - state_.start_step;
    if (s % kRemoveEvery == 0) ctx.sim.remove_particles_below(p_.remove_below);
    const int64_t every = sample_steps(ctx);
    if (s > 0 && s % every == 0) {
      const double mass = left_mass(ctx);
      const double t = static_cast<double>(s) * ctx.sim.config().dt;
      const double interval = t - state_.samples.back().time;
      state_.samples.push_back(
          {t, ctx.sim.global_particle_count(), mass, (state_.samples.back().mass_left - mass) / interval});
    }
  }

  bool done(PhaseContext& ctx) override {
    const double elapsed = static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt;
    return elapsed >= p_.time - 1e-12 || state_.samples.back().particles == 0;
  }

  void end(PhaseContext& ctx, PhaseResult& r) override {
    const SteadyRate fit = fit_steady_rate(state_.samples, state_.start_mass, 0.98, 0.3);
    r.extra["discharged_mass"] = state_.start_mass - state_.samples.back().mass_left;
    r.extra["particles_left"] = state_.samples.back().particles;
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
    for (const auto& x : state_.samples) s << x.time << "," << x.particles << "," << x.rate << "\n";
    return s.str();
  }

  std::string progress(const PhaseContext& ctx) const override {
    return "left " +
           std::to_string(state_.samples.empty() ? ctx.sim.global_particle_count() : state_.samples.back().particles);
  }
  std::optional<TimeLeft> time_left(const PhaseContext& ctx) const override {
    const double elapsed = static_cast<double>(ctx.sim.step_count() - state_.start_step) * ctx.sim.config().dt;
    return TimeLeft{std::max(0.0, p_.time - elapsed), false};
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
