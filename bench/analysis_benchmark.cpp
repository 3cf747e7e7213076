// Times the analysis of a 200,000-particle snapshot: an FCC packing of touching unit
// spheres in a cylinder of radius 20 d with every contact listed and random forces.
//   granpack-analysis-benchmark [N]   -> prints particles, contacts and seconds
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <random>

#include "analysis/analyze.hpp"

using namespace granpack;

int main(int argc, char** argv) {
  const size_t target = argc > 1 ? std::strtoul(argv[1], nullptr, 10) : 200000;
  const double R = 20.0, a = std::sqrt(2.0);  // FCC cube edge for touching unit spheres
  Snapshot s;
  s.container_radius = R;
  std::mt19937 gen(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const Vec3 basis[4] = {{0, 0, 0}, {0.5, 0.5, 0}, {0.5, 0, 0.5}, {0, 0.5, 0.5}};
  std::map<std::tuple<long, long, long>, int64_t> at;  // position on the 2x-scaled grid -> id
  int64_t id = 1;
  const int n = static_cast<int>(R / a) + 1;
  for (int k = 0; s.particles.size() < target; ++k)
    for (int i = -n; i <= n; ++i)
      for (int j = -n; j <= n; ++j)
        for (const Vec3& b : basis) {
          const Vec3 x{(i + b.x) * a, (j + b.y) * a, 0.5 + (k + b.z) * a};
          if (std::hypot(x.x, x.y) > R - 0.5 || s.particles.size() >= target) continue;
          s.particles.append({id, x, {}, {}, 1.0, 1.0, false});
          at[{std::lround(2 * (i + b.x)), std::lround(2 * (j + b.y)), std::lround(2 * (k + b.z))}] = id++;
        }
  std::vector<Vec3> pos(id);
  for (size_t k = 0; k < s.particles.size(); ++k) pos[s.particles.id[k]] = s.particles.position[k];
  for (const auto& [key, p] : at) {
    const auto [i, j, k] = key;
    for (int di = -1; di <= 1; ++di)
      for (int dj = -1; dj <= 1; ++dj)
        for (int dk = -1; dk <= 1; ++dk) {
          if (std::abs(di) + std::abs(dj) + std::abs(dk) != 2) continue;  // the 12 FCC neighbours
          auto it = at.find({i + di, j + dj, k + dk});
          if (it == at.end() || it->second < p) continue;
          const Vec3 n = (pos[p] - pos[it->second]) * (1.0 / norm(pos[p] - pos[it->second]));
          const double f = -std::log(1.0 - u(gen));  // exponential force magnitudes
          s.contacts.push_back({p, it->second, f * n, {0.1 * f, 0, 0}, 0.5 * (pos[p] + pos[it->second]), {}});
        }
    if (pos[p].z < 0.6) s.contacts.push_back({p, kBaseId, {0, 0, 1.0}, {}, {pos[p].x, pos[p].y, 0.0}, {}});
  }
  analysis::Options o;
  o.plots = false;
  const auto t0 = std::chrono::steady_clock::now();
  const auto report = analysis::analyze({s}, o);
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("particles %zu contacts %zu analysis %.2f s (phi_bulk %.4f, n_c %.2f)\n", s.particles.size(),
              s.contacts.size(), sec, report["phi_bulk"].get<double>(), report["coordination_core"].get<double>());
  return 0;
}
