#include "core/observables.hpp"

#include <cmath>
#include <sstream>

namespace granpack {

double SpringEnergy::springs(double overlap, double d, const Vec3* shear) const {
  if (overlap <= 0) return 0.0;
  const bool hertz = c_.law == LawKind::hertz;
  const double f = hertz ? std::sqrt(overlap / d) : 1.0;
  double e = hertz ? 0.4 * c_.kn * overlap * overlap * f : 0.5 * c_.kn * overlap * overlap;
  if (shear) e += 0.5 * c_.kt * f * norm2(*shear);
  return e;
}

double SpringEnergy::pair(const ContactView& v, size_t k) const {
  const auto& p = v.particles;
  const auto& pl = v.pairs;
  const uint32_t a = pl.i[k], b = pl.j[k];
  const double radsum = 0.5 * (p.diameter[a] + p.diameter[b]);
  const Vec3* shear = pl.keeps(kSliding) ? &pl.history[kSliding][k] : nullptr;
  double e = springs(radsum - norm(p.position[a] - p.position[b]), radsum, shear);
  if (pl.keeps(kRolling)) e += rolling(pl.history[kRolling][k]);
  return e;
}

double SpringEnergy::wall(const ContactView& v, double gap, size_t k, size_t slot) const {
  const auto& p = v.particles;
  const Vec3* shear = p.wall_history_walls(kSliding) > slot ? &p.wall_history[kSliding][slot][k] : nullptr;
  double e = springs(0.5 * p.diameter[k] - gap, p.diameter[k], shear);
  if (p.wall_history_walls(kRolling) > slot) e += rolling(p.wall_history[kRolling][slot][k]);
  return e;
}

double SpringEnergy::total(const ContactView& v) const {
  double e = 0.0;
  const auto& pl = v.pairs;
  for (size_t k = 0; k < pl.size(); ++k)
    if (pl.touching[k] && pl.i[k] < v.n_owned) e += pair(v, k);
  if (v.has_wall_results())
    v.container->for_each_wall([&](const auto& w, size_t i) {
      for (size_t k = 0; k < v.n_owned; ++k)
        if (v.walls.touching[i][k]) e += wall(v, w.gap(v.particles.position[k]), k, i);
    });
  return e;
}

std::vector<ContactRecord> contact_records(const ContactView& v) {
  const auto& p = v.particles;
  const auto& pl = v.pairs;
  std::vector<ContactRecord> out;
  for (size_t k = 0; k < pl.size(); ++k) {
    if (!pl.touching[k] || pl.i[k] >= v.n_owned) continue;  // each pair once: by the owner of i
    const uint32_t a = pl.i[k], b = pl.j[k];
    const Vec3 del = p.position[a] - p.position[b];
    const double r = norm(del);
    const Vec3 n = del * (1.0 / r);
    const double overlap = 0.5 * (p.diameter[a] + p.diameter[b]) - r;
    const Vec3 point = p.position[a] - (0.5 * p.diameter[a] - 0.5 * overlap) * n;
    const auto& c = pl.result[k];
    out.push_back({p.id[a], p.id[b], c.fn, c.ft(), point, pl.history_of(k)});
  }
  if (v.has_wall_results())
    v.container->for_each_wall([&](const auto& wall, size_t i) {
      for (size_t k = 0; k < v.n_owned; ++k) {
        if (!v.walls.touching[i][k]) continue;
        const ContactForce& c = v.walls.result[i][k];
        out.push_back({p.id[k], wall.kId, c.fn, c.ft(), wall.point(p.position[k]), p.wall_history_of(i, k)});
      }
    });
  sort_contacts(out);
  return out;
}

LocalObservables local_observables(const ContactView& v) {
  const auto& p = v.particles;
  LocalObservables o;
  for (size_t k = 0; k < v.n_owned; ++k) {
    if (p.is_frozen(k)) continue;
    ++o.mobile;
    const double v2 = norm2(p.velocity[k]);
    o.max_v2 = std::max(o.max_v2, v2);
    if (v2 < 0.01) o.pile_top = std::max(o.pile_top, p.position[k].z + 0.5 * p.diameter[k]);
  }
  // Each touching pair once (by the owner of i), counted for both its particles.
  const auto& pl = v.pairs;
  for (size_t k = 0; k < pl.size(); ++k) o.contact_ends += 2 * (pl.touching[k] && pl.i[k] < v.n_owned);
  if (v.walls.size() == p.size())
    for (size_t w = 0; w < v.walls.count; ++w)
      for (size_t k = 0; k < v.n_owned; ++k) o.contact_ends += v.walls.touching[w][k];
  return o;
}

std::optional<std::string> unsound_state(const ParticleStore& p, const std::optional<Container>& container,
                                         bool step_ok, double max_overlap, double overlap_bound) {
  if (step_ok && max_overlap <= overlap_bound) return std::nullopt;
  std::ostringstream msg;
  for (size_t k = 0; k < p.size(); ++k) {
    const Vec3& x = p.position[k];
    const Vec3& u = p.velocity[k];
    if (!std::isfinite(x.x + x.y + x.z + u.x + u.y + u.z)) {
      msg << "particle " << p.id[k] << " has a non-finite position or velocity";
      return msg.str();
    }
    if (container && !container->holds(x, 0.5 * p.diameter[k])) {
      msg << "particle " << p.id[k] << " left the container at (" << x.x << ", " << x.y << ", " << x.z << ")";
      return msg.str();
    }
  }
  if (max_overlap > overlap_bound) {
    msg << "an overlap of " << max_overlap << " d exceeds the bound " << overlap_bound
        << " d (contacts too soft for the load, or the time step too large)";
    return msg.str();
  }
  return std::string("non-finite angular velocity");
}

}  // namespace granpack
