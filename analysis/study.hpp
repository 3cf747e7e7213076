#pragma once
// A study across cases: per group of cases that differ only in their seed, the seed
// mean and standard deviation of the study's quantities (phi_core, n_c, height, the fit
// parameters with kappa, the saturation depth over R, the fraction of Coulomb contacts),
// and the figures that compare the groups. Works on report.json documents only.
#include <nlohmann/json.hpp>

#include <string>
#include <vector>

namespace granpack::analysis {

using json = nlohmann::ordered_json;

struct CaseResult {
  std::string name, group;
  json axis_values;  // key path -> value
  json report;       // the case's report.json
  double wall_seconds = 0.0;
};

// The quantities summarized, as (column name, JSON pointer into report.json).
const std::vector<std::pair<std::string, std::string>>& study_quantities();

// {"groups": [{"group", "axes" (without seed), "seeds", "cases", "<quantity>": {"mean", "std", "n"}}]}
// Values that are null in a report (an untrusted fit) are left out of that quantity's
// statistics; n says how many seeds it has. std is the sample deviation (n - 1).
json summarize_study(const std::vector<CaseResult>& cases, const std::vector<std::string>& axes);

// DIR/summary.json, DIR/summary.csv and, with plots and gnuplot, DIR/figures/*.png.
void write_study_summary(const json& summary, const std::vector<CaseResult>& cases, const std::string& dir, bool plots);

}  // namespace granpack::analysis
