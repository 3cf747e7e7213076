#include "protocols/insertion.hpp"

#include <cmath>
#include <unordered_map>

namespace granpack {

namespace {

struct Sphere {
  Vec3 x;
  double d;
};

// Hash grid of spheres with cell size h (at least the largest diameter), for overlap
// queries.
class PointGrid {
 public:
  explicit PointGrid(double h) : h_(h) {}
  void add(const Vec3& x, double d) { cells_[key(cell(x.x), cell(x.y), cell(x.z))].push_back({x, d}); }
  // True when a sphere of diameter d at x would overlap a stored one.
  bool overlaps(const Vec3& x, double d) const {
    const long cx = cell(x.x), cy = cell(x.y), cz = cell(x.z);
    for (long z = cz - 1; z <= cz + 1; ++z)
      for (long y = cy - 1; y <= cy + 1; ++y)
        for (long xx = cx - 1; xx <= cx + 1; ++xx) {
          auto it = cells_.find(key(xx, y, z));
          if (it == cells_.end()) continue;
          for (const Sphere& q : it->second) {
            const double cut = 0.5 * (d + q.d);
            if (norm2(q.x - x) < cut * cut) return true;
          }
        }
    return false;
  }

 private:
  long cell(double v) const { return static_cast<long>(std::floor(v / h_)); }
  static uint64_t key(long x, long y, long z) {
    return (static_cast<uint64_t>(x & 0x1FFFFF) << 42) | (static_cast<uint64_t>(y & 0x1FFFFF) << 21) |
           static_cast<uint64_t>(z & 0x1FFFFF);
  }
  double h_;
  std::unordered_map<uint64_t, std::vector<Sphere>> cells_;
};

constexpr double kTwoPi = 6.283185307179586;

}  // namespace

std::vector<Vec3> place_random(const ParticleStore& existing, const CylinderRegion& region, size_t count, double d,
                               const CounterRandom& rng, uint64_t group, size_t max_tries) {
  double dmax = d;
  for (double e : existing.diameter) dmax = std::max(dmax, e);
  PointGrid existing_grid(dmax);
  for (size_t k = 0; k < existing.size(); ++k) {
    const Vec3& x = existing.position[k];
    if (x.z > region.zlo - dmax && x.z < region.zhi + dmax) existing_grid.add(x, existing.diameter[k]);
  }
  PointGrid placed_grid(d);
  std::vector<Vec3> out;
  out.reserve(count);
  for (size_t t = 0; t < max_tries && out.size() < count; ++t) {
    double u[4];
    rng.uniform4(group, static_cast<uint32_t>(t), 0, u);
    const double r = region.radius * std::sqrt(u[0]);
    const double th = kTwoPi * u[1];
    const Vec3 x{r * std::cos(th), r * std::sin(th), region.zlo + (region.zhi - region.zlo) * u[2]};
    if (existing_grid.overlaps(x, d) || placed_grid.overlaps(x, d)) continue;
    placed_grid.add(x, d);
    out.push_back(x);
  }
  return out;
}

}  // namespace granpack
