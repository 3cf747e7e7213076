#pragma once
// Drives a campaign's phases by hand in a test, without the runner.
#include <filesystem>
#include <string>

#include "core/simulation.hpp"
#include "protocols/campaign.hpp"
#include "protocols/phase.hpp"

namespace granpack::test {

inline CampaignConfig campaign_from(const std::string& text, const std::string& file = "test.json") {
  return parse_campaign(json::parse(text), file);
}

// Tests step on every thread they are given, whatever the scene's size.
inline SceneConfig all_threads(SceneConfig s) {
  s.threads_from_particles = 0;
  return s;
}

struct Driver {
  CampaignConfig campaign;
  Simulation sim;
  std::vector<std::string> notes;
  PhaseContext ctx;

  explicit Driver(CampaignConfig c)
      : campaign(std::move(c)),
        sim(all_threads(campaign.scene()), ParticleStore{}),
        ctx{sim, campaign, (std::filesystem::temp_directory_path() / "granpack-protocol-tests").string(),
            [this](const std::string& m) { notes.push_back(m); },
            [this](ParticleStore p) { sim.replace_particles(std::move(p)); }} {}

  // Runs phase k to its end (at most max_steps steps); returns the steps taken.
  int64_t run_phase(size_t k, int64_t max_steps = 100000000, const std::function<void()>& each_step = nullptr) {
    Phase& ph = *campaign.phases[k];
    sim.set_drag(ph.drag());
    if (ph.opens_outlet()) sim.set_outlet_open(true);
    ph.begin(ctx);
    int64_t steps = 0;
    for (; steps < max_steps; ++steps) {
      ph.before_step(ctx);
      if (ph.done(ctx)) break;
      sim.step();
      if (each_step) each_step();
    }
    PhaseResult r;
    ph.end(ctx, r);
    last_result = r;
    return steps;
  }
  PhaseResult last_result;
};

}  // namespace granpack::test
