#include "protocols/run_summary.hpp"

#include <algorithm>
#include <map>

#include "granpack/version.hpp"

namespace granpack {

std::string summary_text(const RunFigures& f) {
  double total_steps = 0, max_overlap = 0;
  for (const auto& p : f.phases) {
    total_steps += p["steps"].get<double>();
    max_overlap = std::max(max_overlap, p["max_overlap"].get<double>());
  }
  json stage_seconds = json::object();
  for (const auto& [name, sec] : f.stage_seconds) stage_seconds[name] = sec;
  json s = {{"campaign", f.campaign},
            {"version", kVersionString},
            {"status", f.status},
            {"phases", f.phases},
            {"totals",
             {{"steps", total_steps},
              {"time", f.time},
              {"wall_seconds", f.wall_seconds},
              {"particles", f.particles},
              {"ranks", f.ranks},
              {"particle_steps_per_second", f.wall_seconds > 0 ? f.particle_steps / f.wall_seconds : 0.0},
              {"max_overlap_over_d", max_overlap},
              {"state_bytes", f.state_bytes},
              {"neighbor_rebuilds", f.neighbor_rebuilds},
              {"peak_rss_bytes", f.peak_rss_bytes},
              {"stages", f.stages},
              {"stage_seconds", stage_seconds},
              {"threads", f.threads}}},
            {"notes", f.notes}};
  if (!f.stage_seconds_over_ranks.is_null()) s["totals"]["stage_seconds_over_ranks"] = f.stage_seconds_over_ranks;
  if (!f.mpi_exchange.empty()) s["totals"]["mpi_exchange"] = f.mpi_exchange;
  if (f.ranks > 1) s["totals"]["balance_rebuilds"] = f.balance_rebuilds;
  return s.dump(2) + "\n";
}

json finished_phase_entry(json entry, const PhaseOutcome& o) {
  entry.erase("wall_at_start");
  entry.erase("start_step");
  entry["steps"] = o.steps;
  entry["time"] = o.time;
  entry["wall_seconds"] = o.wall_seconds;
  entry["particle_steps"] = o.particle_steps;
  entry["particle_steps_per_second"] = o.wall_seconds > 0 ? o.particle_steps / o.wall_seconds : 0.0;
  entry["particles"] = o.particles;
  entry["max_overlap"] = o.max_overlap;
  const EnergyBalance& e = o.energy;
  entry["energy"] = {{"kinetic", e.kinetic},
                     {"elastic", e.elastic},
                     {"dissipated_contacts", e.dissipated_contacts},
                     {"dissipated_drag", e.dissipated_drag},
                     {"gravity_work", e.gravity_work},
                     {"inserted_kinetic", e.inserted_kinetic},
                     {"initial", e.initial},
                     {"removed", e.removed},
                     {"residual", e.residual}};
  entry["errors"] = {{"max_overlap_over_d", o.max_overlap}, {"energy_balance_residual", e.relative_residual}};
  if (o.extra.contains("force_balance"))
    entry["errors"]["force_balance_residual"] = o.extra["force_balance"]["residual"];
  for (auto it = o.extra.begin(); it != o.extra.end(); ++it) entry[it.key()] = it.value();
  return entry;
}

json stage_seconds_over_ranks(const Domain& d, const std::vector<std::pair<std::string, double>>& mine) {
  std::string names;
  for (const auto& [name, sec] : mine) names += name + "\n";
  d.broadcast(names);
  std::vector<std::string> list;
  for (size_t a = 0, b; (b = names.find('\n', a)) != std::string::npos; a = b + 1)
    list.push_back(names.substr(a, b - a));
  const std::map<std::string, double> seconds(mine.begin(), mine.end());
  const int n = static_cast<int>(list.size());
  std::vector<double> hi(n, 0.0), neg_lo(n, 0.0), total(n, 0.0);
  for (int k = 0; k < n; ++k) {
    const auto it = seconds.find(list[k]);
    const double v = it == seconds.end() ? 0.0 : it->second;
    hi[k] = v, neg_lo[k] = -v, total[k] = v;
  }
  d.max(hi.data(), n);
  d.max(neg_lo.data(), n);
  d.sum(total.data(), n);
  json j = json::object();
  for (int k = 0; k < n; ++k) j[list[k]] = {{"min", -neg_lo[k]}, {"mean", total[k] / d.size()}, {"max", hi[k]}};
  return j;
}

}  // namespace granpack
