#pragma once
// A campaign: the scene (particles, contact law, container, gravity, time step) and the
// list of phases that prepare, relax and measure a pack. Parsed from JSON with every
// default of SPEC.md filled in, so that campaign.json in the output records the run.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/simulation.hpp"
#include "protocols/json_reader.hpp"

namespace granpack {

class Phase;

struct ContainerSpec {
  double radius = 10.0;
  bool rough = false;
  double rough_height = 2.0;
  bool hopper = false;             // shape "hopper": a cone below cone_top
  double hopper_half_angle = 0.0;  // degrees from the axis
  double cone_top = 0.0;
  double outlet_diameter = 0.0;  // 0: no outlet

  // The lowest height above which the whole cross-section (radius R) is free: where
  // insertion regions may start (the top of a rough base, a hopper's cone_top).
  double floor() const { return hopper ? cone_top : (rough ? rough_height : 0.0); }
  // Where a pile of n spheres of diameter d at packing fraction phi ends: a hopper's cone
  // (a frustum) fills first.
  double pile_top(int64_t n, double d, double phi) const;
};

struct CampaignConfig {
  std::string file;  // where it was read from (for messages)
  std::string name;
  uint64_t seed = 1;
  double diameter = 1.0;
  double density = 1.909859317;
  double particle_mass() const;
  ContactParams contact;
  std::optional<ContainerSpec> container;
  double gravity = 1.0;
  double timestep = 1.0e-4;
  double skin = 0.2;
  double max_overlap = 0.2;
  int64_t checkpoint_every = 100000;
  int64_t checkpoint_keep = 2;
  std::string output_dir;
  int64_t log_every = 10000;
  int64_t trajectory_every = 0;  // output.trajectory_every_steps; 0: no trajectory
  std::vector<std::shared_ptr<Phase>> phases;
  json filled;  // the campaign as run, every default filled in

  SceneConfig scene() const;
};

// Reads and checks a campaign file; throws InputError with file and JSON path.
CampaignConfig load_campaign(const std::string& path);
// True when two campaign documents describe the same run: equal once both are filled with
// this version's defaults (a key added since one was written does not tell them apart),
// output settings and the measure phases' analysis options aside. A document that does
// not parse is no match.
bool same_campaign(const json& a, const json& b);

CampaignConfig parse_campaign(const json& doc, const std::string& file);

// The most steps any count of steps or time may ask for (1e12: decades of CPU).
inline constexpr int64_t kMaxSteps = 1000000000000LL;
// The most particles a phase may add (1e8: about 40 GB of state).
inline constexpr int64_t kMaxParticles = 100000000LL;

// A name that is one plain path component: 1-100 of [A-Za-z0-9._-], not starting with a dot.
bool is_plain_name(const std::string& name);

}  // namespace granpack
