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
  // Highest z at which a sphere at horizontal (x, y) touches a stored point (diameter d).
  double highest_touch(double x, double y, double d, double floor_z) const {
    double best = floor_z;
    const long cx = cell(x), cy = cell(y);
    for (long yy = cy - 1; yy <= cy + 1; ++yy)
      for (long xx = cx - 1; xx <= cx + 1; ++xx)
        for (long z = 0; z <= max_z_cell_; ++z) {
          auto it = cells_.find(key(xx, yy, z));
          if (it == cells_.end()) continue;
          for (const Sphere& s : it->second) {
            const Vec3& q = s.x;
            const double h2 = (q.x - x) * (q.x - x) + (q.y - y) * (q.y - y);
            if (h2 < d * d) best = std::max(best, q.z + std::sqrt(d * d - h2));
          }
        }
    return best;
  }
  void set_max_z(double z) { max_z_cell_ = cell(z) + 1; }

 private:
  long cell(double v) const { return static_cast<long>(std::floor(v / h_)); }
  static uint64_t key(long x, long y, long z) {
    return (static_cast<uint64_t>(x & 0x1FFFFF) << 42) | (static_cast<uint64_t>(y & 0x1FFFFF) << 21) |
           static_cast<uint64_t>(z & 0x1FFFFF);
  }
  double h_;
  long max_z_cell_ = 0;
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

std::vector<Vec3> deposit_rough_layer(double radius, double height, double d, const CounterRandom& rng) {
  PointGrid grid(d);
  grid.set_max_z(height + d);
  std::vector<Vec3> out;
  size_t misses = 0;
  // Each drop tries 16 spots within 0.6 d of its random point and keeps the lowest landing
  // height: a cheap stand-in for rolling into the nearest hollow, which fills the floor's
  // gaps. Stop when 2000 drops in a row land above the height: the layer is complete.
  for (uint32_t t = 0; misses < 2000; ++t) {
    double u[4];
    rng.uniform4(0, t, 0, u);
    const double r = radius * std::sqrt(u[0]);
    const double th = kTwoPi * u[1];
    double bx = r * std::cos(th), by = r * std::sin(th);
    double best = grid.highest_touch(bx, by, d, 0.5 * d);
    for (uint32_t c = 1; c <= 16; ++c) {
      double w[4];
      rng.uniform4(0, t, c, w);
      const double rr = 0.6 * d * std::sqrt(w[0]), a = kTwoPi * w[1];
      const double x = r * std::cos(th) + rr * std::cos(a), y = r * std::sin(th) + rr * std::sin(a);
      if (x * x + y * y > radius * radius) continue;
      const double z = grid.highest_touch(x, y, d, 0.5 * d);
      if (z < best) best = z, bx = x, by = y;
    }
    if (best > height - 0.5 * d) {
      ++misses;
      continue;
    }
    misses = 0;
    grid.add({bx, by, best}, d);
    out.push_back({bx, by, best});
  }
  return out;
}

}  // namespace granpack
