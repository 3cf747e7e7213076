#include "core/snapshot.hpp"

#include <functional>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <numeric>
#include <string>

#include "core/errors.hpp"
#include "core/fsync.hpp"
#include "core/h5io.hpp"
#include "core/simulation.hpp"
#include "granpack/version.hpp"

namespace granpack {

std::vector<double> flatten(const std::vector<Vec3>& v) {
  std::vector<double> out(3 * v.size());
  for (size_t k = 0; k < v.size(); ++k) {
    out[3 * k] = v[k].x;
    out[3 * k + 1] = v[k].y;
    out[3 * k + 2] = v[k].z;
  }
  return out;
}

std::vector<Vec3> unflatten(const std::vector<double>& v) {
  std::vector<Vec3> out(v.size() / 3);
  for (size_t k = 0; k < out.size(); ++k) out[k] = {v[3 * k], v[3 * k + 1], v[3 * k + 2]};
  return out;
}

bool snapshots_identical(const Snapshot& a, const Snapshot& b) {
  // Empty arrays compare without memcmp: their data() may be null, which memcmp may not take.
  auto same = [](const auto& x, const auto& y) {
    return x.size() == y.size() && (x.empty() || std::memcmp(x.data(), y.data(), x.size() * sizeof(x[0])) == 0);
  };
  const auto& p = a.particles;
  const auto& q = b.particles;
  return a.step == b.step && same(p.id, q.id) && same(p.position, q.position) && same(p.velocity, q.velocity) &&
         same(p.angular_velocity, q.angular_velocity) && same(a.contacts, b.contacts);
}

ParticleStore sorted_by_id(const ParticleStore& p) {
  ParticleStore out = p;
  std::vector<uint32_t> order(p.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](uint32_t a, uint32_t b) { return p.id[a] < p.id[b]; });
  out.permute(order);
  return out;
}

namespace {
// Under MPI: every rank's owned particles and contacts, gathered to rank 0.
void gather_parallel(const Simulation& sim, Snapshot& s) {
  const auto& p = sim.particles();
  std::vector<std::byte> records;
  for (size_t k = 0; k < sim.owned_count(); ++k) p.pack_record(k, kGhostFields, records);
  const auto all = sim.domain()->gather_to_root(records);
  ParticleStore gathered;
  if (p.has_frozen()) gathered.enable_frozen();  // the same record layout
  for (const std::byte* c = all.data(); c < all.data() + all.size();) gathered.append_record(c, kGhostFields);
  s.particles = sorted_by_id(gathered);
  s.contacts = sim.domain()->gather_to_root(sim.contacts());
  sort_contacts(s.contacts);
}
}  // namespace

Snapshot take_snapshot(const Simulation& sim, const std::string& campaign_json, const std::string& phase) {
  Snapshot s;
  if (sim.parallel()) {
    gather_parallel(sim, s);
  } else {
    s.particles = sorted_by_id(sim.particles());
    s.contacts = sim.contacts();
  }
  s.step = sim.step_count();
  s.time = sim.time();
  s.container_radius = sim.config().container ? sim.config().container->radius : 0.0;
  if (const auto& box = sim.config().container) {
    s.hopper = box->is_hopper();
    s.hopper_half_angle = box->hopper_half_angle;
    s.cone_top = box->cone_top;
    s.outlet_diameter = box->outlet_diameter;
  }
  s.gravity = sim.config().gravity;
  s.mu = sim.config().contact.mu;
  s.mu_wall = sim.config().contact.mu_wall;
  s.campaign = campaign_json;
  s.phase = phase;
  return s;
}

void write_particle_state(h5::File& f, const ParticleStore& p) {
  f.write("/particles/id", p.id);
  f.write("/particles/position", flatten(p.position), 3);
  f.write("/particles/velocity", flatten(p.velocity), 3);
  f.write("/particles/angular_velocity", flatten(p.angular_velocity), 3);
  f.write("/particles/diameter", p.diameter);
  f.write("/particles/mass", p.mass);
}

void describe_datasets(h5::File& f, std::initializer_list<DatasetMeaning> meanings) {
  for (const auto& m : meanings) f.describe(m.dataset, m.units, m.description);
}

// Units of SPEC.md: lengths in sphere diameters d, masses in m, times in tau = sqrt(d/g),
// forces in m g.
void describe_particle_datasets(h5::File& f) {
  describe_datasets(f, {
                           {"/particles/id", "1", "particle id"},
                           {"/particles/position", "d", "centre position x, y, z"},
                           {"/particles/velocity", "d/tau", "translational velocity"},
                           {"/particles/angular_velocity", "1/tau", "angular velocity"},
                           {"/particles/diameter", "d", "diameter"},
                           {"/particles/mass", "m", "mass"},
                       });
}

namespace {
void describe_snapshot_datasets(h5::File& f) {
  describe_particle_datasets(f);
  describe_datasets(f, {
                           {"/particles/frozen", "1", "1 for an immobilized particle (rough base), else 0"},
                           {"/contacts/i", "1", "id of the particle the forces act on"},
                           {"/contacts/j", "1", "id of the partner; -1 the side wall, -2 the base, -3 a hopper's cone"},
                           {"/contacts/force_normal", "m g", "normal force on i"},
                           {"/contacts/force_tangential", "m g", "tangential (friction) force on i"},
                           {"/contacts/point", "d", "contact point"},
                       });
}
// A history channel's dataset: the sliding one always (format 1 has it), another only
// where some contact has one (rolling resistance), so other snapshots are unchanged.
bool always_written(size_t channel) { return channel == kSliding; }
}  // namespace

void write_snapshot(const std::string& path, const Snapshot& s, const std::function<void(h5::File&)>& extra) {
  write_via_temporary(path, [&](const std::string& tmp) {
    auto f = h5::File::create(tmp);
    const auto& p = s.particles;
    write_particle_state(f, p);
    std::vector<uint8_t> frozen = p.has_frozen() ? p.frozen : std::vector<uint8_t>(p.size(), 0);
    f.write("/particles/frozen", frozen);

    const size_t m = s.contacts.size();
    std::vector<int64_t> ci(m), cj(m);
    std::vector<Vec3> fn(m), ft(m), pt(m);
    std::array<std::vector<Vec3>, kHistoryChannels> history;
    std::array<bool, kHistoryChannels> kept{};
    for (auto& h : history) h.resize(m);
    for (size_t k = 0; k < m; ++k) {
      const auto& c = s.contacts[k];
      ci[k] = c.i;
      cj[k] = c.j;
      fn[k] = c.force_normal;
      ft[k] = c.force_tangential;
      pt[k] = c.point;
      for (size_t ch = 0; ch < kHistoryChannels; ++ch) {
        history[ch][k] = c.history[ch];
        kept[ch] = kept[ch] || c.history[ch] != Vec3{};
      }
    }
    f.write("/contacts/i", ci);
    f.write("/contacts/j", cj);
    f.write("/contacts/force_normal", flatten(fn), 3);
    f.write("/contacts/force_tangential", flatten(ft), 3);
    f.write("/contacts/point", flatten(pt), 3);
    for (size_t ch = 0; ch < kHistoryChannels; ++ch) {
      if (!kept[ch] && !always_written(ch)) continue;
      const auto& names = kHistoryNames[ch];
      f.write(names.contact_dataset, flatten(history[ch]), 3);
      f.describe(names.contact_dataset, "d", std::string(names.what) + ", the contact's history");
    }

    f.set_attr("step", s.step);
    f.set_attr("time", s.time);
    f.set_attr("container_radius", s.container_radius);
    f.set_attr("container_shape", std::string(s.hopper ? "hopper" : "cylinder"));
    if (s.hopper) f.set_attr("hopper_half_angle", s.hopper_half_angle), f.set_attr("cone_top", s.cone_top);
    if (s.outlet_diameter > 0) f.set_attr("outlet_diameter", s.outlet_diameter);
    f.set_attr("format_version", kSnapshotFormatVersion);
    f.set_attr("campaign", s.campaign);
    f.set_attr("version", std::string(kVersionString));
    f.set_attr("gravity", s.gravity);
    f.set_attr("mu", s.mu);
    f.set_attr("mu_wall", s.mu_wall);
    f.set_attr("phase", s.phase);
    f.set_attr("particles", static_cast<int64_t>(p.size()));
    f.set_attr("contacts", static_cast<int64_t>(m));
    describe_snapshot_datasets(f);
    if (extra) extra(f);
    f.flush();
    f.close();
  });
}

Snapshot read_snapshot(const std::string& path) {
  auto f = h5::File::open_read(path);
  Snapshot s;
  if (!f.has_attr("format_version")) throw InputError(path + ": not a granpack snapshot (no format_version)");
  const auto version = f.attr_int("format_version");
  if (version != kSnapshotFormatVersion)
    throw InputError(path + ": snapshot format_version " + std::to_string(version) + ", expected " +
                     std::to_string(kSnapshotFormatVersion));
  auto& p = s.particles;
  p.id = f.read<int64_t>("/particles/id");
  const size_t n = p.id.size();
  p.position = unflatten(f.read<double>("/particles/position", 3));
  p.velocity = unflatten(f.read<double>("/particles/velocity", 3));
  p.angular_velocity = unflatten(f.read<double>("/particles/angular_velocity", 3));
  p.diameter = f.read<double>("/particles/diameter");
  p.mass = f.read<double>("/particles/mass");
  auto frozen = f.read<uint8_t>("/particles/frozen");
  if (p.position.size() != n || p.velocity.size() != n || p.angular_velocity.size() != n || p.diameter.size() != n ||
      p.mass.size() != n || frozen.size() != n)
    throw InputError(path + ": particle datasets have different lengths");
  if (std::any_of(frozen.begin(), frozen.end(), [](uint8_t v) { return v != 0; })) {
    p.enable_frozen();
    p.frozen = frozen;
  }
  p.force.assign(n, Vec3{});
  p.torque.assign(n, Vec3{});

  auto ci = f.read<int64_t>("/contacts/i");
  auto cj = f.read<int64_t>("/contacts/j");
  auto fn = unflatten(f.read<double>("/contacts/force_normal", 3));
  auto ft = unflatten(f.read<double>("/contacts/force_tangential", 3));
  auto pt = unflatten(f.read<double>("/contacts/point", 3));
  const size_t m = ci.size();
  std::array<std::vector<Vec3>, kHistoryChannels> history;
  for (size_t ch = 0; ch < kHistoryChannels; ++ch) {
    const char* name = kHistoryNames[ch].contact_dataset;
    history[ch] = always_written(ch) || f.exists(name) ? unflatten(f.read<double>(name, 3)) : std::vector<Vec3>(m);
  }
  bool lengths_agree = cj.size() == m && fn.size() == m && ft.size() == m && pt.size() == m;
  for (const auto& h : history) lengths_agree = lengths_agree && h.size() == m;
  if (!lengths_agree) throw InputError(path + ": contact datasets have different lengths");
  s.contacts.resize(m);
  for (size_t k = 0; k < m; ++k) {
    ContactHistory h;
    for (size_t ch = 0; ch < kHistoryChannels; ++ch) h[ch] = history[ch][k];
    s.contacts[k] = {ci[k], cj[k], fn[k], ft[k], pt[k], h};
  }

  s.step = f.attr_int("step");
  s.time = f.attr_double("time");
  s.container_radius = f.attr_double("container_radius");
  s.hopper = f.has_attr("container_shape") && f.attr_string("container_shape") == "hopper";
  if (s.hopper) s.hopper_half_angle = f.attr_double("hopper_half_angle"), s.cone_top = f.attr_double("cone_top");
  if (f.has_attr("outlet_diameter")) s.outlet_diameter = f.attr_double("outlet_diameter");
  s.campaign = f.attr_string("campaign");
  if (f.has_attr("gravity")) s.gravity = f.attr_double("gravity");
  if (f.has_attr("mu")) s.mu = f.attr_double("mu");
  if (f.has_attr("mu_wall")) s.mu_wall = f.attr_double("mu_wall");
  if (f.has_attr("phase")) s.phase = f.attr_string("phase");
  return s;
}

void sort_contacts(std::vector<ContactRecord>& c) {
  std::sort(c.begin(), c.end(), [](const ContactRecord& x, const ContactRecord& y) {
    if (x.i != y.i) return x.i < y.i;
    // walls (negative j) after the particle partners
    const bool xw = x.j < 0, yw = y.j < 0;
    if (xw != yw) return yw;
    return xw ? x.j > y.j : x.j < y.j;
  });
}

}  // namespace granpack

namespace granpack {

void write_xdmf(const std::string& h5_path, const Snapshot& s) {
  namespace fs = std::filesystem;
  const std::string h5 = fs::path(h5_path).filename().string();
  const size_t n = s.particles.size();
  std::string x;
  x +=
      "<?xml version=\"1.0\" ?>\n<Xdmf Version=\"3.0\">\n <Domain>\n  <Grid Name=\"particles\" GridType=\"Uniform\">\n";
  x += "   <Time Value=\"" + std::to_string(s.time) + "\"/>\n";
  x += "   <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" + std::to_string(n) + "\"/>\n";
  x += "   <Geometry GeometryType=\"XYZ\">\n    <DataItem Dimensions=\"" + std::to_string(n) +
       " 3\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" + h5 +
       ":/particles/position</DataItem>\n   </Geometry>\n";
  // Appended piece by piece (GCC 12 warns, wrongly, on the chained temporaries).
  auto attr = [&](const char* name, const char* type, const char* dset, const char* number, int prec, int cols) {
    for (const std::string& piece :
         {std::string("   <Attribute Name=\""), std::string(name), std::string("\" AttributeType=\""),
          std::string(type), std::string("\" Center=\"Node\">\n    <DataItem Dimensions=\""), std::to_string(n),
          cols > 1 ? std::string(" ").append(std::to_string(cols)) : std::string(), std::string("\" NumberType=\""),
          std::string(number), std::string("\" Precision=\""), std::to_string(prec), std::string("\" Format=\"HDF\">"),
          h5, std::string(":"), std::string(dset), std::string("</DataItem>\n   </Attribute>\n")})
      x += piece;
  };
  attr("id", "Scalar", "/particles/id", "Int", 8, 1);
  attr("diameter", "Scalar", "/particles/diameter", "Float", 8, 1);
  attr("velocity", "Vector", "/particles/velocity", "Float", 8, 3);
  attr("angular_velocity", "Vector", "/particles/angular_velocity", "Float", 8, 3);
  attr("frozen", "Scalar", "/particles/frozen", "UChar", 1, 1);
  x += "  </Grid>\n </Domain>\n</Xdmf>\n";
  write_file_atomically(fs::path(h5_path).replace_extension(".xdmf").string(), x);
}

}  // namespace granpack
