#pragma once
// The measurements of SPEC.md section 5 on stored snapshots, as report.json (the keys
// of INTERFACE.md) plus plots. Several snapshots of one case are pooled: profiles and
// distributions are averages over them, as the study averages over runs. Each
// measurement is a function of the snapshots returning plain numbers; analyze()
// assembles them into the report (definitions in docs/FORMATS.md).
#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "core/snapshot.hpp"

namespace granpack::analysis {

using json = nlohmann::ordered_json;

struct Options {
  // d above the base left out of the fits; unset: chosen from the profile, where the
  // base's stress uptick ends (base_region_height).
  std::optional<double> bottom_exclusion;
  double slab = 1.0;            // thickness of the horizontal slabs, d
  double shell = 0.1;           // width of the radial shells, d
  double surface_margin = 5.0;  // d kept away from the base and the free surface for bulk values
  double core_margin = 5.0;     // d from the side wall for the core (R < 10 d: R/2)
  double loose_surface = 2.0;   // d below the top left out of the hydrostatic region (loose layer)
  bool plots = true;
};

// Throws InputError when the snapshots cannot be analyzed together (no container,
// different radii, non-finite positions, non-positive diameters, different campaigns).
json analyze(const std::vector<Snapshot>& snapshots, const Options& options = {});

// Writes DIR/report.json and, when options asked for them and gnuplot is present, PNGs.
void write_report(const json& report, const std::vector<Snapshot>& snapshots, const std::string& dir,
                  bool plots = true);

// Pieces, exposed for tests.
struct StressProfile {
  std::vector<double> z, sigma;
};
StressProfile stress_profile(const std::vector<Snapshot>& s, double slab, double base);

// Volume fraction of the mobile particles between z1 and z2 over the whole cross-section.
double packing_fraction_between(const Snapshot& s, double z1, double z2);
// The same inside the coaxial cylinder of the given radius (exact sphere-cylinder volumes).
double packing_fraction_in_cylinder(const Snapshot& s, double radius, double z1, double z2);

// Decay of the wall's layering towards the core value phi_core, from a radial profile
// phi(r) in thin shells. The deviation |phi - phi_core| is enveloped by its maximum in
// each 1 d window of distance from the wall (one per layer, so shell noise between the
// peaks does not count); the windows from the wall whose maximum stands above twice the
// noise (the RMS deviation of the core shells, r in [1 d, core_radius]) are fitted by
// log-linear least squares: length = -1/slope. extent: the distance from the wall where
// the envelope first falls to twice the noise.
struct LayeringDecay {
  std::optional<double> length, length_error;
  double extent = 0.0;
  double noise = 0.0;
  size_t windows = 0;  // fitted
  std::string reason;  // why there is no length
};
LayeringDecay layering_decay(const std::vector<double>& r, const std::vector<double>& phi, double phi_core, double R,
                             double core_radius);

// Height above the base where the base's stress uptick ends: a modified Janssen fit of
// the profile above a first guess (min(25 d, a quarter of the pack)) predicts the stress
// below it; the base region reaches up to the first slab whose excess over that
// prediction is no more than max(3 RMS residuals, 3 % of the saturated stress); repeated
// while the region grows past the guess. At least 1 d.
double base_region_height(const StressProfile& sp, double base, double height, double rho_g);

}  // namespace granpack::analysis
