#include "protocols/phases.hpp"

#include <cmath>

namespace granpack {

const std::vector<std::pair<std::string, PhaseFactory>>& phase_registry() {
  static const std::vector<std::pair<std::string, PhaseFactory>> registry = {
      {"load", make_load_phase},   {"pour", make_pour_phase},   {"sediment", make_sediment_phase},
      {"relax", make_relax_phase}, {"run", make_run_phase},     {"measure", make_measure_phase},
  };
  return registry;
}

double expected_pack_height(int64_t n, double d, double R, double phi) {
  const double vp = M_PI / 6.0 * d * d * d;
  return static_cast<double>(n) * vp / (phi * M_PI * R * R);
}

}  // namespace granpack
