#include "protocols/campaign.hpp"
#include "protocols/json_reader.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "core/errors.hpp"
#include "protocols/phases.hpp"

namespace granpack {

double CampaignConfig::particle_mass() const { return sphere_mass(diameter, density); }

SceneConfig CampaignConfig::scene() const {
  SceneConfig s;
  s.contact = contact;
  if (container) {
    Container box{container->radius};
    box.shape = container->hopper ? ContainerShape::hopper : ContainerShape::cylinder;
    box.hopper_half_angle = container->hopper_half_angle;
    box.cone_top = container->cone_top;
    box.outlet_diameter = container->outlet_diameter;
    s.container = box;
  }
  s.gravity = gravity;
  s.dt = timestep;
  s.skin = skin;
  s.max_overlap = max_overlap;
  return s;
}

double ContainerSpec::pile_top(int64_t n, double d, double phi) const {
  const double volume = static_cast<double>(n) * M_PI / 6.0 * d * d * d / phi;
  if (!hopper) return floor() + volume / (M_PI * radius * radius);
  const double r0 = radius - cone_top * std::tan(hopper_half_angle * M_PI / 180.0);
  const double frustum = M_PI * cone_top / 3.0 * (radius * radius + radius * r0 + r0 * r0);
  if (volume <= frustum) return cone_top;  // within the cone: below its top
  return cone_top + (volume - frustum) / (M_PI * radius * radius);
}

CampaignConfig load_campaign(const std::string& path) { return parse_campaign(read_json_file(path), path); }

bool is_plain_name(const std::string& name) {
  if (name.empty() || name.size() > 100 || name[0] == '.') return false;
  return std::all_of(name.begin(), name.end(), [](char ch) {
    return (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z') || (ch >= '0' && ch <= '9') || ch == '.' || ch == '_' ||
           ch == '-';
  });
}

namespace {

void read_contact(ObjectReader& r, CampaignConfig& c) {
  auto& k = c.contact;
  k.law = r.choice("law", "hooke", {"hooke", "hertz"}) == "hertz" ? LawKind::hertz : LawKind::hooke;
  k.kn = r.positive("kn", 2.0e5);
  k.kt = r.non_negative("kt", 2.0 / 7.0 * k.kn);
  k.gamma_n = r.non_negative("gamma_n", 50.0);
  k.gamma_t = r.non_negative("gamma_t", k.law == LawKind::hertz ? k.gamma_n : 0.0);
  k.mu = r.non_negative("mu", 0.5);
  k.mu_wall = r.non_negative("mu_wall", 0.5);
  if (k.has_friction() && k.kt <= 0.0) r.fail("kt", "a number > 0 when mu or mu_wall > 0", "0");
  k.rolling_friction = r.number("rolling_friction", 0.0, "a rolling friction coefficient in [0, 1]",
                                [](double v) { return v >= 0.0 && v <= 1.0; });
  if (k.has_rolling()) {
    if (!k.has_friction())
      r.fail("rolling_friction", "0 when mu = mu_wall = 0 (rolling needs sliding friction)", "a value > 0");
    k.rolling_stiffness = r.positive("rolling_stiffness", 2.25 * k.kn * k.rolling_friction * k.rolling_friction);
    k.rolling_damping = r.non_negative("rolling_damping", k.gamma_n);
  } else {
    for (const char* key : {"rolling_stiffness", "rolling_damping"})
      if (r.has(key)) r.fail(key, std::string("no ") + key + " without rolling_friction > 0", "a value");
  }
  r.finish();
}

void read_container(ObjectReader& r, CampaignConfig& c) {
  ContainerSpec s;
  const double d = c.diameter;
  s.radius = r.number("radius", 10.0, "a number in [2, 10000] (in d; inserting needs radius - d > d)",
                      [&](double v) { return v >= 2.0 * d && v <= 1.0e4 * d; });
  s.hopper = r.choice("shape", "cylinder", {"cylinder", "hopper"}) == "hopper";
  s.rough = r.choice("base", "flat", {"flat", "rough"}) == "rough";
  s.rough_height = r.number("rough_height", 2.0, "a number in [1, 100] particle diameters",
                            [&](double v) { return v >= d && v <= 100.0 * d; });
  if (!s.rough && r.has("rough_height")) r.fail("rough_height", "no rough_height with base \"flat\"", "a value");
  if (!s.rough) r.forget("rough_height");
  if (s.hopper) {
    s.hopper_half_angle = r.number("hopper_half_angle", std::nullopt, "an angle in degrees in [5, 85] from the axis",
                                   [](double v) { return v >= 5.0 && v <= 85.0; });
    s.cone_top = r.number("cone_top", std::nullopt, "a height in d in (0, 1e6] where the cone meets the cylinder",
                          [](double v) { return v > 0.0 && v <= 1.0e6; });
  } else {
    for (const char* key : {"hopper_half_angle", "cone_top"})
      if (r.has(key))
        r.fail(key, std::string("no ") + key + " with shape \"cylinder\" (it needs \"hopper\")", "a value");
  }
  const double bottom_radius =
      s.hopper ? s.radius - s.cone_top * std::tan(s.hopper_half_angle * M_PI / 180.0) : s.radius;
  if (s.hopper && bottom_radius < d) {
    std::ostringstream found;
    found << "the cone reaches z = 0 with radius " << bottom_radius << " d (radius - cone_top tan(angle))";
    r.fail("cone_top", "a cone that is at least 1 d wide at the base", found.str());
  }
  std::ostringstream outlet;
  outlet << "0 (no outlet) or a diameter of at least 2 d that fits the bottom of the container (at most "
         << 2.0 * bottom_radius << " d here)";
  s.outlet_diameter = r.number("outlet_diameter", 0.0, outlet.str(),
                               [&](double v) { return v == 0.0 || (v >= 2.0 * d && v <= 2.0 * bottom_radius); });
  if (s.rough && (s.hopper || s.outlet_diameter > 0.0))
    r.fail("base", "base \"flat\" with a hopper or an outlet (a rough base covers a flat floor only)", "\"rough\"");
  r.finish();
  c.container = s;
}

}  // namespace

namespace {

// Memory of a run per particle, measured (peak RSS of granpack run, 1,500 and 8,000
// spheres: 3.7 KB per particle over a 22 MB base, with the snapshot, the checkpoint copy
// and the analysis), rounded up.
constexpr double kBytesPerParticle = 4096.0;
constexpr double kBaseBytes = 64.0 * 1024 * 1024;

double physical_memory_bytes() {
  const long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
  return pages > 0 && size > 0 ? static_cast<double>(pages) * static_cast<double>(size) : 0.0;
}

std::string gib(double bytes) {
  std::ostringstream o;
  o.precision(3);
  o << bytes / (1024.0 * 1024 * 1024) << " GiB";
  return o.str();
}

// The most particles the campaign holds at once (the rough layer, then every insertion;
// a loaded file's count is not known here) against the machine's memory.
void refuse_what_cannot_fit(const CampaignConfig& c, ObjectReader& top) {
  double particles = 0.0;
  if (c.container && c.container->rough) {
    const double R = c.container->radius;
    particles += 0.6 * M_PI * R * R * c.container->rough_height / (M_PI / 6.0 * c.diameter * c.diameter * c.diameter);
  }
  for (const auto& ph : c.phases) particles += static_cast<double>(ph->particles_added());
  const double need = kBaseBytes + kBytesPerParticle * particles;
  const double have = physical_memory_bytes();
  if (have > 0.0 && need > have) {
    std::ostringstream found;
    found.precision(4);
    found << "phases inserting up to " << particles << " particles: about " << gib(need) << " (4 KB per particle)";
    top.fail("phases", "a campaign that fits this machine's " + gib(have) + " of memory", found.str());
  }
}

}  // namespace

CampaignConfig parse_campaign(const json& doc, const std::string& file) {
  CampaignConfig c;
  c.file = file;
  ObjectReader top(doc, file, "");
  c.name = top.string("name", "campaign");
  // The name becomes a folder (runs/NAME) and a case name in batches: one plain path
  // component, never a way out of the output folder.
  if (!is_plain_name(c.name))
    top.fail("name", "1 to 100 letters, digits, '.', '_' or '-', not starting with '.'", describe(doc.at("name")));
  c.seed = static_cast<uint64_t>(top.integer("seed", 1, 0));

  if (top.has("particles")) {
    auto r = top.object("particles");
    c.diameter = r.positive("diameter", 1.0);
    c.density = r.positive("density", 1.909859317);
    r.finish();
    top.record_object("particles", r);
  } else {
    top.record("particles", {{"diameter", c.diameter}, {"density", c.density}});
  }

  {
    json empty = json::object();
    const json& src = top.has("contact") ? top.raw("contact") : empty;
    if (top.has("contact")) top.mark_used("contact");
    ObjectReader r(src, file, "/contact");
    read_contact(r, c);
    top.record_object("contact", r);
  }

  if (top.has("container")) {
    auto r = top.object("container");
    read_container(r, c);
    top.record_object("container", r);
  }

  c.gravity = top.non_negative("gravity", 1.0);
  c.timestep = top.positive("timestep", 1.0e-4);

  if (top.has("numerics")) {
    auto r = top.object("numerics");
    c.skin = r.positive("skin", 0.2);
    c.max_overlap = r.number("max_overlap", 0.2, "a number in (0, 1)", [](double v) { return v > 0.0 && v < 1.0; });
    r.finish();
    top.record_object("numerics", r);
  } else {
    top.record("numerics", {{"skin", c.skin}, {"max_overlap", c.max_overlap}});
  }

  // The contact time must be resolved: refused before anything runs.
  const double safe = largest_safe_timestep(c.contact, c.particle_mass());
  if (c.timestep > safe) {
    std::ostringstream e;
    e << "a time step that resolves the contact (dt <= t_c/10; the largest safe dt for kn = " << c.contact.kn
      << ", gamma_n = " << c.contact.gamma_n << " and mass " << c.particle_mass() << " is " << safe << ")";
    top.fail("timestep", e.str(),
             doc.contains("timestep") ? describe(doc.at("timestep")) : "the default " + std::to_string(c.timestep));
  }

  if (top.has("checkpoint")) {
    auto r = top.object("checkpoint");
    c.checkpoint_every = r.integer("every_steps", 100000, 0, kMaxSteps);
    c.checkpoint_keep = r.integer("keep", 2, 1, 1000);
    r.finish();
    top.record_object("checkpoint", r);
  } else {
    top.record("checkpoint", {{"every_steps", c.checkpoint_every}, {"keep", c.checkpoint_keep}});
  }

  if (top.has("output")) {
    auto r = top.object("output");
    c.output_dir = r.string("dir", "runs/" + c.name);
    c.log_every = r.integer("log_every_steps", 10000, 1, kMaxSteps);
    c.trajectory_every = r.integer("trajectory_every_steps", 0, 0, kMaxSteps);
    r.finish();
    top.record_object("output", r);
  } else {
    c.output_dir = "runs/" + c.name;
    top.record("output", {{"dir", c.output_dir}, {"log_every_steps", c.log_every}, {"trajectory_every_steps", 0}});
  }

  top.mark_used("phases");
  if (!top.has("phases")) top.fail("phases", "an array of phases", "nothing (the key is required)");
  const json& phases = top.raw("phases");
  if (!phases.is_array() || phases.empty()) top.fail("phases", "a non-empty array of phases", describe(phases));
  json filled_phases = json::array();
  std::vector<std::string> type_names;
  for (const auto& [name, f] : phase_registry()) type_names.push_back(name);
  for (size_t k = 0; k < phases.size(); ++k) {
    ObjectReader r(phases[k], file, "/phases/" + std::to_string(k));
    const std::string type = r.choice("type", std::nullopt, type_names);
    PhaseFactory factory = nullptr;
    for (const auto& [name, f] : phase_registry())
      if (name == type) factory = f;
    c.phases.push_back(factory(r, c));
    filled_phases.push_back(r.filled());
  }
  top.record("phases", filled_phases);
  refuse_what_cannot_fit(c, top);
  top.finish();

  // Put the keys in the documented order.
  json out;
  for (const char* key : {"name", "seed", "particles", "contact", "container", "gravity", "timestep", "numerics",
                          "phases", "checkpoint", "output"})
    if (top.filled().contains(key)) out[key] = top.filled().at(key);
  c.filled = out;
  return c;
}

namespace {
// What determines the run's trajectory: the filled campaign less its output settings and
// the measure phases' analysis options (a change there calls for --reanalyze, not a rerun).
json run_defining(const json& doc) {
  json f = parse_campaign(doc, "campaign").filled;
  f.erase("output");
  for (auto& ph : f["phases"])
    if (string_or(ph, "type", "") == "measure") ph = json{{"type", "measure"}, {"name", string_or(ph, "name", "")}};
  return f;
}
}  // namespace

bool same_campaign(const json& a, const json& b) {
  try {
    return run_defining(a) == run_defining(b);
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace granpack
