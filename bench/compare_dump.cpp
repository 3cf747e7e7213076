// Compares a granpack snapshot with a LAMMPS text dump of the same particles
// (columns: id x y z vx vy vz [omegax omegay omegaz]) and prints the largest differences.
//   granpack-compare-dump SNAPSHOT.h5 LAMMPS.dump
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "core/errors.hpp"
#include "core/snapshot.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s SNAPSHOT.h5 LAMMPS.dump\n", argv[0]);
    return 2;
  }
  try {
    const auto snap = granpack::read_snapshot(argv[1]);
    std::unordered_map<int64_t, size_t> index;
    for (size_t k = 0; k < snap.particles.size(); ++k) index.emplace(snap.particles.id[k], k);
    std::ifstream in(argv[2]);
    std::string line;
    bool atoms = false;
    double dx = 0, dv = 0, dw = 0, vmax = 0;
    size_t matched = 0;
    while (std::getline(in, line)) {
      if (line.rfind("ITEM: ATOMS", 0) == 0) {
        atoms = true;
        continue;
      }
      if (!atoms || line.rfind("ITEM", 0) == 0) continue;
      std::istringstream ss(line);
      int64_t id;
      double x[3], v[3], w[3] = {0, 0, 0};
      ss >> id >> x[0] >> x[1] >> x[2] >> v[0] >> v[1] >> v[2];
      ss >> w[0] >> w[1] >> w[2];
      auto it = index.find(id);
      if (it == index.end()) continue;
      ++matched;
      const auto& p = snap.particles;
      const size_t k = it->second;
      for (int c = 0; c < 3; ++c) {
        dx = std::max(dx, std::fabs(p.position[k][c] - x[c]));
        dv = std::max(dv, std::fabs(p.velocity[k][c] - v[c]));
        dw = std::max(dw, std::fabs(p.angular_velocity[k][c] - w[c]));
        vmax = std::max(vmax, std::fabs(v[c]));
      }
    }
    std::printf(
        "matched %zu of %zu particles\nmax |dx| = %.3e d\nmax |dv| = %.3e d/tau (max |v| = %.3e)\n"
        "max |dw| = %.3e 1/tau\n",
        matched, snap.particles.size(), dx, dv, vmax, dw);
    return matched == snap.particles.size() ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
}
