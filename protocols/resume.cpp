#include "protocols/resume.hpp"

#include <stdexcept>

#include "protocols/phase.hpp"

namespace granpack {

std::string RunnerState::dump() const {
  return json{{"phases", phases},
              {"wall_seconds", wall_seconds},
              {"particle_steps", particle_steps},
              {"relax_timed_out", relax_timed_out},
              {"current", current}}
      .dump();
}

RunnerState RunnerState::parse(const std::string& text) {
  const json j = json::parse(text);  // throws when damaged
  auto need = [](const json& o, const char* key, bool (json::*is)() const noexcept) -> const json& {
    if (!o.is_object() || !o.contains(key) || !(o[key].*is)())
      throw std::runtime_error(std::string("its runner state lacks a valid `") + key + "`");
    return o[key];
  };
  RunnerState s;
  s.phases = need(j, "phases", &json::is_array);
  s.wall_seconds = need(j, "wall_seconds", &json::is_number).get<double>();
  s.particle_steps = need(j, "particle_steps", &json::is_number).get<double>();
  s.relax_timed_out = need(j, "relax_timed_out", &json::is_boolean).get<bool>();
  if (!j.contains("current")) throw std::runtime_error("its runner state lacks `current`");
  s.current = j["current"];
  if (!s.current.is_null())
    for (const char* key : {"start_step", "wall_at_start", "max_overlap", "particle_steps"})
      need(s.current, key, &json::is_number);
  return s;
}

void check_resumable(const Checkpoint& c, const CampaignConfig& campaign) {
  const auto& m = c.meta;
  if (m.phase_index < 0 || static_cast<size_t>(m.phase_index) >= campaign.phases.size())
    throw std::runtime_error("its phase index " + std::to_string(m.phase_index) + " is not one of the campaign's " +
                             std::to_string(campaign.phases.size()) + " phases");
  (void)RunnerState::parse(m.runner_state);
  // The phase checks its own progress; the one resumed from restores it.
  campaign.phases[static_cast<size_t>(m.phase_index)]->check_progress(json::parse(m.phase_progress));
}

void share_checkpoint(Checkpoint& ck, const Domain& domain) {
  const bool root = domain.rank() == 0;
  auto& m = ck.meta;
  auto& st = ck.state;
  std::string scalars;
  if (root)
    scalars = json{{"step", st.step},
                   {"drag", st.drag},
                   {"max_overlap", st.max_overlap},
                   {"set_up", st.set_up},
                   {"kinetic_start", st.energy.kinetic_start},
                   {"elastic_start", st.energy.elastic_start},
                   {"started", st.energy.started},
                   {"frozen", st.particles.has_frozen()},
                   {"phase_index", m.phase_index}}
                  .dump(-1, ' ', false, json::error_handler_t::strict);
  for (std::string* t : {&scalars, &m.phase_progress, &m.runner_state, &m.campaign}) domain.broadcast(*t);
  if (root) return;
  const json j = json::parse(scalars);
  st.step = j["step"];
  st.drag = j["drag"];
  st.max_overlap = j["max_overlap"];
  st.set_up = j["set_up"];
  st.energy.kinetic_start = j["kinetic_start"];
  st.energy.elastic_start = j["elastic_start"];
  st.energy.started = j["started"];
  if (j["frozen"].get<bool>()) st.particles.enable_frozen();
  m.step = st.step;
  m.phase_index = j["phase_index"];
}

}  // namespace granpack
