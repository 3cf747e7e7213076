#include "analysis/analyze.hpp"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <unordered_map>

#include "analysis/fits.hpp"
#include "analysis/geometry.hpp"
#include "core/errors.hpp"

namespace granpack::analysis {

namespace {

constexpr double kPi = 3.14159265358979323846;

struct Scene {
  double R = 0;
  double g = 1;
  double mu = 0.5, mu_wall = 0.5;
  double base = 0.0;  // top of the frozen layer, 0 on a flat base
  double density = 0;  // particle material density
};

Scene scene_of(const std::vector<Snapshot>& snaps) {
  if (snaps.empty()) throw InputError("analysis: no snapshot given");
  Scene sc;
  sc.R = snaps[0].container_radius;
  if (sc.R <= 0.0) throw InputError("analysis: the snapshot has no container (container_radius = 0)");
  sc.g = snaps[0].gravity;
  sc.mu = snaps[0].mu;
  sc.mu_wall = snaps[0].mu_wall;
  for (const auto& s : snaps)
    if (s.container_radius != sc.R) throw InputError("analysis: snapshots of different container radii cannot be averaged");
  // Base height: the top of the frozen layer (rough base) or 0.
  for (const auto& s : snaps)
    for (size_t k = 0; k < s.particles.size(); ++k)
      if (s.particles.is_frozen(k)) sc.base = std::max(sc.base, s.particles.position[k].z + 0.5 * s.particles.diameter[k]);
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
  const double slab_volume = kPi * sc.R * sc.R * dz * static_cast<double>(snaps.size());
  for (auto& v : vol) v /= slab_volume;
  return vol;
}

}  // namespace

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
    const auto b = static_cast<size_t>(std::max(0.0, v) / width);
    if (b < nb) count[b] += 1.0;  // values past max_x stay in the normalization only
  }
  std::vector<double> x(nb), p(nb);
  double norm = 0.0;
  if (by_max) norm = *std::max_element(count.begin(), count.end());
  else norm = static_cast<double>(values.size()) * width;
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
  const double near = z.empty() ? 0.0
                                : static_cast<double>(std::count_if(z.begin(), z.end(), [](double v) { return v >= 0.99; })) /
                                      static_cast<double>(z.size());
  h["fraction_near_one"] = near;
  h["count"] = z.size();
  return h;
}

}  // namespace

json analyze(const std::vector<Snapshot>& snaps, const Options& opt) {
  const Scene sc = scene_of(snaps);
  json r;
  size_t mobile = 0;
  double zmax = 0.0;
  for (const auto& s : snaps)
    for (size_t k = 0; k < s.particles.size(); ++k)
      if (!s.particles.is_frozen(k)) {
        ++mobile;
        zmax = std::max(zmax, s.particles.position[k].z + 0.5 * s.particles.diameter[k]);
      }
  const double nsnap = static_cast<double>(snaps.size());
  r["snapshots"] = snaps.size();
  r["particles"] = static_cast<double>(mobile) / nsnap;
  r["container_radius"] = sc.R;
  r["base_height"] = sc.base;
  if (mobile == 0) throw InputError("analysis: the snapshot holds no mobile particle");

  // Vertical profile and pack height: where phi(z) falls below half its bulk value.
  const double dzv = 0.5;
  const size_t nslab = static_cast<size_t>(std::ceil(zmax / dzv)) + 1;
  auto phi_z = vertical_profile(snaps, sc, dzv, nslab);
  auto mean_between = [&](double z1, double z2) {
    double s = 0;
    int c = 0;
    for (size_t b = 0; b < nslab; ++b) {
      const double zc = (b + 0.5) * dzv;
      if (zc >= z1 && zc <= z2) s += phi_z[b], ++c;
    }
    return c ? s / c : 0.0;
  };
  // First estimate of the bulk: the middle half of the occupied height.
  double phi_guess = mean_between(sc.base + 0.25 * (zmax - sc.base), sc.base + 0.75 * (zmax - sc.base));
  double height = zmax;
  for (size_t b = nslab; b-- > 0;)
    if (phi_z[b] >= 0.5 * phi_guess) {
      const double z_hi = (b + 1.5) * dzv, z_lo = (b + 0.5) * dzv;
      const double p_hi = b + 1 < nslab ? phi_z[b + 1] : 0.0;
      height = z_lo + (phi_z[b] - 0.5 * phi_guess) / std::max(1e-12, phi_z[b] - p_hi) * (z_hi - z_lo);
      break;
    }
  r["height"] = height;
  double bulk_lo = sc.base + opt.surface_margin, bulk_hi = height - opt.surface_margin;
  if (bulk_hi - bulk_lo < 2.0) {  // a shallow pack: take its middle third
    bulk_lo = sc.base + (height - sc.base) / 3.0;
    bulk_hi = sc.base + 2.0 * (height - sc.base) / 3.0;
  }
  double phi_bulk = 0.0;
  for (const auto& s : snaps) phi_bulk += packing_fraction_between(s, bulk_lo, bulk_hi) / nsnap;
  r["phi_bulk"] = phi_bulk;
  r["bulk_region"] = {{"z_min", bulk_lo}, {"z_max", bulk_hi}};
  {
    std::vector<double> z, phi;
    for (size_t b = 0; b < nslab; ++b) z.push_back((b + 0.5) * dzv), phi.push_back(phi_z[b]);
    r["phi_vertical"] = {{"z", z}, {"phi", phi}};
  }

  // Radial profile in the bulk height range, exact sphere-shell volumes.
  {
    const size_t nsh = static_cast<size_t>(std::ceil(sc.R / opt.shell));
    std::vector<double> vol(nsh + 1, 0.0);
    for (const auto& s : snaps) {
      const auto& p = s.particles;
      std::vector<std::vector<double>> part(p.size());
      tbb::parallel_for(size_t{0}, p.size(), [&](size_t k) {
        if (p.is_frozen(k)) return;
        const double a = 0.5 * p.diameter[k];
        const Vec3 x = p.position[k];
        if (x.z + a < bulk_lo || x.z - a > bulk_hi) return;
        const double rho = std::hypot(x.x, x.y);
        const long first = std::max(0L, static_cast<long>(std::floor((rho - a) / opt.shell)));
        const long last = std::min(static_cast<long>(nsh) - 1, static_cast<long>(std::floor((rho + a) / opt.shell)));
        std::vector<double> v(nsh + 1, 0.0);
        double inner = sphere_cylinder_volume(a, rho, x.z, first * opt.shell, bulk_lo, bulk_hi);
        for (long b = first; b <= last; ++b) {
          const double outer = sphere_cylinder_volume(a, rho, x.z, (b + 1) * opt.shell, bulk_lo, bulk_hi);
          v[b] = outer - inner;
          inner = outer;
        }
        part[k] = std::move(v);
      });
      for (const auto& v : part)
        for (size_t b = 0; b < v.size(); ++b) vol[b] += v[b];
    }
    std::vector<double> rr, phi;
    for (size_t b = 0; b < nsh; ++b) {
      const double r1 = b * opt.shell, r2 = std::min(sc.R, (b + 1) * opt.shell);
      const double shell_vol = kPi * (r2 * r2 - r1 * r1) * (bulk_hi - bulk_lo) * nsnap;
      rr.push_back(0.5 * (r1 + r2));
      phi.push_back(vol[b] / shell_vol);
    }
    r["phi_radial"] = {{"r", rr}, {"phi", phi}};
    // Decay of the wall's layering: log-linear fit of the local maxima of |phi - phi_bulk|
    // against the distance from the wall.
    std::vector<double> xs, ys;
    for (size_t b = 1; b + 1 < phi.size(); ++b) {
      const double dev = std::fabs(phi[b] - phi_bulk);
      if (dev > std::fabs(phi[b - 1] - phi_bulk) && dev >= std::fabs(phi[b + 1] - phi_bulk) && dev > 1e-3 &&
          sc.R - rr[b] < 0.5 * sc.R) {
        xs.push_back(sc.R - rr[b]);
        ys.push_back(std::log(dev));
      }
    }
    double decay = 0.0;
    if (xs.size() >= 3) {
      const double mx = std::accumulate(xs.begin(), xs.end(), 0.0) / xs.size();
      const double my = std::accumulate(ys.begin(), ys.end(), 0.0) / ys.size();
      double sxy = 0, sxx = 0;
      for (size_t k = 0; k < xs.size(); ++k) sxy += (xs[k] - mx) * (ys[k] - my), sxx += (xs[k] - mx) * (xs[k] - mx);
      const double slope = sxx > 0 ? sxy / sxx : 0.0;
      decay = slope < 0 ? -1.0 / slope : 0.0;
    }
    r["wall_decay_length"] = decay;
  }

  // Coordination in the core (more than core_margin from the side wall, bulk heights;
  // in a narrow container, the inner half of the radius).
  {
    const double core_margin = std::min(opt.core_margin, 0.5 * sc.R);
    r["core_margin"] = core_margin;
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
        if (std::hypot(x.x, x.y) > sc.R - core_margin || x.z < bulk_lo || x.z > bulk_hi) continue;
        const int n = count.count(p.id[k]) ? count[p.id[k]] : 0;
        contacts_sum += n;
        particles_sum += 1;
        if (n >= 2) nr_contacts += n, nr_particles += 1;  // rattlers: fewer than two contacts
      }
    }
    r["coordination_core"] = particles_sum > 0 ? contacts_sum / particles_sum : 0.0;
    r["coordination_core_no_rattlers"] = nr_particles > 0 ? nr_contacts / nr_particles : 0.0;
    r["rattler_fraction_core"] = particles_sum > 0 ? 1.0 - nr_particles / particles_sum : 0.0;
    r["core_particles"] = particles_sum / nsnap;
  }

  // Stress profile and force balance.
  const auto sp = stress_profile(snaps, opt.slab, sc.base);
  r["stress_zz"] = {{"z", sp.z}, {"sigma", sp.sigma}};
  {
    double weight = 0, base = 0, wall = 0;
    for (const auto& s : snaps) {
      const auto& p = s.particles;
      std::unordered_map<int64_t, size_t> index;
      for (size_t k = 0; k < p.size(); ++k) index.emplace(p.id[k], k);
      for (size_t k = 0; k < p.size(); ++k)
        if (!p.is_frozen(k)) weight += p.mass[k] * s.gravity;
      for (const auto& c : s.contacts) {
        const double fz = c.force_normal.z + c.force_tangential.z;
        const bool i_frozen = p.is_frozen(index.at(c.i));
        if (c.j == kBaseId) base += fz;
        else if (c.j == kSideWallId) wall += fz;
        else if (c.j >= 0) {
          const bool j_frozen = p.is_frozen(index.at(c.j));
          if (i_frozen && !j_frozen) base -= fz;  // force on the mobile j
          else if (j_frozen && !i_frozen) base += fz;
        }
      }
    }
    weight /= nsnap, base /= nsnap, wall /= nsnap;
    r["force_balance"] = {{"weight", weight},
                          {"base", base},
                          {"wall", wall},
                          {"residual", weight > 0 ? (weight - base - wall) / weight : 0.0}};
  }

  // Fits of sigma_zz against depth h = height - z, bottom excluded.
  const double rho_g = phi_bulk * sc.density * sc.g;
  Profile prof;
  for (size_t k = 0; k < sp.z.size(); ++k)
    if (sp.z[k] >= sc.base + opt.bottom_exclusion && sp.z[k] <= height) {
      prof.h.push_back(height - sp.z[k]);
      prof.sigma.push_back(sp.sigma[k]);
    }
  json fits;
  double saturation_depth = 0.0;
  if (prof.h.size() >= 4 && rho_g > 0) {
    // The depth-independent stress: mean over the deepest quarter of the fitted data.
    std::vector<size_t> order(prof.h.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return prof.h[a] > prof.h[b]; });
    const size_t q = std::max<size_t>(2, order.size() / 4);
    double sat = 0;
    for (size_t k = 0; k < q; ++k) sat += prof.sigma[order[k]];
    sat /= static_cast<double>(q);
    // Is there a depth-independent region at all? The slope of sigma(h) over that deepest
    // quarter, against the hydrostatic slope rho g: a shallow pack is still hydrostatic
    // there, and its Janssen asymptote is then only a lower bound.
    double mh = 0, ms = 0;
    for (size_t k = 0; k < q; ++k) mh += prof.h[order[k]], ms += prof.sigma[order[k]];
    mh /= static_cast<double>(q), ms /= static_cast<double>(q);
    double sxy = 0, sxx = 0;
    for (size_t k = 0; k < q; ++k) {
      const double dh = prof.h[order[k]] - mh;
      sxy += dh * (prof.sigma[order[k]] - ms), sxx += dh * dh;
    }
    const double deep_slope = sxx > 0 ? sxy / sxx : 0.0;
    fits["deep_slope_over_rho_g"] = deep_slope / rho_g;
    fits["saturated"] = deep_slope < 0.25 * rho_g;
    if (!fits["saturated"].get<bool>())
      fits["note"] = "the stress still grows with depth in the deepest fitted slabs (slope " +
                     std::to_string(deep_slope / rho_g) +
                     " rho g): no depth-independent region; the asymptote and the fits are lower bounds";
    const double mu_eff = std::min(sc.mu, sc.mu_wall);
    auto kappa = [&](double l, double mu) { return mu > 0 && l > 0 ? sc.R / (2.0 * mu * l) : 0.0; };
    const auto j = fit_janssen(prof, rho_g, sat);
    const auto mj = fit_modified_janssen(prof, rho_g, sat);
    const auto vc = fit_vanel_clement(prof, rho_g, sat);
    fits["sigma_saturation"] = sat;
    fits["rho_g"] = rho_g;
    fits["janssen"] = {{"l", j.l}, {"kappa", kappa(j.l, sc.mu_wall)}, {"kappa_mu_eff", kappa(j.l, mu_eff)}, {"chi2", j.chi2}};
    fits["modified_janssen"] = {{"l", mj.l},
                                {"lbar", mj.lbar},
                                {"kappa", kappa(mj.l, sc.mu_wall)},
                                {"kappa_mu_eff", kappa(mj.l, mu_eff)},
                                {"chi2", mj.chi2}};
    fits["vanel_clement"] = {{"l", vc.l}, {"a", vc.a}, {"kappa", kappa(vc.l, sc.mu_wall)}, {"kappa_mu_eff", kappa(vc.l, mu_eff)}, {"chi2", vc.chi2}};
    // Depth where the modified Janssen curve reaches 95 % of its asymptote.
    saturation_depth = mj.l * std::log(20.0);
    fits["saturation_depth_over_R"] = saturation_depth / sc.R;
    fits["fitted_points"] = prof.h.size();
  } else {
    fits["note"] = "too few slabs above the excluded bottom region for the fits (pack too shallow)";
    fits["janssen"] = {{"l", 0.0}, {"kappa", 0.0}, {"chi2", 0.0}};
    fits["modified_janssen"] = {{"l", 0.0}, {"lbar", 0.0}, {"kappa", 0.0}, {"chi2", 0.0}};
    fits["vanel_clement"] = {{"l", 0.0}, {"a", 0.0}, {"kappa", 0.0}, {"chi2", 0.0}};
    fits["saturation_depth_over_R"] = 0.0;
  }
  fits["bottom_exclusion"] = opt.bottom_exclusion;
  r["fits"] = fits;

  // Contact force distributions and Coulomb mobilization.
  {
    std::vector<double> bn, bt, wn, wt, gn, gt;
    std::vector<double> zb_sat, zw_sat, zb_hyd, zw_hyd;
    const double sat_depth = saturation_depth > 0 ? saturation_depth : 0.5 * (height - sc.base);
    const double hyd_depth = std::min(0.5 * sc.R, 0.5 * sat_depth);
    for (const auto& s : snaps) {
      const auto& p = s.particles;
      std::unordered_map<int64_t, size_t> index;
      for (size_t k = 0; k < p.size(); ++k) index.emplace(p.id[k], k);
      for (const auto& c : s.contacts) {
        const double fn = norm(c.force_normal), ft = norm(c.force_tangential);
        const bool i_frozen = p.is_frozen(index.at(c.i));
        const bool j_frozen = c.j >= 0 && p.is_frozen(index.at(c.j));
        const double depth = height - c.point.z;
        const bool saturated = depth > sat_depth && c.point.z > sc.base + std::min(opt.bottom_exclusion, 0.25 * (height - sc.base));
        const bool hydrostatic = depth > 0 && depth < hyd_depth;
        if (c.j == kSideWallId) {
          wn.push_back(fn), wt.push_back(ft);
          if (fn > 0 && sc.mu_wall > 0) {
            const double z = ft / (sc.mu_wall * fn);
            if (saturated) zw_sat.push_back(z);
            if (hydrostatic) zw_hyd.push_back(z);
          }
        } else if (c.j == kBaseId || i_frozen || j_frozen) {
          gn.push_back(fn), gt.push_back(ft);
        } else {
          bn.push_back(fn), bt.push_back(ft);
          if (fn > 0 && sc.mu > 0) {
            const double z = ft / (sc.mu * fn);
            if (saturated) zb_sat.push_back(z);
            if (hydrostatic) zb_hyd.push_back(z);
          }
        }
      }
    }
    r["force_distributions"] = {{"bulk", force_distribution(bn, bt)},
                                {"side_wall", force_distribution(wn, wt)},
                                {"base", force_distribution(gn, gt)}};
    r["zeta"] = {{"saturated", {{"bulk", zeta_distribution(zb_sat)}, {"side_wall", zeta_distribution(zw_sat)}}},
                 {"hydrostatic", {{"bulk", zeta_distribution(zb_hyd)}, {"side_wall", zeta_distribution(zw_hyd)}}},
                 {"regions", {{"saturated_depth_min", sat_depth}, {"hydrostatic_depth_max", hyd_depth}}}};
  }
  return r;
}

}  // namespace granpack::analysis
