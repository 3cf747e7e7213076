#include "core/lammps_data.hpp"

#include <algorithm>
#include <fstream>
#include <map>
#include <set>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <vector>
#include <cctype>
#include <numeric>
#include <optional>
#include <sstream>

#include "core/errors.hpp"
#include "core/fsync.hpp"

namespace granpack {

namespace {

std::string strip_comment(const std::string& line) {
  auto hash = line.find('#');
  std::string s = hash == std::string::npos ? line : line.substr(0, hash);
  auto b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  auto e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

// A whole decimal number, nothing after it ("2000", not "2000.5" or "2e3").
bool whole_number(const std::string& text, long& out) {
  if (text.empty() || text.size() > 18 ||
      !std::all_of(text.begin(), text.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
    return false;
  out = std::stol(text);
  return true;
}

struct Atom {
  double diameter, density;
  Vec3 x, v, w;
};

}  // namespace

LammpsData read_lammps_data(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open the LAMMPS data file");
  LammpsData out;
  std::string line;
  long lineno = 0;
  auto fail = [&](const std::string& what) { throw InputError(path + ":" + std::to_string(lineno) + ": " + what); };

  // Header: first line is a title (write_data puts the timestep there).
  std::getline(in, line);
  ++lineno;
  if (auto pos = line.find("timestep ="); pos != std::string::npos) out.timestep = std::atol(line.c_str() + pos + 10);

  long natoms = -1;
  std::map<int64_t, Atom> atoms;
  std::string section;
  bool have_velocities = false;
  std::map<int64_t, bool> velocity_seen;
  std::set<std::string> seen_sections;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string s = strip_comment(line);
    if (s.empty()) continue;
    if (std::isalpha(static_cast<unsigned char>(s[0]))) {
      // A section keyword.
      section = s.substr(0, s.find_first_of(" \t"));
      if (!seen_sections.insert(section).second) fail("the section '" + section + "' appears twice");
      if (section == "Atoms") {
        auto hash = line.find('#');
        std::string style = hash == std::string::npos ? "" : strip_comment(line.substr(hash + 1));
        if (!style.empty() && style != "sphere")
          fail("expected 'Atoms # sphere', found 'Atoms # " + style + "' (only atom_style sphere is read)");
      } else if (section == "Velocities") {
        have_velocities = true;
      } else if (section != "Masses" && section != "Bonds" && section != "PairIJ" && section != "Pair") {
        fail("unexpected section '" + section + "'");
      }
      continue;
    }
    std::istringstream ss(s);
    if (section.empty()) {
      // Header line: counts and box.
      if (s.find(" atoms") != std::string::npos) {
        std::string count, word;
        ss >> count >> word;
        if (word != "atoms" || !whole_number(count, natoms))
          fail("expected 'N atoms' with N a whole number, found '" + s + "'");
      }
      continue;
    }
    if (section == "Atoms") {
      int64_t id;
      int type;
      Atom a;
      ss >> id >> type >> a.diameter >> a.density >> a.x.x >> a.x.y >> a.x.z;
      if (!ss) fail("expected 'id type diameter density x y z [ix iy iz]', found '" + s + "'");
      if (id < 1) fail("atom ids are positive integers (LAMMPS' rule), found " + std::to_string(id));
      if (!std::isfinite(a.x.x + a.x.y + a.x.z)) fail("atom " + std::to_string(id) + " has a non-finite position");
      if (!(a.diameter <= 1e300)) fail("atom " + std::to_string(id) + " has a non-finite diameter");
      if (a.diameter <= 0.0) fail("atom " + std::to_string(id) + " has a non-positive diameter");
      if (a.density <= 0.0) fail("atom " + std::to_string(id) + " has a non-positive density");
      if (!atoms.emplace(id, a).second) fail("atom id " + std::to_string(id) + " appears twice");
    } else if (section == "Velocities") {
      int64_t id;
      Vec3 v, w;
      ss >> id >> v.x >> v.y >> v.z >> w.x >> w.y >> w.z;
      if (!ss) fail("expected 'id vx vy vz wx wy wz', found '" + s + "'");
      auto it = atoms.find(id);
      if (it == atoms.end()) fail("velocity for unknown atom id " + std::to_string(id));
      if (velocity_seen.count(id)) fail("a second velocity line for atom id " + std::to_string(id));
      if (!std::isfinite(v.x + v.y + v.z + w.x + w.y + w.z))
        fail("atom " + std::to_string(id) + " has a non-finite velocity");
      it->second.v = v;
      it->second.w = w;
      velocity_seen[id] = true;
    }
  }
  if (natoms < 0) throw InputError(path + ": no 'N atoms' line in the header");
  if (static_cast<long>(atoms.size()) != natoms)
    throw InputError(path + ": the header says " + std::to_string(natoms) + " atoms, the Atoms section has " +
                     std::to_string(atoms.size()));
  if (have_velocities && static_cast<long>(velocity_seen.size()) != natoms)
    throw InputError(path + ": the Velocities section has " + std::to_string(velocity_seen.size()) + " lines for " +
                     std::to_string(natoms) + " atoms");

  for (const auto& [id, a] : atoms) {
    // LAMMPS: rmass = 4/3 pi r^3 density.
    const double r = 0.5 * a.diameter;
    const double mass = 4.0 * M_PI / 3.0 * r * r * r * a.density;
    out.particles.append({id, a.x, a.v, a.w, a.diameter, mass, false});
  }
  out.had_velocities = have_velocities;
  return out;
}

LammpsBox box_around(const ParticleStore& p, double container_radius) {
  double dmax = 0.0;
  LammpsBox b{INFINITY, -INFINITY, INFINITY, -INFINITY, INFINITY, -INFINITY};
  for (size_t k = 0; k < p.size(); ++k) {
    const Vec3& x = p.position[k];
    dmax = std::max(dmax, p.diameter[k]);
    b = {std::min(b.xlo, x.x), std::max(b.xhi, x.x), std::min(b.ylo, x.y),
         std::max(b.yhi, x.y), std::min(b.zlo, x.z), std::max(b.zhi, x.z)};
  }
  if (p.size() == 0) b = {0, 0, 0, 0, 0, 0};
  b = {b.xlo - dmax, b.xhi + dmax, b.ylo - dmax, b.yhi + dmax, b.zlo - dmax, b.zhi + dmax};
  if (container_radius > 0.0) {
    b.xlo = std::min(b.xlo, -container_radius), b.xhi = std::max(b.xhi, container_radius);
    b.ylo = std::min(b.ylo, -container_radius), b.yhi = std::max(b.yhi, container_radius);
    b.zlo = std::min(b.zlo, 0.0);
  }
  return b;
}

namespace {

std::string g17(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

// LAMMPS' rmass = 4/3 pi r^3 density, inverted.
double density_of(const ParticleStore& p, size_t k) {
  const double r = 0.5 * p.diameter[k];
  return p.mass[k] / (4.0 * M_PI / 3.0 * r * r * r);
}

}  // namespace

void write_lammps_data(const std::string& path, const ParticleStore& p, const LammpsBox& b, long timestep) {
  std::string t = "LAMMPS data file via granpack, timestep = " + std::to_string(timestep) + ", units = lj\n\n";
  t += std::to_string(p.size()) + " atoms\n1 atom types\n\n";
  t += g17(b.xlo) + " " + g17(b.xhi) + " xlo xhi\n" + g17(b.ylo) + " " + g17(b.yhi) + " ylo yhi\n" + g17(b.zlo) + " " +
       g17(b.zhi) + " zlo zhi\n\nAtoms # sphere\n\n";
  for (size_t k = 0; k < p.size(); ++k) {
    const Vec3& x = p.position[k];
    t += std::to_string(p.id[k]) + " 1 " + g17(p.diameter[k]) + " " + g17(density_of(p, k)) + " " + g17(x.x) + " " +
         g17(x.y) + " " + g17(x.z) + " 0 0 0\n";
  }
  t += "\nVelocities\n\n";
  for (size_t k = 0; k < p.size(); ++k) {
    const Vec3 &v = p.velocity[k], &w = p.angular_velocity[k];
    t += std::to_string(p.id[k]) + " " + g17(v.x) + " " + g17(v.y) + " " + g17(v.z) + " " + g17(w.x) + " " + g17(w.y) +
         " " + g17(w.z) + "\n";
  }
  write_file_atomically(path, t);
}

void write_lammps_dump(const std::string& path, const ParticleStore& p, const LammpsBox& b, long timestep) {
  std::string t = "ITEM: TIMESTEP\n" + std::to_string(timestep) + "\nITEM: NUMBER OF ATOMS\n" +
                  std::to_string(p.size()) + "\nITEM: BOX BOUNDS ff ff ff\n" + g17(b.xlo) + " " + g17(b.xhi) + "\n" +
                  g17(b.ylo) + " " + g17(b.yhi) + "\n" + g17(b.zlo) + " " + g17(b.zhi) +
                  "\nITEM: ATOMS id type x y z vx vy vz omegax omegay omegaz diameter mass\n";
  for (size_t k = 0; k < p.size(); ++k) {
    const Vec3 &x = p.position[k], &v = p.velocity[k], &w = p.angular_velocity[k];
    t += std::to_string(p.id[k]) + " 1";
    for (double c : {x.x, x.y, x.z, v.x, v.y, v.z, w.x, w.y, w.z, p.diameter[k], p.mass[k]}) {
      t += ' ';  // not " " + g17(c): GCC 12 warns, wrongly, on a literal + a temporary string
      t += g17(c);
    }
    t += "\n";
  }
  write_file_atomically(path, t);
}

LammpsData read_lammps_dump(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path + ": cannot open the LAMMPS dump file");
  std::string line;
  long lineno = 0;
  auto fail = [&](const std::string& what) { throw InputError(path + ":" + std::to_string(lineno) + ": " + what); };
  LammpsData out;
  bool any_frame = false;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.rfind("ITEM: TIMESTEP", 0) != 0) fail("expected 'ITEM: TIMESTEP', found '" + line + "'");
    std::getline(in, line), ++lineno;
    if (!whole_number(strip_comment(line), out.timestep)) fail("expected the timestep, found '" + line + "'");
    std::getline(in, line), ++lineno;
    if (line.rfind("ITEM: NUMBER OF ATOMS", 0) != 0) fail("expected 'ITEM: NUMBER OF ATOMS', found '" + line + "'");
    long n = 0;
    std::getline(in, line), ++lineno;
    if (!whole_number(strip_comment(line), n)) fail("expected the number of atoms, found '" + line + "'");
    std::getline(in, line), ++lineno;
    if (line.rfind("ITEM: BOX BOUNDS", 0) != 0) fail("expected 'ITEM: BOX BOUNDS', found '" + line + "'");
    for (int k = 0; k < 3; ++k) std::getline(in, line), ++lineno;
    std::getline(in, line), ++lineno;
    if (line.rfind("ITEM: ATOMS", 0) != 0) fail("expected 'ITEM: ATOMS' and the column names, found '" + line + "'");
    std::map<std::string, size_t> col;
    {
      std::istringstream names(line.substr(11));
      std::string name;
      for (size_t k = 0; names >> name; ++k)
        if (!col.emplace(name, k).second)  // a repeated name would index past the numbers (found by fuzzing)
          fail("the column '" + name + "' is named twice in '" + line + "'");
    }
    auto need = [&](std::initializer_list<const char*> any) -> std::optional<size_t> {
      for (const char* c : any)
        if (col.count(c)) return col[c];
      return std::nullopt;
    };
    const auto cid = need({"id"}), cx = need({"x"}), cy = need({"y"}), cz = need({"z"});
    const auto cd = need({"diameter"}), cr = need({"radius"}), cm = need({"mass"}), crho = need({"density"});
    if (!cid || !cx || !cy || !cz) fail("the dump needs the columns id, x, y and z (unscaled positions)");
    if (!cd && !cr) fail("the dump needs a diameter or radius column");
    if (!cm && !crho) fail("the dump needs a mass or density column");
    const auto cvx = need({"vx"}), cvy = need({"vy"}), cvz = need({"vz"});
    const auto cwx = need({"omegax"}), cwy = need({"omegay"}), cwz = need({"omegaz"});
    ParticleStore p;
    std::set<int64_t> ids;
    for (long a = 0; a < n; ++a) {
      if (!std::getline(in, line))
        fail("the frame ends after " + std::to_string(a) + " of " + std::to_string(n) + " atoms");
      ++lineno;
      std::istringstream ss(line);
      std::vector<double> v;
      for (double x; ss >> x;) v.push_back(x);
      if (v.size() != col.size()) fail("expected " + std::to_string(col.size()) + " numbers, found '" + line + "'");
      auto at = [&](const std::optional<size_t>& c) { return c ? v[*c] : 0.0; };
      const double idv = v[*cid];
      if (idv < 1 || idv != std::floor(idv)) fail("atom ids are positive integers, found '" + line + "'");
      const auto id = static_cast<int64_t>(idv);
      if (!ids.insert(id).second) fail("atom id " + std::to_string(id) + " appears twice");
      const double d = cd ? v[*cd] : 2.0 * v[*cr];
      if (!(d > 0.0 && d < 1e300)) fail("atom " + std::to_string(id) + " has a non-positive or non-finite diameter");
      const double r = 0.5 * d;
      const double mass = cm ? v[*cm] : 4.0 * M_PI / 3.0 * r * r * r * v[*crho];
      if (!(mass > 0.0 && mass < 1e300)) fail("atom " + std::to_string(id) + " has a non-positive or non-finite mass");
      const Vec3 x{v[*cx], v[*cy], v[*cz]}, vel{at(cvx), at(cvy), at(cvz)}, w{at(cwx), at(cwy), at(cwz)};
      if (!std::isfinite(x.x + x.y + x.z + vel.x + vel.y + vel.z + w.x + w.y + w.z))
        fail("atom " + std::to_string(id) + " has a non-finite position or velocity");
      p.append({id, x, vel, w, d, mass, false});
    }
    out.particles = std::move(p);
    out.had_velocities = cvx && cvy && cvz;
    any_frame = true;
  }
  if (!any_frame) throw InputError(path + ": no frame in the dump file");
  // Ascending id, as a data file gives them.
  std::vector<uint32_t> order(out.particles.size());
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(),
            [&](uint32_t a, uint32_t b) { return out.particles.id[a] < out.particles.id[b]; });
  out.particles.permute(order);
  return out;
}

}  // namespace granpack
