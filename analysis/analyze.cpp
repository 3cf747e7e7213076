#include "analysis/analyze.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numeric>
#include <optional>
#include <unordered_map>

#include "analysis/fits.hpp"
#include "analysis/geometry.hpp"
#include "core/container.hpp"
#include "core/errors.hpp"

namespace granpack::analysis {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Scene {
  double R = 0;
  double g = 1;
  double mu = 0.5, mu_wall = 0.5;
  // Where the measured pack begins: the top of the frozen layer (rough base), a hopper's
  // cone top (the profiles, fits and shells are those of the cylinder above it), or 0.
  double base = 0.0;
  double density = 0;  // particle material density
  Container box;       // the shape, for the volumes of slabs that reach into a cone

  // The container's interior between heights z1 and z1 + dz (a cylinder's, or a cone's
  // frustum below cone_top).
  double interior_volume(double z1, double dz) const {
    if (!box.is_hopper() || z1 >= box.cone_top) return kPi * R * R * dz;
    const double z2 = z1 + dz, split = std::min(box.cone_top, z2);
    auto frustum = [&](double a, double b) {
      const double ra = std::max(0.0, box.radius_at(a)), rb = std::max(0.0, box.radius_at(b));
      return kPi * (b - a) * (ra * ra + ra * rb + rb * rb) / 3.0;
    };
    return frustum(z1, split) + kPi * R * R * (z2 - split);
  }
};

// The campaign of a snapshot without what differs between the seeds of one case.
json case_of(const Snapshot& s) {
  if (s.campaign.empty()) return json();
  json c = json::parse(s.campaign, nullptr, false);
  if (c.is_discarded() || !c.is_object()) return json();
  for (const char* k : {"seed", "name", "output"}) c.erase(k);
  return c;
}

// Beyond what a campaign can make (container.radius <= 1e4 d, pour heights <= 1e6 d).
constexpr double kMaxAnalysisRadius = 1.0e4;
constexpr double kMaxAnalysisHeight = 1.0e7;

// Refuses what cannot be measured: non-finite positions, velocities or contact forces,
// wall contact points off the walls, diameters or
// masses that are not positive, snapshots of different cases pooled together.
void check_snapshots(const std::vector<Snapshot>& snaps) {
  const json first = case_of(snaps[0]);
  for (size_t n = 0; n < snaps.size(); ++n) {
    const auto& p = snaps[n].particles;
    for (size_t k = 0; k < p.size(); ++k) {
      const Vec3 x = p.position[k], v = p.velocity[k];
      if (!std::isfinite(x.x) || !std::isfinite(x.y) || !std::isfinite(x.z) || !std::isfinite(v.x) ||
          !std::isfinite(v.y) || !std::isfinite(v.z))
        throw InputError("analysis: snapshot " + std::to_string(n + 1) + ": particle id " + std::to_string(p.id[k]) +
                         " has a non-finite position or velocity");
      if (!(p.diameter[k] > 0.0) || !(p.mass[k] > 0.0) || !std::isfinite(p.diameter[k]) || !std::isfinite(p.mass[k]))
        throw InputError("analysis: snapshot " + std::to_string(n + 1) + ": particle id " + std::to_string(p.id[k]) +
                         " has diameter " + std::to_string(p.diameter[k]) + " and mass " + std::to_string(p.mass[k]) +
                         " (both must be > 0)");
      // Inside the container (a run stops when a particle leaves it) and below any height a
      // campaign can reach: the profiles are binned over the heights they find.
      const double R = snaps[n].container_radius, d = p.diameter[k];
      if (std::hypot(x.x, x.y) > R + d || x.z < -d || x.z > kMaxAnalysisHeight)
        throw InputError("analysis: snapshot " + std::to_string(n + 1) + ": particle id " + std::to_string(p.id[k]) +
                         " at (" + std::to_string(x.x) + ", " + std::to_string(x.y) + ", " + std::to_string(x.z) +
                         ") lies outside the container (radius " + std::to_string(R) + ", base z = 0, heights up to " +
                         std::to_string(kMaxAnalysisHeight) + ")");
    }
    // Contacts: finite forces, and a wall's contact point (the branch vector's end in the
    // stress) on the container's walls, as the particles are.
    double dmax = 0.0;
    for (double d : p.diameter) dmax = std::max(dmax, d);
    for (const auto& c : snaps[n].contacts) {
      const Vec3 f = c.force_normal + c.force_tangential, x = c.point;
      const bool finite = std::isfinite(f.x) && std::isfinite(f.y) && std::isfinite(f.z);
      const bool on_walls = c.j >= 0 || (std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.z) &&
                                         std::hypot(x.x, x.y) <= snaps[n].container_radius + dmax && x.z >= -dmax &&
                                         x.z <= kMaxAnalysisHeight);
      if (!finite || !on_walls)
        throw InputError("analysis: snapshot " + std::to_string(n + 1) + ": the contact of particle id " +
                         std::to_string(c.i) + " with " + std::to_string(c.j) +
                         (finite ? " has its wall contact point outside the container" : " has a non-finite force"));
    }
    if (n > 0 && !first.is_null() && case_of(snaps[n]) != first)
      throw InputError("analysis: snapshot " + std::to_string(n + 1) +
                       " comes from a different campaign than the first (only the seed may differ between "
                       "snapshots averaged together)");
  }
}

Scene scene_of(const std::vector<Snapshot>& snaps) {
  if (snaps.empty()) throw InputError("analysis: no snapshot given");
  Scene sc;
  sc.R = snaps[0].container_radius;
  if (!(sc.R > 0.0)) throw InputError("analysis: the snapshot has no container (container_radius = 0)");
  sc.box.radius = sc.R;
  if (snaps[0].hopper) {
    sc.box.shape = ContainerShape::hopper;
    sc.box.hopper_half_angle = snaps[0].hopper_half_angle;
    sc.box.cone_top = snaps[0].cone_top;
    sc.box.outlet_diameter = snaps[0].outlet_diameter;
    if (!(sc.box.hopper_half_angle > 0.0 && sc.box.hopper_half_angle < 90.0) || !(sc.box.cone_top > 0.0) ||
        !(sc.box.cone_top <= kMaxAnalysisHeight) || !(sc.box.radius_at(0.0) > 0.0))
      throw InputError("analysis: the snapshot's hopper has half-angle " + std::to_string(sc.box.hopper_half_angle) +
                       " and cone top " + std::to_string(sc.box.cone_top) +
                       " (expected an angle in (0, 90) degrees and a cone top in (0, 1e7] d whose cone still has a "
                       "radius at the base)");
    sc.base = sc.box.cone_top;  // the pack is measured in the cylinder above the cone
  }
  if (!(sc.R <= kMaxAnalysisRadius))
    throw InputError("analysis: container_radius " + std::to_string(sc.R) + " is beyond any campaign's (at most " +
                     std::to_string(kMaxAnalysisRadius) + ")");
  sc.g = snaps[0].gravity;
  sc.mu = snaps[0].mu;
  sc.mu_wall = snaps[0].mu_wall;
  for (const auto& s : snaps)
    if (s.container_radius != sc.R || s.hopper != snaps[0].hopper || s.cone_top != snaps[0].cone_top ||
        s.hopper_half_angle != snaps[0].hopper_half_angle)
      throw InputError("analysis: snapshots of different containers cannot be averaged");
  check_snapshots(snaps);
  // Base height: the top of the frozen layer (rough base) where it is higher.
  for (const auto& s : snaps)
    for (size_t k = 0; k < s.particles.size(); ++k)
      if (s.particles.is_frozen(k))
        sc.base = std::max(sc.base, s.particles.position[k].z + 0.5 * s.particles.diameter[k]);
  // Material density from the first mobile particle.
  const auto& p = snaps[0].particles;
  for (size_t k = 0; k < p.size(); ++k)
    if (!p.is_frozen(k)) {
      sc.density = p.mass[k] / (kPi / 6.0 * std::pow(p.diameter[k], 3));
      break;
    }
  return sc;
}

// Packing fraction of mobile particles in horizontal slabs of the whole cross-section.
std::vector<double> vertical_profile(const std::vector<Snapshot>& snaps, const Scene& sc, double dz, size_t nslab) {
  std::vector<double> vol(nslab, 0.0);
  for (const auto& s : snaps) {
    const auto& p = s.particles;
    for (size_t k = 0; k < p.size(); ++k) {
      if (p.is_frozen(k)) continue;
      const double a = 0.5 * p.diameter[k], zc = p.position[k].z;
      const auto lo = static_cast<long>(std::floor((zc - a) / dz)), hi = static_cast<long>(std::floor((zc + a) / dz));
      for (long b = std::max(0L, lo); b <= hi && b < static_cast<long>(nslab); ++b)
        vol[b] += sphere_slab_volume(a, zc, b * dz, (b + 1) * dz);
    }
  }
  for (size_t b = 0; b < nslab; ++b)
    vol[b] /= sc.interior_volume(static_cast<double>(b) * dz, dz) * static_cast<double>(snaps.size());
  return vol;
}

}  // namespace

double packing_fraction_in_cylinder(const Snapshot& s, double radius, double z1, double z2) {
  const auto& p = s.particles;
  std::vector<double> part(p.size(), 0.0);
  tbb::parallel_for(size_t{0}, p.size(), [&](size_t k) {
    if (p.is_frozen(k)) return;
    const double a = 0.5 * p.diameter[k];
    const Vec3 x = p.position[k];
    if (x.z + a < z1 || x.z - a > z2 || std::hypot(x.x, x.y) - a > radius) return;
    part[k] = sphere_cylinder_volume(a, std::hypot(x.x, x.y), x.z, radius, z1, z2);
  });
  double vol = 0.0;
  for (double v : part) vol += v;  // in storage order: the same sum whatever the threads
  return vol / (kPi * radius * radius * (z2 - z1));
}

double packing_fraction_between(const Snapshot& s, double z1, double z2) {
  double vol = 0.0;
  const auto& p = s.particles;
  for (size_t k = 0; k < p.size(); ++k)
    if (!p.is_frozen(k)) vol += sphere_slab_volume(0.5 * p.diameter[k], p.position[k].z, z1, z2);
  return vol / (kPi * s.container_radius * s.container_radius * (z2 - z1));
}

StressProfile stress_profile(const std::vector<Snapshot>& snaps, double dz, double base) {
  // sigma_zz of a slab = (sum over contacts of f_z l_z times the part of the branch vector
  // inside the slab, plus sum of m v_z^2 of the centres inside) / slab volume.
  double zmax = 0.0;
  for (const auto& s : snaps)
    for (const auto& x : s.particles.position) zmax = std::max(zmax, x.z);
  const size_t n = static_cast<size_t>(std::ceil((zmax + 1.0) / dz));
  std::vector<double> sum(n, 0.0);
  auto add_branch = [&](double z_from, double z_to, double fz_lz) {
    const double lo = std::min(z_from, z_to), hi = std::max(z_from, z_to);
    if (hi - lo < 1e-12) {
      const auto b = static_cast<long>(std::floor(lo / dz));
      if (b >= 0 && b < static_cast<long>(n)) sum[b] += fz_lz;
      return;
    }
    for (long b = std::max(0L, static_cast<long>(std::floor(lo / dz)));
         b <= static_cast<long>(std::floor(hi / dz)) && b < static_cast<long>(n); ++b) {
      const double part = std::min(hi, (b + 1) * dz) - std::max(lo, b * dz);
      if (part > 0) sum[b] += fz_lz * part / (hi - lo);
    }
  };
  double R = 0;
  for (const auto& s : snaps) {
    R = s.container_radius;
    std::unordered_map<int64_t, size_t> index;
    const auto& p = s.particles;
    for (size_t k = 0; k < p.size(); ++k) index.emplace(p.id[k], k);
    for (const auto& c : s.contacts) {
      const auto ii = index.find(c.i);
      if (ii == index.end()) continue;
      const Vec3 xi = p.position[ii->second];
      const Vec3 f = c.force_normal + c.force_tangential;
      Vec3 xj;
      if (c.j >= 0) {
        const auto jj = index.find(c.j);
        if (jj == index.end()) continue;
        xj = p.position[jj->second];
      } else {
        xj = c.point;  // wall: branch from the contact point
      }
      add_branch(xj.z, xi.z, f.z * (xi.z - xj.z));
    }
    for (size_t k = 0; k < p.size(); ++k) {
      if (p.is_frozen(k)) continue;
      const auto b = static_cast<long>(std::floor(p.position[k].z / dz));
      if (b >= 0 && b < static_cast<long>(n)) sum[b] += p.mass[k] * p.velocity[k].z * p.velocity[k].z;
    }
  }
  StressProfile out;
  const double vol = kPi * R * R * dz * static_cast<double>(snaps.size());
  for (size_t b = 0; b < n; ++b) {
    const double zc = (b + 0.5) * dz;
    if (zc < base) continue;
    out.z.push_back(zc);
    out.sigma.push_back(sum[b] / vol);
  }
  return out;
}

namespace {

json histogram(const std::vector<double>& values, double width, double max_x, bool by_max) {
  const size_t nb = static_cast<size_t>(std::ceil(max_x / width));
  std::vector<double> count(nb, 0.0);
  for (double v : values) {
    const double bin = std::max(0.0, v) / width;
    if (bin < static_cast<double>(nb))
      count[static_cast<size_t>(bin)] += 1.0;  // values past max_x (or NaN)
                                               // stay in the normalization only
  }
  std::vector<double> x(nb), p(nb);
  double norm = 0.0;
  if (by_max)
    norm = *std::max_element(count.begin(), count.end());
  else
    norm = static_cast<double>(values.size()) * width;
  for (size_t b = 0; b < nb; ++b) {
    x[b] = (b + 0.5) * width;
    p[b] = norm > 0 ? count[b] / norm : 0.0;
  }
  return {{"x", x}, {"p", p}};
}

json force_distribution(const std::vector<double>& fn, const std::vector<double>& ft) {
  auto normalized = [](std::vector<double> v) {
    const double mean = v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
    if (mean > 0)
      for (auto& x : v) x /= mean;
    return std::make_pair(v, mean);
  };
  auto [n, mean_n] = normalized(fn);
  auto [t, mean_t] = normalized(ft);
  json out = {{"count", fn.size()}, {"mean_fn", mean_n}, {"mean_ft", mean_t}};
  out["fn"] = histogram(n, 0.1, 8.0, false);
  out["ft"] = mean_t > 0 ? histogram(t, 0.1, 8.0, false) : json{{"x", json::array()}, {"p", json::array()}};
  return out;
}

json zeta_distribution(const std::vector<double>& z) {
  json h = z.empty() ? json{{"x", json::array()}, {"p", json::array()}} : histogram(z, 0.02, 1.02, true);
  // No contact in the region: no fraction (null), not a fraction of zero.
  h["fraction_near_one"] =
      z.empty() ? json(nullptr)
                : json(static_cast<double>(std::count_if(z.begin(), z.end(), [](double v) { return v >= 0.99; })) /
                       static_cast<double>(z.size()));
  h["count"] = z.size();
  return h;
}

}  // namespace

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

json number_or_null(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }
json number_or_null(const std::optional<double>& v) { return v ? number_or_null(*v) : json(nullptr); }

// --- the pack: height, bulk region, packing fractions ---------------------------------

struct PackShape {
  double height = 0.0;  // where phi(z) falls to half its bulk value
  double bulk_lo = 0.0, bulk_hi = 0.0;
  std::vector<double> z, phi;  // phi(z) of the whole cross-section
  size_t mobile = 0;           // over all snapshots
};

PackShape pack_shape(const std::vector<Snapshot>& snaps, const Scene& sc, const Options& opt) {
  PackShape out;
  double zmax = 0.0;
  for (const auto& s : snaps)
    for (size_t k = 0; k < s.particles.size(); ++k)
      if (!s.particles.is_frozen(k)) {
        ++out.mobile;
        zmax = std::max(zmax, s.particles.position[k].z + 0.5 * s.particles.diameter[k]);
      }
  if (out.mobile == 0) throw InputError("analysis: the snapshot holds no mobile particle");
  const double dzv = 0.5;
  const size_t nslab = static_cast<size_t>(std::ceil(zmax / dzv)) + 1;
  if (nslab > 100000000)
    throw InputError("analysis: the pack is " + std::to_string(zmax) + " d high: too high to profile");
  const auto phi_z = vertical_profile(snaps, sc, dzv, nslab);
  auto mean_between = [&](double z1, double z2) {
    double sum = 0;
    int c = 0;
    for (size_t b = 0; b < nslab; ++b) {
      const double zc = (b + 0.5) * dzv;
      if (zc >= z1 && zc <= z2) sum += phi_z[b], ++c;
    }
    return c ? sum / c : 0.0;
  };
  // First estimate of the bulk: the middle half of the height below which 90 % of the
  // centres lie (a few spheres thrown high, or still bouncing, do not stretch it).
  std::vector<double> zs;
  for (const auto& s : snaps)
    for (size_t k = 0; k < s.particles.size(); ++k)
      if (!s.particles.is_frozen(k)) zs.push_back(s.particles.position[k].z);
  const auto at90 = zs.begin() + static_cast<std::ptrdiff_t>(0.9 * static_cast<double>(zs.size() - 1));
  std::nth_element(zs.begin(), at90, zs.end());
  const double z90 = std::max(*at90, sc.base + 1.0);
  const double guess = mean_between(sc.base + 0.25 * (z90 - sc.base), sc.base + 0.75 * (z90 - sc.base));
  out.height = zmax;
  for (size_t b = nslab; b-- > 0;)
    if (phi_z[b] >= 0.5 * guess) {
      const double z_hi = (b + 1.5) * dzv, z_lo = (b + 0.5) * dzv;
      const double p_hi = b + 1 < nslab ? phi_z[b + 1] : 0.0;
      out.height = z_lo + (phi_z[b] - 0.5 * guess) / std::max(1e-12, phi_z[b] - p_hi) * (z_hi - z_lo);
      break;
    }
  out.bulk_lo = sc.base + opt.surface_margin;
  out.bulk_hi = out.height - opt.surface_margin;
  if (out.bulk_hi - out.bulk_lo < 2.0) {  // a shallow pack: take its middle third
    out.bulk_lo = sc.base + (out.height - sc.base) / 3.0;
    out.bulk_hi = sc.base + 2.0 * (out.height - sc.base) / 3.0;
  }
  for (size_t b = 0; b < nslab; ++b) out.z.push_back((b + 0.5) * dzv), out.phi.push_back(phi_z[b]);
  return out;
}

// The core: more than core_margin from the side wall; in a container narrower than
// 10 d (twice the margin), the inner half of the radius.
double core_radius(const Scene& sc, const Options& opt) { return sc.R - std::min(opt.core_margin, 0.5 * sc.R); }

struct RadialProfile {
  std::vector<double> r, phi;
};

RadialProfile radial_profile(const std::vector<Snapshot>& snaps, const Scene& sc, double shell, double z1, double z2) {
  const size_t nsh = static_cast<size_t>(std::ceil(sc.R / shell));
  std::vector<double> vol(nsh + 1, 0.0);
  for (const auto& s : snaps) {
    const auto& p = s.particles;
    std::vector<std::vector<double>> part(p.size());
    tbb::parallel_for(size_t{0}, p.size(), [&](size_t k) {
      if (p.is_frozen(k)) return;
      const double a = 0.5 * p.diameter[k];
      const Vec3 x = p.position[k];
      if (x.z + a < z1 || x.z - a > z2) return;
      const double rho = std::hypot(x.x, x.y);
      const long first = std::max(0L, static_cast<long>(std::floor((rho - a) / shell)));
      const long last = std::min(static_cast<long>(nsh) - 1, static_cast<long>(std::floor((rho + a) / shell)));
      std::vector<double> v(nsh + 1, 0.0);
      double inner = sphere_cylinder_volume(a, rho, x.z, first * shell, z1, z2);
      for (long b = first; b <= last; ++b) {
        const double outer = sphere_cylinder_volume(a, rho, x.z, (b + 1) * shell, z1, z2);
        v[b] = outer - inner;
        inner = outer;
      }
      part[k] = std::move(v);
    });
    for (const auto& v : part)
      for (size_t b = 0; b < v.size(); ++b) vol[b] += v[b];
  }
  RadialProfile out;
  for (size_t b = 0; b < nsh; ++b) {
    const double r1 = b * shell, r2 = std::min(sc.R, (b + 1) * shell);
    const double shell_vol = kPi * (r2 * r2 - r1 * r1) * (z2 - z1) * static_cast<double>(snaps.size());
    out.r.push_back(0.5 * (r1 + r2));
    out.phi.push_back(vol[b] / shell_vol);
  }
  return out;
}

// --- contacts: coordination and the force balance ---------------------------------------

struct Coordination {
  double mean = 0, mean_no_rattlers = 0, rattler_fraction = 0, particles = 0;
};

Coordination core_coordination(const std::vector<Snapshot>& snaps, double r_core, double z1, double z2) {
  double contacts_sum = 0, particles_sum = 0, nr_contacts = 0, nr_particles = 0;
  for (const auto& s : snaps) {
    const auto& p = s.particles;
    std::unordered_map<int64_t, int> count;
    for (const auto& c : s.contacts) {
      ++count[c.i];
      if (c.j >= 0) ++count[c.j];
    }
    for (size_t k = 0; k < p.size(); ++k) {
      if (p.is_frozen(k)) continue;
      const Vec3 x = p.position[k];
      if (std::hypot(x.x, x.y) > r_core || x.z < z1 || x.z > z2) continue;
      const auto it = count.find(p.id[k]);
      const int n = it == count.end() ? 0 : it->second;
      contacts_sum += n;
      particles_sum += 1;
      if (n >= 2) nr_contacts += n, nr_particles += 1;  // rattlers: fewer than two contacts
    }
  }
  Coordination c;
  c.mean = particles_sum > 0 ? contacts_sum / particles_sum : 0.0;
  c.mean_no_rattlers = nr_particles > 0 ? nr_contacts / nr_particles : 0.0;
  c.rattler_fraction = particles_sum > 0 ? 1.0 - nr_particles / particles_sum : 0.0;
  c.particles = particles_sum / static_cast<double>(snaps.size());
  return c;
}

struct ForceBalance {
  double weight = 0, base = 0, wall = 0, cone = 0;  // cone: a hopper's
  double residual() const { return weight > 0 ? (weight - base - wall - cone) / weight : 0.0; }
};

ForceBalance force_balance(const std::vector<Snapshot>& snaps) {
  ForceBalance fb;
  for (const auto& s : snaps) {
    const auto& p = s.particles;
    std::unordered_map<int64_t, size_t> index;
    for (size_t k = 0; k < p.size(); ++k) index.emplace(p.id[k], k);
    for (size_t k = 0; k < p.size(); ++k)
      if (!p.is_frozen(k)) fb.weight += p.mass[k] * s.gravity;
    for (const auto& c : s.contacts) {
      const auto ii = index.find(c.i);
      if (ii == index.end()) continue;
      const double fz = c.force_normal.z + c.force_tangential.z;
      const bool i_frozen = p.is_frozen(ii->second);
      if (c.j == kBaseId)
        fb.base += fz;
      else if (c.j == kSideWallId)
        fb.wall += fz;
      else if (c.j == kConeId)
        fb.cone += fz;
      else if (c.j >= 0) {
        const auto jj = index.find(c.j);
        if (jj == index.end()) continue;
        const bool j_frozen = p.is_frozen(jj->second);
        if (i_frozen && !j_frozen)
          fb.base -= fz;  // force on the mobile j
        else if (j_frozen && !i_frozen)
          fb.base += fz;
      }
    }
  }
  const double n = static_cast<double>(snaps.size());
  fb.weight /= n, fb.base /= n, fb.wall /= n, fb.cone /= n;
  return fb;
}

// --- the stress profile and its fits --------------------------------------------------------

Profile fitted_part(const StressProfile& sp, double z_from, double height) {
  Profile prof;
  for (size_t k = 0; k < sp.z.size(); ++k)
    if (sp.z[k] >= z_from && sp.z[k] <= height) {
      prof.h.push_back(height - sp.z[k]);
      prof.sigma.push_back(sp.sigma[k]);
    }
  return prof;
}

// The depth-independent stress: the mean over the deepest quarter of the fitted data,
// with its standard error, and the slope of sigma(h) there (is it depth-independent?).
struct Saturation {
  double sigma = 0, error = kNaN, slope = 0;
};

Saturation saturation_of(const Profile& prof) {
  std::vector<size_t> order(prof.h.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return prof.h[a] > prof.h[b]; });
  const size_t q = std::max<size_t>(2, order.size() / 4);
  Saturation s;
  double mh = 0, ss = 0;
  for (size_t k = 0; k < q; ++k) s.sigma += prof.sigma[order[k]], mh += prof.h[order[k]];
  s.sigma /= static_cast<double>(q), mh /= static_cast<double>(q);
  double sxy = 0, sxx = 0;
  for (size_t k = 0; k < q; ++k) {
    const double dh = prof.h[order[k]] - mh, ds = prof.sigma[order[k]] - s.sigma;
    sxy += dh * ds, sxx += dh * dh, ss += ds * ds;
  }
  s.slope = sxx > 0 ? sxy / sxx : 0.0;
  if (q > 1) s.error = std::sqrt(ss / static_cast<double>(q - 1) / static_cast<double>(q));
  return s;
}

struct StressFits {
  bool fitted = false;
  std::string note;      // why not, or why the fits are not to be trusted
  double depth_max = 0;  // deepest fitted slab
  double rho_g = 0, base_region = 0;
  bool base_region_from_data = true;
  size_t points = 0;
  Saturation sat;
  bool saturated = false;
  JanssenFit janssen{};
  ModifiedJanssenFit modified{};
  VanelClementFit vanel{};
};

StressFits fit_stress(const StressProfile& sp, const Scene& sc, double height, double rho_g, const Options& opt) {
  StressFits f;
  f.rho_g = rho_g;
  f.base_region_from_data = !opt.bottom_exclusion;
  f.base_region = opt.bottom_exclusion ? *opt.bottom_exclusion : base_region_height(sp, sc.base, height, rho_g);
  const Profile prof = fitted_part(sp, sc.base + f.base_region, height);
  f.points = prof.h.size();
  if (prof.h.size() < 6 || rho_g <= 0) {
    f.note = "too few slabs above the base region for the fits (pack too shallow)";
    return f;
  }
  f.fitted = true;
  f.depth_max = *std::max_element(prof.h.begin(), prof.h.end());
  f.sat = saturation_of(prof);
  // Is there a depth-independent region at all? The slope of sigma(h) over the deepest
  // quarter against the hydrostatic slope rho g: a shallow pack is still hydrostatic there.
  f.saturated = f.sat.slope < 0.25 * rho_g;
  if (!f.saturated)
    f.note = "the stress still grows with depth in the deepest fitted slabs (slope " +
             std::to_string(f.sat.slope / rho_g) + " rho g): the deepest slabs are not yet depth-independent";
  f.janssen = fit_janssen(prof, rho_g, f.sat.sigma);
  f.modified = fit_modified_janssen(prof, rho_g, f.sat.sigma);
  f.vanel = fit_vanel_clement(prof, rho_g, f.sat.sigma);
  return f;
}

// "37 %"; any ratio, however large (a wild fit's error is 1e13 times its value).
std::string percent_text(double ratio) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.0f %%", 100.0 * ratio);
  return buf;
}

// Why a fitted length cannot be trusted, or "" when it can.
// A length is trusted when the fit converged, its standard error is at most half of it,
// and the fitted depths reach at least one decay length past the hydrostatic part (the
// data show the bend towards saturation rather than an extrapolation of it). Whether the
// deepest slabs are already depth-independent is reported apart (`saturated`).
std::string distrust(const StressFits& f, bool converged, const Estimate& l, double a = 0.0) {
  if (!converged) return "the least-squares fit did not converge";
  if (!std::isfinite(l.error)) return "the data do not determine l (singular covariance)";
  if (l.error > 0.5 * l.value)
    return "l is poorly determined (standard error " + percent_text(l.error / l.value) + " of it)";
  if (f.depth_max - a < l.value)
    return "the fitted depths end " + std::to_string(f.depth_max - a) +
           " d past the hydrostatic part, less than l = " + std::to_string(l.value) +
           " d: the saturation is extrapolated, not measured";
  return "";
}

// One fit's entry: its parameters (the first is the length l) with their errors, kappa
// from l (with mu_w and with min(mu, mu_w)), chi2, `trusted`; when `why` says the fit is
// not to be trusted, the parameters are null, with the reason and the raw numbers.
json fit_entry(const std::vector<std::pair<std::string, Estimate>>& params, double chi2, const std::string& why,
               const Scene& sc) {
  const bool trusted = why.empty();
  auto shown = [&](double v) { return trusted ? number_or_null(v) : json(nullptr); };
  const Estimate& l = params.front().second;
  auto kappa = [&](double mu) { return mu > 0 && l.value > 0 ? sc.R / (2.0 * mu * l.value) : kNaN; };
  json j, estimate;
  for (const auto& [name, e] : params) {
    j[name] = shown(e.value);
    j[name + "_error"] = shown(e.error);
    estimate[name] = e.value;
  }
  j["kappa"] = shown(kappa(sc.mu_wall));
  j["kappa_error"] = shown(kappa(sc.mu_wall) * l.error / l.value);
  j["kappa_mu_eff"] = shown(kappa(std::min(sc.mu, sc.mu_wall)));
  j["chi2"] = chi2;
  j["trusted"] = trusted;
  if (!trusted) j["reason"] = why, j["estimate"] = estimate;
  return j;
}

// Which fits can be trusted ("" where one can, else why not) and where the stress
// saturates, decided once from the fits: the report and the mobilization's regions read
// the same verdicts.
struct FitVerdicts {
  std::string janssen, modified_janssen, vanel_clement;
  std::optional<double> saturation_depth;        // where the fitted curve reaches 95 % of its asymptote
  std::optional<double> depth_independent_from;  // 90 %: where P(zeta) is measured
  std::string saturation_from;                   // the fit that places them
};

FitVerdicts judge_fits(const StressFits& f) {
  FitVerdicts v;
  if (!f.fitted) {
    v.janssen = v.modified_janssen = v.vanel_clement = f.note;
    return v;
  }
  // Janssen's length is the asymptote itself, and so is the modified form's lbar: only a
  // depth-independent bottom measures them.
  v.janssen = f.saturated ? distrust(f, true, {f.janssen.l, f.sat.error / f.rho_g}) : f.note;
  v.modified_janssen = f.saturated ? distrust(f, f.modified.converged, f.modified.l) : f.note;
  v.vanel_clement = distrust(f, f.vanel.converged, f.vanel.l, f.vanel.a.value);
  // The Vanel-Clement form needs no asymptote from the data, so it is used first.
  if (v.vanel_clement.empty()) {
    const double a = f.vanel.a.value, l = f.vanel.l.value;
    // rho g l exp(-(h - a)/l) = (1 - q) rho g (a + l)
    auto depth = [&](double q) { return a + l * std::max(0.0, std::log(l / ((1.0 - q) * (a + l)))); };
    v.saturation_depth = depth(0.95), v.depth_independent_from = depth(0.90), v.saturation_from = "vanel_clement";
  } else if (v.modified_janssen.empty()) {
    v.saturation_depth = f.modified.l.value * std::log(20.0);
    v.depth_independent_from = f.modified.l.value * std::log(10.0);
    v.saturation_from = "modified_janssen";
  }
  return v;
}

json fits_json(const StressFits& f, const FitVerdicts& verdicts, const Scene& sc) {
  json fits;
  fits["base_region_height"] = f.base_region;
  fits["base_region_from"] = f.base_region_from_data ? "profile" : "bottom_exclusion";
  fits["bottom_exclusion"] = f.base_region;
  fits["fitted_points"] = f.points;
  if (!f.fitted) {
    fits["note"] = f.note;
    for (const char* k : {"janssen", "modified_janssen", "vanel_clement"})
      fits[k] = {{"l", nullptr}, {"kappa", nullptr}, {"chi2", nullptr}, {"trusted", false}, {"reason", f.note}};
    fits["saturation_depth"] = nullptr;
    fits["saturation_depth_over_R"] = nullptr;
    fits["depth_independent_from"] = nullptr;
    fits["saturated"] = false;
    return fits;
  }
  fits["rho_g"] = f.rho_g;
  fits["rho_from"] = "phi_section";
  fits["sigma_saturation"] = f.sat.sigma;
  fits["sigma_saturation_error"] = number_or_null(f.sat.error);
  fits["deep_slope_over_rho_g"] = f.sat.slope / f.rho_g;
  fits["saturated"] = f.saturated;
  if (!f.note.empty()) fits["note"] = f.note;
  // Janssen: l = lbar, from the asymptote, whose error it carries.
  fits["janssen"] = fit_entry({{"l", {f.janssen.l, f.sat.error / f.rho_g}}}, f.janssen.chi2, verdicts.janssen, sc);
  const auto& m = f.modified;
  fits["modified_janssen"] =
      fit_entry({{"l", m.l}, {"lbar", {m.lbar, f.sat.error / f.rho_g}}}, m.chi2, verdicts.modified_janssen, sc);
  const auto& v = f.vanel;
  fits["vanel_clement"] = fit_entry({{"l", v.l}, {"a", v.a}}, v.chi2, verdicts.vanel_clement, sc);
  fits["vanel_clement"]["a_at_bound"] = v.a_at_bound;
  // Where the stress saturates: 95 % of the fitted curve's asymptote (the depth-independent
  // region, where P(zeta) is measured, from 90 %).
  const std::optional<double> h95 = verdicts.saturation_depth, h90 = verdicts.depth_independent_from;
  const std::string& from = verdicts.saturation_from;
  fits["saturation_depth"] = number_or_null(h95);
  fits["saturation_depth_over_R"] = h95 ? json(*h95 / sc.R) : json(nullptr);
  fits["saturation_from"] = h95 ? json(from) : json(nullptr);
  fits["saturation_beyond_data"] = h95 ? json(*h95 > f.depth_max) : json(nullptr);
  fits["depth_independent_from"] = number_or_null(h90);
  return fits;
}

// --- contact forces and mobilization ---------------------------------------------------------

// Depth ranges of the two regions where P(zeta) is measured, each empty with a reason
// when the fits do not define it.
struct ZetaRegions {
  std::optional<double> saturated_min;                     // depth below which the stress is saturated
  std::optional<double> hydrostatic_min, hydrostatic_max;  // below the loose surface, above a
  double base_top = 0;                                     // z above which contacts count (above the base region)
  std::string saturated_reason, hydrostatic_reason;
};

ZetaRegions zeta_regions(const StressFits& f, const FitVerdicts& verdicts, const Scene& sc, const Options& opt) {
  ZetaRegions z;
  z.base_top = sc.base + f.base_region;
  const std::optional<double>& from = verdicts.depth_independent_from;
  if (from && std::isfinite(*from))
    z.saturated_min = *from;
  else
    z.saturated_reason = "no trusted fit to say where the stress is depth-independent";
  if (verdicts.vanel_clement.empty() && std::isfinite(f.vanel.a.value)) {
    const double a = f.vanel.a.value;
    if (a > opt.loose_surface) {
      z.hydrostatic_min = opt.loose_surface;
      z.hydrostatic_max = a;
    } else {
      z.hydrostatic_reason = "the Vanel-Clement depth a = " + std::to_string(a) +
                             " d lies within the loose surface layer (" + std::to_string(opt.loose_surface) + " d)";
    }
  } else {
    z.hydrostatic_reason = "no trusted Vanel-Clement fit to define the hydrostatic region";
  }
  return z;
}

// The contacts of the snapshots sorted into populations (the bulk, the side wall, the
// base or the frozen particles of a rough base, a hopper's cone), each with its forces
// and its mobilization zeta = |F_t| / (mu |F_n|) in the saturated and hydrostatic regions
// (with mu_wall against a wall; none for the base).
struct ContactPopulation {
  std::vector<double> fn, ft;
  std::vector<double> zeta_saturated, zeta_hydrostatic;
};
struct ContactPopulations {
  ContactPopulation bulk, side_wall, base, cone;
};

ContactPopulations contact_populations(const std::vector<Snapshot>& snaps, const Scene& sc, double height,
                                       const ZetaRegions& reg) {
  ContactPopulations out;
  for (const auto& s : snaps) {
    const auto& p = s.particles;
    std::unordered_map<int64_t, size_t> index;
    for (size_t k = 0; k < p.size(); ++k) index.emplace(p.id[k], k);
    auto frozen = [&](int64_t id) {
      const auto it = index.find(id);
      return it != index.end() && p.is_frozen(it->second);
    };
    for (const auto& c : s.contacts) {
      const double fn = norm(c.force_normal), ft = norm(c.force_tangential);
      const bool to_base = c.j == kBaseId || frozen(c.i) || (c.j >= 0 && frozen(c.j));
      const double depth = height - c.point.z;
      const bool above_base = c.point.z > reg.base_top;
      const bool saturated = reg.saturated_min && depth > *reg.saturated_min && above_base;
      const bool hydrostatic = reg.hydrostatic_min && depth > *reg.hydrostatic_min && depth < *reg.hydrostatic_max;
      const bool wall = c.j == kSideWallId || c.j == kConeId;
      ContactPopulation& pop = wall ? (c.j == kConeId ? out.cone : out.side_wall) : (to_base ? out.base : out.bulk);
      pop.fn.push_back(fn);
      pop.ft.push_back(ft);
      const double mu = wall ? sc.mu_wall : sc.mu;
      if (&pop == &out.base || !(fn > 0 && mu > 0)) continue;
      const double z = ft / (mu * fn);
      if (saturated) pop.zeta_saturated.push_back(z);
      if (hydrostatic) pop.zeta_hydrostatic.push_back(z);
    }
  }
  return out;
}

// The report's force_distributions and zeta sections.
json contact_statistics_json(const ContactPopulations& pop, const ZetaRegions& reg, const Scene& sc) {
  json regions = {{"base_region_top", reg.base_top},
                  {"saturated_depth_min", number_or_null(reg.saturated_min)},
                  {"hydrostatic_depth_min", number_or_null(reg.hydrostatic_min)},
                  {"hydrostatic_depth_max", number_or_null(reg.hydrostatic_max)}};
  if (!reg.saturated_reason.empty()) regions["saturated_reason"] = reg.saturated_reason;
  if (!reg.hydrostatic_reason.empty()) regions["hydrostatic_reason"] = reg.hydrostatic_reason;
  auto forces = [](const ContactPopulation& p) { return force_distribution(p.fn, p.ft); };
  json out = {{"force_distributions",
               {{"bulk", forces(pop.bulk)}, {"side_wall", forces(pop.side_wall)}, {"base", forces(pop.base)}}},
              {"zeta",
               {{"saturated",
                 {{"bulk", zeta_distribution(pop.bulk.zeta_saturated)},
                  {"side_wall", zeta_distribution(pop.side_wall.zeta_saturated)}}},
                {"hydrostatic",
                 {{"bulk", zeta_distribution(pop.bulk.zeta_hydrostatic)},
                  {"side_wall", zeta_distribution(pop.side_wall.zeta_hydrostatic)}}},
                {"regions", regions}}}};
  // A hopper's cone contacts are a population of their own (a cylinder's report is unchanged).
  if (sc.box.is_hopper()) {
    out["force_distributions"]["cone"] = forces(pop.cone);
    out["zeta"]["saturated"]["cone"] = zeta_distribution(pop.cone.zeta_saturated);
    out["zeta"]["hydrostatic"]["cone"] = zeta_distribution(pop.cone.zeta_hydrostatic);
  }
  return out;
}

}  // namespace

LayeringDecay layering_decay(const std::vector<double>& r, const std::vector<double>& phi, double phi_core, double R,
                             double core_radius) {
  LayeringDecay out;
  // Noise: the RMS deviation of the core shells (the innermost 1 d holds too little volume).
  double ss = 0;
  size_t n = 0;
  for (size_t k = 0; k < r.size() && k < phi.size(); ++k)
    if (r[k] >= 1.0 && r[k] <= core_radius) ss += (phi[k] - phi_core) * (phi[k] - phi_core), ++n;
  out.noise = n >= 3 ? std::sqrt(ss / static_cast<double>(n)) : 0.005;
  // Envelope: the largest deviation in each 1 d window of distance from the wall.
  const auto windows = static_cast<size_t>(std::floor(R));
  std::vector<double> env(windows, 0.0), at(windows, 0.0);
  for (size_t k = 0; k < r.size() && k < phi.size(); ++k) {
    const double xi = R - r[k];
    if (xi < 0) continue;
    const auto w = static_cast<size_t>(xi);
    if (w >= windows) continue;
    const double dev = std::fabs(phi[k] - phi_core);
    if (dev > env[w]) env[w] = dev, at[w] = xi;
  }
  std::vector<double> xs, ys;
  out.extent = static_cast<double>(windows);
  for (size_t w = 0; w < windows; ++w) {
    if (env[w] <= 2.0 * out.noise) {
      out.extent = static_cast<double>(w);
      break;
    }
    xs.push_back(at[w]);
    ys.push_back(std::log(env[w]));
  }
  out.windows = xs.size();
  if (xs.size() < 3) {
    out.reason = "fewer than 3 layers stand above the noise (" + std::to_string(out.noise) + ")";
    return out;
  }
  const double mx = std::accumulate(xs.begin(), xs.end(), 0.0) / xs.size();
  const double my = std::accumulate(ys.begin(), ys.end(), 0.0) / ys.size();
  double sxy = 0, sxx = 0;
  for (size_t k = 0; k < xs.size(); ++k) sxy += (xs[k] - mx) * (ys[k] - my), sxx += (xs[k] - mx) * (xs[k] - mx);
  const double slope = sxy / sxx;
  if (!(slope < 0)) {
    out.reason = "the layering does not decay away from the wall";
    return out;
  }
  double res = 0;
  for (size_t k = 0; k < xs.size(); ++k) {
    const double e = ys[k] - (my + slope * (xs[k] - mx));
    res += e * e;
  }
  const double slope_error = xs.size() > 2 ? std::sqrt(res / static_cast<double>(xs.size() - 2) / sxx) : kNaN;
  out.length = -1.0 / slope;
  out.length_error = slope_error / (slope * slope);
  return out;
}

double base_region_height(const StressProfile& sp, double base, double height, double rho_g) {
  double exclusion = std::clamp(0.25 * (height - base), 2.0, 25.0);
  for (int round = 0; round < 4; ++round) {
    const Profile prof = fitted_part(sp, base + exclusion, height);
    if (prof.h.size() < 6 || rho_g <= 0) return exclusion;
    const Saturation sat = saturation_of(prof);
    const auto fit = fit_modified_janssen(prof, rho_g, sat.sigma);
    double ss = 0;
    for (size_t k = 0; k < prof.h.size(); ++k) {
      const double e = prof.sigma[k] - janssen(fit.lbar, fit.l.value, rho_g, prof.h[k]);
      ss += e * e;
    }
    const double threshold = std::max(3.0 * std::sqrt(ss / static_cast<double>(prof.h.size())), 0.03 * sat.sigma);
    // Upwards from the base: the region ends at the lower face of the first slab the
    // trend explains.
    const double half_slab = sp.z.size() > 1 ? 0.5 * (sp.z[1] - sp.z[0]) : 0.5;
    double top = base;
    for (size_t k = 0; k < sp.z.size(); ++k) {
      if (sp.z[k] < base || sp.z[k] > height) continue;
      const double excess = sp.sigma[k] - janssen(fit.lbar, fit.l.value, rho_g, height - sp.z[k]);
      if (excess <= threshold) {
        top = sp.z[k] - half_slab;
        break;
      }
    }
    const double found = std::max(1.0, std::ceil(top - base - 1e-9));
    if (found <= exclusion) return found;
    exclusion = found;  // the uptick reached into the fitted data: fit above it and look again
  }
  return exclusion;
}

json analyze(const std::vector<Snapshot>& snaps, const Options& opt) {
  const Scene sc = scene_of(snaps);
  const double nsnap = static_cast<double>(snaps.size());
  const PackShape pack = pack_shape(snaps, sc, opt);
  // A hopper's pack is measured in the cylinder above the cone: it must reach into it.
  if (sc.box.is_hopper() && !(pack.height >= sc.base + 2.0))
    throw InputError("analysis: the pack reaches z = " + std::to_string(pack.height) +
                     " d, less than 2 d above the hopper's cone top (" + std::to_string(sc.base) +
                     " d): a hopper's pack is measured in the cylinder above its cone");
  const double r_core = core_radius(sc, opt);

  double phi_section = 0.0, phi_core = 0.0;
  for (const auto& s : snaps) {
    phi_section += packing_fraction_between(s, pack.bulk_lo, pack.bulk_hi) / nsnap;
    phi_core += packing_fraction_in_cylinder(s, r_core, pack.bulk_lo, pack.bulk_hi) / nsnap;
  }
  const RadialProfile radial = radial_profile(snaps, sc, opt.shell, pack.bulk_lo, pack.bulk_hi);
  const LayeringDecay layering = layering_decay(radial.r, radial.phi, phi_core, sc.R, r_core);
  const Coordination coord = core_coordination(snaps, r_core, pack.bulk_lo, pack.bulk_hi);
  const ForceBalance balance = force_balance(snaps);
  const StressProfile sp = stress_profile(snaps, opt.slab, sc.base);
  // The stress is a whole-section average: its density is the whole section's.
  const StressFits fits = fit_stress(sp, sc, pack.height, phi_section * sc.density * sc.g, opt);
  const FitVerdicts verdicts = judge_fits(fits);
  const json fits_report = fits_json(fits, verdicts, sc);
  const ZetaRegions regions = zeta_regions(fits, verdicts, sc, opt);

  json r;
  r["snapshots"] = snaps.size();
  r["particles"] = static_cast<double>(pack.mobile) / nsnap;
  r["container_radius"] = sc.R;
  r["mu"] = sc.mu;
  r["mu_wall"] = sc.mu_wall;
  r["base_height"] = sc.base;
  r["height"] = pack.height;
  r["height_over_R"] = (pack.height - sc.base) / sc.R;
  r["phi_core"] = phi_core;
  r["phi_section"] = phi_section;
  r["phi_bulk"] = phi_section;  // the name of earlier reports: the whole section's value
  r["core_radius"] = r_core;
  r["core_margin"] = sc.R - r_core;
  r["bulk_region"] = {{"z_min", pack.bulk_lo}, {"z_max", pack.bulk_hi}};
  r["phi_vertical"] = {{"z", pack.z}, {"phi", pack.phi}};
  r["phi_radial"] = {{"r", radial.r}, {"phi", radial.phi}};
  r["wall_decay_length"] = number_or_null(layering.length);
  r["wall_layering"] = {{"decay_length", number_or_null(layering.length)},
                        {"decay_length_error", number_or_null(layering.length_error)},
                        {"extent", layering.extent},
                        {"noise", layering.noise},
                        {"layers_fitted", layering.windows},
                        {"reference", "phi_core"}};
  if (!layering.reason.empty()) r["wall_layering"]["reason"] = layering.reason;
  r["coordination_core"] = coord.mean;
  r["coordination_core_no_rattlers"] = coord.mean_no_rattlers;
  r["rattler_fraction_core"] = coord.rattler_fraction;
  r["core_particles"] = coord.particles;
  r["stress_zz"] = {{"z", sp.z}, {"sigma", sp.sigma}};
  r["force_balance"] = {{"weight", balance.weight},
                        {"base", balance.base},
                        {"wall", balance.wall},
                        {"wall_fraction", balance.weight > 0 ? balance.wall / balance.weight : 0.0},
                        {"residual", balance.residual()}};
  if (sc.box.is_hopper()) {
    r["force_balance"]["cone"] = balance.cone;
    r["force_balance"]["cone_fraction"] = balance.weight > 0 ? balance.cone / balance.weight : 0.0;
    r["container_shape"] = "hopper";
    r["hopper"] = {{"half_angle", sc.box.hopper_half_angle},
                   {"cone_top", sc.box.cone_top},
                   {"outlet_diameter", sc.box.outlet_diameter},
                   {"measured_from", sc.base}};
  } else {
    r["container_shape"] = "cylinder";
  }
  r["fits"] = fits_report;
  const json contacts = contact_statistics_json(contact_populations(snaps, sc, pack.height, regions), regions, sc);
  r["force_distributions"] = contacts["force_distributions"];
  r["zeta"] = contacts["zeta"];
  return r;
}

}  // namespace granpack::analysis
