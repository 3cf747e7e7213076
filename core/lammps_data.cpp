#include "core/lammps_data.hpp"

#include <algorithm>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>

#include "core/errors.hpp"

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
  auto fail = [&](const std::string& what) {
    throw InputError(path + ":" + std::to_string(lineno) + ": " + what);
  };

  // Header: first line is a title (write_data puts the timestep there).
  std::getline(in, line);
  ++lineno;
  if (auto pos = line.find("timestep ="); pos != std::string::npos) out.timestep = std::atol(line.c_str() + pos + 10);

  long natoms = -1;
  std::map<int64_t, Atom> atoms;
  std::string section;
  bool have_velocities = false;
  std::map<int64_t, bool> velocity_seen;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string s = strip_comment(line);
    if (s.empty()) continue;
    if (std::isalpha(static_cast<unsigned char>(s[0]))) {
      // A section keyword.
      section = s.substr(0, s.find_first_of(" \t"));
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
        ss >> natoms;
        if (!ss || natoms < 0) fail("cannot read the atom count");
      }
      continue;
    }
    if (section == "Atoms") {
      int64_t id;
      int type;
      Atom a;
      ss >> id >> type >> a.diameter >> a.density >> a.x.x >> a.x.y >> a.x.z;
      if (!ss) fail("expected 'id type diameter density x y z [ix iy iz]', found '" + s + "'");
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
    throw InputError(path + ": the Velocities section has " + std::to_string(velocity_seen.size()) +
                     " lines for " + std::to_string(natoms) + " atoms");

  for (const auto& [id, a] : atoms) {
    // LAMMPS: rmass = 4/3 pi r^3 density.
    const double r = 0.5 * a.diameter;
    const double mass = 4.0 * M_PI / 3.0 * r * r * r * a.density;
    out.particles.append({id, a.x, a.v, a.w, a.diameter, mass, false});
  }
  out.had_velocities = have_velocities;
  return out;
}

}  // namespace granpack
