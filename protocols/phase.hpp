#pragma once
// The narrow contract of a phase: it is started once, may act before each step, says
// when it is done, finishes, and saves and restores its own progress for checkpoints.
// It sees only what the PhaseContext hands it.
#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>

#include "core/simulation.hpp"
#include "protocols/json_reader.hpp"

namespace granpack {

struct CampaignConfig;

struct PhaseContext {
  Simulation& sim;
  const CampaignConfig& campaign;
  std::string out_dir;
  std::function<void(const std::string&)> note;  // a message for the user and the log
  // Replaces the simulation's particles (load); provided by the runner.
  std::function<void(ParticleStore)> replace_particles;
};

// What a finished phase reports into summary.json besides the runner's own figures.
struct PhaseResult {
  json extra = json::object();
  bool relax_timed_out = false;
};

class Phase {
 public:
  virtual ~Phase() = default;
  virtual std::string type() const = 0;
  virtual std::string label() const { return type(); }
  virtual double drag() const { return 0.0; }
  // Whether the phase opens the container's outlet; once opened it stays open for the
  // phases after it.
  virtual bool opens_outlet() const { return false; }
  // Whether done() reads the kinetic energy every step (the step then sums it as it goes).
  virtual bool reads_kinetic_energy_each_step() const { return false; }
  virtual void begin(PhaseContext&) {}
  virtual void before_step(PhaseContext&) {}
  virtual bool done(PhaseContext&) = 0;
  virtual void end(PhaseContext&, PhaseResult&) {}
  // What the phase shows on the progress line (inserted count, kinetic energy ...).
  virtual std::string progress(const PhaseContext&) const { return ""; }
  // Its progress for a checkpoint; check_progress says whether a saved progress is one
  // this phase can take (it throws the reason when not) without changing the phase, and
  // restore takes it.
  virtual json save() const { return json::object(); }
  virtual void check_progress(const json&) const {}
  virtual void restore(const json&) {}
  // Simulated time the phase still needs, for the time-left figure (the runner converts
  // it with the phase's measured wall seconds per tau): known from the phase's own
  // schedule, or a guess (`guess`) where it depends on how the pack behaves; none when
  // not even a guess can be made.
  struct TimeLeft {
    double tau = 0.0;
    bool guess = false;
  };
  virtual std::optional<TimeLeft> time_left(const PhaseContext&) const { return std::nullopt; }
  // Particles the phase adds (insertions), for the campaign's memory estimate.
  virtual int64_t particles_added() const { return 0; }
};

// A phase whose progress is a plain value: Progress has `static Progress from_json(const
// json&)` (throws on anything it cannot take) and `json to_json() const`; saving,
// checking and restoring go through it, so a checkpoint's progress is validated without
// touching the phase.
template <class Progress>
class PhaseWithProgress : public Phase {
 public:
  json save() const override { return state_.to_json(); }
  void check_progress(const json& j) const override { (void)Progress::from_json(j); }
  void restore(const json& j) override { state_ = Progress::from_json(j); }

 protected:
  Progress state_;
};

// Readers of a saved progress: the key present, of the type, in range; else one message.
namespace saved {
inline const json& at(const json& j, const char* key) {
  if (!j.is_object() || !j.contains(key))
    throw std::invalid_argument(std::string("phase progress lacks `") + key + "`");
  return j[key];
}
inline int64_t count(const json& j, const char* key) {
  const json& v = at(j, key);
  if (!v.is_number_integer() || v.get<int64_t>() < 0)
    throw std::invalid_argument(std::string("phase progress: `") + key + "` is not a count");
  return v.get<int64_t>();
}
inline double number(const json& j, const char* key) {
  const json& v = at(j, key);
  if (!v.is_number() || !std::isfinite(v.get<double>()))
    throw std::invalid_argument(std::string("phase progress: `") + key + "` is not a finite number");
  return v.get<double>();
}
inline bool flag(const json& j, const char* key) {
  const json& v = at(j, key);
  if (!v.is_boolean()) throw std::invalid_argument(std::string("phase progress: `") + key + "` is not true or false");
  return v.get<bool>();
}
}  // namespace saved

// The progress of a phase that needs only the step it began at.
struct StartStep {
  int64_t start_step = 0;
  static StartStep from_json(const json& j) { return {saved::count(j, "start_step")}; }
  json to_json() const { return {{"start_step", start_step}}; }
};

}  // namespace granpack
