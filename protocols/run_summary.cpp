#include "protocols/run_summary.hpp"

#include <algorithm>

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
  return s.dump(2) + "\n";
}

}  // namespace granpack
