#include "protocols/phases.hpp"

#include <cmath>

namespace granpack {

const std::vector<std::pair<std::string, PhaseFactory>>& phase_registry() {
  static const std::vector<std::pair<std::string, PhaseFactory>> registry = {
      {"load", make_load_phase},           {"pour", make_pour_phase}, {"sediment", make_sediment_phase},
      {"relax", make_relax_phase},         {"run", make_run_phase},   {"measure", make_measure_phase},
      {"discharge", make_discharge_phase},
  };
  return registry;
}

double expected_pack_height(int64_t n, double d, double R, double phi) {
  const double vp = M_PI / 6.0 * d * d * d;
  return static_cast<double>(n) * vp / (phi * M_PI * R * R);
}

double read_duration(ObjectReader& in, const std::string& key, std::optional<double> fallback,
                     const CampaignConfig& c) {
  return in.number(key, fallback, "a time in tau, > 0 and at most 1e12 time steps",
                   [&](double v) { return v > 0.0 && v / c.timestep <= static_cast<double>(kMaxSteps); });
}

int64_t read_count(ObjectReader& in, const std::string& key) { return in.integer(key, std::nullopt, 1, kMaxParticles); }

double read_drag(ObjectReader& in, const std::string& key, double fallback, const CampaignConfig& c) {
  const double limit = c.particle_mass() / c.timestep;
  return in.number(key, fallback, "a drag b >= 0 with b dt / m < 1 (here b < " + std::to_string(limit) + ")",
                   [&](double v) { return v >= 0.0 && v < limit; });
}

}  // namespace granpack
