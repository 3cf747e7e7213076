#pragma once
// The measurements of SPEC.md section 5 on stored snapshots, as report.json (the keys
// of INTERFACE.md) plus plots. Several snapshots of one case are pooled: profiles and
// distributions are averages over them, as the study averages over runs.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

#include "core/snapshot.hpp"

namespace granpack::analysis {

using json = nlohmann::ordered_json;

struct Options {
  double bottom_exclusion = 25.0;  // d above the base left out of the fits
  double slab = 1.0;               // thickness of the horizontal slabs, d
  double shell = 0.1;              // width of the radial shells, d
  double surface_margin = 5.0;     // d kept away from the base and the free surface for bulk values
  double core_margin = 5.0;        // d from the side wall for the core
  bool plots = true;
};

// Throws InputError when the snapshots cannot be analyzed together (no container,
// different radii).
json analyze(const std::vector<Snapshot>& snapshots, const Options& options = {});

// Writes DIR/report.json and, when options asked for them and gnuplot is present, PNGs.
void write_report(const json& report, const std::vector<Snapshot>& snapshots, const std::string& dir,
                  bool plots = true);

// Pieces, exposed for tests.
struct StressProfile {
  std::vector<double> z, sigma;
};
StressProfile stress_profile(const std::vector<Snapshot>& s, double slab, double base);
double packing_fraction_between(const Snapshot& s, double z1, double z2);

}  // namespace granpack::analysis
