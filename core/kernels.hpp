#pragma once
// The per-step kernels, each templated on the features a scene has so that a scene
// instantiates only the machinery it needs (no history without friction, no frozen
// checks without frozen particles, no drag term without drag). Each kernel writes only
// its own outputs; per-particle sums run over a fixed order (pairs by partner id, then
// side wall, base, body forces), so results do not depend on the thread count.
#include <tbb/blocked_range.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <span>

#include "core/contact_law.hpp"
#include "core/container.hpp"
#include "core/exact_sum.hpp"
#include "core/move_bounds.hpp"
#include "core/neighbor.hpp"
#include "core/particles.hpp"
#include "core/thread_team.hpp"

namespace granpack {

// Per-particle results of the wall contacts, one per wall slot of the container (side,
// base, and a hopper's cone): slots [0, count) are in use.
struct WallContacts {
  std::array<std::vector<ContactForce>, kMaxWalls> result;
  std::array<std::vector<uint8_t>, kMaxWalls> touching;
  size_t count = 2;
  // Per wall, the particles that may touch it before the next rebuild, ascending: those
  // within `candidate_reach` (the skin: no particle moves farther before the next
  // rebuild, MoveBounds) and kMoveMargin of touching where they stood at the rebuild.
  // Where valid, the vector kernel tests those only; every other particle is apart, its
  // flag clear. Chosen
  // by the vector kernel at its first evaluation after a rebuild (choose_candidates, set
  // by the neighbour stage: the positions are still the rebuild's); derived state, not
  // checkpointed, dropped when the walls change.
  std::array<std::vector<uint32_t>, kMaxWalls> candidates;
  bool candidates_valid = false;
  bool choose_candidates = false;
  double candidate_reach = 0.0;
  // The wide spheres of the rebuild (NeighborFinder::wide), candidates within wide_reach.
  std::vector<uint32_t> wide;
  double wide_reach = 0.0;
  void resize(size_t n) {
    for (size_t w = 0; w < kMaxWalls; ++w) {
      result[w].assign(w < count ? n : 0, ContactForce{});
      touching[w].assign(w < count ? n : 0, 0);
    }
    forget_candidates();
  }
  void forget_candidates() { candidates_valid = choose_candidates = false; }
  void resize(size_t n, size_t walls) {
    count = walls;
    resize(n);
  }
  // After the particles were reordered, filtered or given a history: results start afresh,
  // and a contact is marked touching where the particle holds a history against the wall,
  // so that "a history only where touching" holds and open_wall_contact need not read the
  // history of particles away from the wall (the walls' evaluation corrects the flags).
  void reset_from_history(const ParticleStore& p) {
    resize(p.size());
    if (!p.has_wall_history()) return;
    for (size_t w = 0; w < count; ++w)
      for (size_t k = 0; k < p.size(); ++k) touching[w][k] = !p.wall_history_of(w, k).at_rest();
  }
  size_t size() const { return result[0].size(); }
};

constexpr size_t kGrain = 1024;

inline double max_of(double a, double b) { return a > b ? a : b; }

// Every loop over particles is cut the same way (parallel_parts, reduce_parts: on the
// step's thread team, or TBB's static partitioner): each thread takes the same particle
// ranges first in each stage and step, so the data stays in its core's cache (the
// results do not depend on who takes what: each particle's sums are fixed-order).

// Particles (storage indices) whose pairs as i one pair evaluation covers: under MPI, those
// with or without ghost partners.
using Rows = std::span<const uint32_t>;

// One pair evaluation of a step: over every particle's pairs (no rows), or over some rows
// (under MPI, those without ghost partners in slices, then those with). The step's first
// evaluation chooses the pairs the vector kernel tests (the close pairs where they hold,
// else the whole list); the later ones (`later_in_step`) keep that choice, so that every
// row of the step is evaluated over one set and the gather reads that set.
struct PairPass {
  std::optional<Rows> rows;
  bool later_in_step = false;
};

// Evaluates the pairs of the particles in `rows` (by default all; under MPI the pairs
// with ghosts wait for the ghosts), particle by particle over its pairs as i, summing
// those into row_sums in the list's order. Returns the largest overlap over
// the pair's mean diameter.
template <class Law, bool kFriction, bool kFrozen>
double evaluate_pairs(ParticleStore& p, PairList& pl, const Law& law, double dt, bool update_shear,
                      std::optional<Rows> rows = std::nullopt) {
  pl.settle_results();     // it writes those of the pairs it evaluates only
  pl.close.valid = false;  // this kernel keeps the list's flags only: the gather reads the whole list
  // Track the smallest (r / radsum)^2: monotone in the overlap ratio, no square root per pair.
  const double closest = reduce_parts(
      tbb::blocked_range<size_t>(0, rows ? rows->size() : p.size(), 256), 1.0,
      [&](const tbb::blocked_range<size_t>& r, double best) {
        for (size_t row = r.begin(); row < r.end(); ++row) {
          const size_t a = rows ? (*rows)[row] : row;
          Vec3 fsum, tsum;
          for (uint32_t k = pl.i_offsets[a]; k < pl.i_offsets[a + 1]; ++k) {
            const uint32_t b = pl.j[k];
            const Vec3 del = p.position[a] - p.position[b];
            const double rsq = norm2(del);
            const double ra = 0.5 * p.diameter[a], rb = 0.5 * p.diameter[b];
            const double radsum = ra + rb;
            if (rsq >= radsum * radsum) {
              // Apart: clear only on the transition, so pairs that never touch cost a read.
              if (pl.touching[k]) {
                pl.touching[k] = 0;
                pl.result[k] = ContactForce{};
                if constexpr (kFriction) pl.history[kSliding][k] = Vec3{};
              }
              continue;
            }
            const double ma = p.mass[a], mb = p.mass[b];
            double meff = ma * mb / (ma + mb);
            if constexpr (kFrozen) {
              if (p.frozen[a]) meff = mb;
              if (p.frozen[b]) meff = ma;
            }
            ContactInput in{del,
                            rsq,
                            radsum,
                            radsum,
                            p.velocity[a] - p.velocity[b],
                            ra * p.angular_velocity[a] + rb * p.angular_velocity[b],
                            meff};
            Vec3 unused;
            Vec3& shear = kFriction ? pl.history[kSliding][k] : unused;
            const ContactForce c = law.evaluate(in, shear, dt, update_shear);
            pl.result[k] = c;
            pl.touching[k] = 1;
            fsum += c.force;
            if constexpr (kFriction) tsum += c.n_cross_ft;
            best = std::min(best, rsq / (radsum * radsum));
          }
          pl.row_sums[a].force = fsum;
          if constexpr (kFriction) pl.row_sums[a].torque = tsum;
        }
        return best;
      },
      [](double x, double y) { return std::min(x, y); });
  return 1.0 - std::sqrt(closest);
}

// A wall contact that is open: its result and history are cleared on the transition
// only, so particles far from the wall cost a read of one flag. A particle holds a
// history against a wall only where the flag says touching (WallContacts::
// reset_from_history keeps that true when the flags are rebuilt).
template <bool kFriction>
inline void open_wall_contact(ContactForce& result, uint8_t& touching, std::vector<Vec3>& shear, size_t k) {
  if (touching) {
    result = ContactForce{};
    touching = 0;
    if constexpr (kFriction) shear[k] = Vec3{};
  }
}

// WallContacts::candidates from the present positions (a rebuild's), for the frictional
// vector kernel: for each wall, the particles of [0, n_owned) whose gap to it (less the
// radius) is within the reach; the gaps only shrink by the particle's move, which stays
// within the skin until the next rebuild (MoveBounds). A particle left out that still
// touched at the last evaluation is apart now, and opened as the full test would open
// it. The gaps on the team (a square root each for the cylinder), the lists then from a
// byte per particle in ascending order.
template <class Walls>
void choose_wall_candidates(ParticleStore& p, WallContacts& w, const Walls& walls, size_t n_owned) {
  const double reach = w.candidate_reach + kMoveMargin;
  std::array<std::vector<uint8_t>, kMaxWalls> near;
  walls.for_each_wall([&](const auto&, size_t slot) { near[slot].resize(n_owned); });
  parallel_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain), [&](const tbb::blocked_range<size_t>& r) {
    walls.for_each_wall([&](const auto& wall, size_t slot) {
      for (size_t k = r.begin(); k < r.end(); ++k) {
        const bool candidate = !(wall.gap(p.position[k]) - 0.5 * p.diameter[k] >= reach);  // a NaN is one
        near[slot][k] = candidate ? 1 : 0;
        if (!candidate)
          open_wall_contact<true>(w.result[slot][k], w.touching[slot][k], p.wall_history[kSliding][slot], k);
      }
    });
  });
  walls.for_each_wall([&](const auto& wall, size_t slot) {
    for (uint32_t k : w.wide)
      if (k < n_owned && !(wall.gap(p.position[k]) - 0.5 * p.diameter[k] >= w.wide_reach + kMoveMargin))
        near[slot][k] = 1;  // farther than the skin: nothing opened above
    std::vector<uint32_t>& c = w.candidates[slot];
    c.clear();
    for (size_t k = 0; k < n_owned; ++k)
      if (near[slot][k]) c.push_back(static_cast<uint32_t>(k));
  });
  w.candidates_valid = true;
  w.choose_candidates = false;
}

// Every wall of the container against every mobile particle, the same law for each.
// Walls: a WallSet (Container::visit_walls), whose walls are unrolled in the loop.
template <class Law, bool kFriction, bool kFrozen, class Walls>
double evaluate_walls(ParticleStore& p, WallContacts& w, const Law& law, const Walls& walls, double dt,
                      bool update_shear, size_t n_owned) {
  return reduce_parts(
      tbb::blocked_range<size_t>(0, n_owned, kGrain), 0.0,
      [&](const tbb::blocked_range<size_t>& r, double worst) {
        for (size_t k = r.begin(); k < r.end(); ++k) {
          if constexpr (kFrozen) {
            if (p.frozen[k]) continue;
          }
          const Vec3 x = p.position[k];
          const double rad = 0.5 * p.diameter[k];
          ContactInput in{Vec3{}, 0.0, rad, p.diameter[k], p.velocity[k], rad * p.angular_velocity[k], p.mass[k]};
          walls.for_each_wall([&](const auto& wall, size_t i) {
            // Results are cleared on the transition only (particles far from a wall cost
            // a read), the history always (it goes with the contact).
            if (!wall.touches(x, rad)) {
              open_wall_contact<kFriction>(w.result[i][k], w.touching[i][k], p.wall_history[kSliding][i], k);
              return;
            }
            const WallTouch t = wall.touch(x);
            in.del = t.del;
            in.rsq = t.rsq;
            Vec3 unused;
            Vec3& shear = kFriction ? p.wall_history[kSliding][i][k] : unused;
            w.result[i][k] = law.evaluate(in, shear, dt, update_shear);
            w.touching[i][k] = 1;
            worst = max_of(worst, (rad - t.gap) / p.diameter[k]);
          });
        }
        return worst;
      },
      max_of);
}

// Sums each particle's contact forces and torques in canonical order: its pairs as j
// (by partner id), then its pairs as i (summed by the pair kernel), then the walls.
//
// The pairs as j are read through j_entries, scattered over the rows of the few hundred
// particles around k; each such result is asked of the memory kGatherAhead entries
// before it is summed, so that the reads overlap: once the result array outgrows the
// last-level cache (64,000 spheres) the gather waited for each (docs/BENCHMARKS.md).
constexpr uint32_t kGatherAhead = 64;

// Whether the pair arrays are large enough for prefetching to pay: below 2 MiB of
// results they stay in the caches, and the prefetches cost more than they save (a
// 600-sphere pour: its gather 1.51 -> 1.79 s with them). The shared 8,000-sphere pack
// (2.5 MB) and up prefetch.
inline bool pairs_outgrow_caches(const PairList& pl) { return pl.result.size() * sizeof(ContactForce) > (2u << 20); }

inline void prefetch_result(const ContactForce* c) {
  const char* first = reinterpret_cast<const char*>(c);
  __builtin_prefetch(first);
  __builtin_prefetch(first + sizeof(ContactForce) - 1);  // a record may span two lines
}

// Each particle's total force and torque: minus its pairs as j (`as_j(k, f, t)` adds
// those, in the order of the partners' ids), plus its row sums, plus its walls.
template <bool kFriction, bool kWalls, class AsJ>
void gather_rows(ParticleStore& p, const PairList& pl, const WallContacts& w, size_t n_owned, AsJ&& as_j) {
  parallel_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      Vec3 f, t;
      as_j(k, f, t);
      f += pl.row_sums[k].force;
      if constexpr (kFriction) t += pl.row_sums[k].torque;
      if constexpr (kWalls) {
        // A wall's result only where its flag says touching (a byte read, not 72 for most
        // particles): apart, it is zero, and the sums are never -0, so adding it would
        // leave their bits as they are.
        for (size_t i = 0; i < w.count; ++i) {
          if (!w.touching[i][k]) continue;
          f += w.result[i][k].force;
          if constexpr (kFriction) t += w.result[i][k].n_cross_ft;
        }
      }
      p.force[k] = f;
      if constexpr (kFriction)
        p.torque[k] = -(0.5 * p.diameter[k]) * t;
      else
        p.torque[k] = Vec3{};
    }
  });
}

// The pairs as j of the whole list, each read from its result. kSkipApart: only where
// its flag says touching (a pair apart adds +0, which leaves the sum's bits as they
// are): where few listed pairs touch (a pour's falling spheres) a byte instead of a
// record, at a branch the processor then predicts.
template <bool kFriction, bool kAhead, bool kSkipApart>
auto list_as_j(const PairList& pl) {
  return [&pl, n_entries = static_cast<uint32_t>(pl.j_entries.size())](size_t k, Vec3& f, Vec3& t) {
    for (uint32_t e = pl.j_offsets[k]; e < pl.j_offsets[k + 1]; ++e) {
      if constexpr (kAhead) {
        if (e + kGatherAhead < n_entries) prefetch_result(&pl.result[pl.j_entries[e + kGatherAhead]]);
      }
      if constexpr (kSkipApart) {
        if (!pl.touching[pl.j_entries[e]]) continue;
      }
      const ContactForce& c = pl.result[pl.j_entries[e]];
      f -= c.force;
      if constexpr (kFriction) t += c.n_cross_ft;
    }
  };
}

// Below this share of touching pairs the gather tests each pair's flag (kSkipApart).
constexpr double kSparseTouchingShare = 0.25;

template <bool kFriction, bool kWalls>
void gather_forces(ParticleStore& p, const PairList& pl, const WallContacts& w, size_t n_owned) {
  if (pl.close.valid) {
    // The close pairs' copies, in this order already (every other pair's result is zero).
    const ClosePairs& c = pl.close;
    gather_rows<kFriction, kWalls>(p, pl, w, n_owned, [&c](size_t k, Vec3& f, Vec3& t) {
      for (uint32_t e = c.j_offsets[k]; e < c.j_offsets[k + 1]; ++e) {
        f -= c.j_results[e].force;
        if constexpr (kFriction) t += c.j_results[e].torque;
      }
    });
    return;
  }
  // Without the prefetch where the arrays stay in the caches (even its untaken branch
  // cost a 600-sphere pour's gather 15 %).
  const bool sparse = pl.touching_share < kSparseTouchingShare;
  if (pairs_outgrow_caches(pl)) {
    if (sparse)
      gather_rows<kFriction, kWalls>(p, pl, w, n_owned, list_as_j<kFriction, true, true>(pl));
    else
      gather_rows<kFriction, kWalls>(p, pl, w, n_owned, list_as_j<kFriction, true, false>(pl));
  } else if (sparse) {
    gather_rows<kFriction, kWalls>(p, pl, w, n_owned, list_as_j<kFriction, false, true>(pl));
  } else {
    gather_rows<kFriction, kWalls>(p, pl, w, n_owned, list_as_j<kFriction, false, false>(pl));
  }
}

// Rolling resistance, a stage of its own after the gather (only scenes with
// contact.rolling_friction have it): every touching pair's rolling torque, from the
// normal force the pair kernel left in its result, summed per particle over its pairs as
// i (all rows: under MPI also the ghosts' pairs as i). Non-touching pairs lose their
// rolling history (cleared on the transition only, as the results are).
inline void evaluate_rolling_pairs(ParticleStore& p, PairList& pl, const RollingResistance& law, double dt,
                                   bool update) {
  parallel_parts(tbb::blocked_range<size_t>(0, p.size(), 256), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t a = r.begin(); a < r.end(); ++a) {
      Vec3 tsum;
      for (uint32_t k = pl.i_offsets[a]; k < pl.i_offsets[a + 1]; ++k) {
        if (!pl.touching[k]) {
          if (norm2(pl.history[kRolling][k]) != 0.0) pl.history[kRolling][k] = Vec3{};
          if (norm2(pl.roll_torque[k]) != 0.0) pl.roll_torque[k] = Vec3{};
          continue;
        }
        const uint32_t b = pl.j[k];
        const Vec3 del = p.position[a] - p.position[b];
        const double ra = 0.5 * p.diameter[a], rb = 0.5 * p.diameter[b];
        const double ma = p.mass[a], mb = p.mass[b];
        double meff = ma * mb / (ma + mb);
        if (p.is_frozen(a)) meff = mb;
        if (p.is_frozen(b)) meff = ma;
        const Vec3 t = law.torque(del, norm2(del), norm(pl.result[k].fn), p.angular_velocity[a] - p.angular_velocity[b],
                                  ra * rb / (ra + rb), meff, pl.history[kRolling][k], dt, update);
        pl.roll_torque[k] = t;
        tsum += t;
      }
      pl.partial_roll[a] = tsum;
    }
  });
}

// Adds each owned particle's rolling torques to the gathered torque, in canonical order:
// its pairs as j (by partner id), its pairs as i, then its walls (R_eff = R_i, m_eff = m_i).
template <class Walls>
void add_rolling_torques(ParticleStore& p, const PairList& pl, const WallContacts& w, const Walls* walls,
                         const RollingResistance& law, double dt, bool update, size_t n_owned) {
  parallel_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      Vec3 t;
      for (uint32_t e = pl.j_offsets[k]; e < pl.j_offsets[k + 1]; ++e) t -= pl.roll_torque[pl.j_entries[e]];
      t += pl.partial_roll[k];
      if (walls && !p.is_frozen(k)) {
        const Vec3 x = p.position[k];
        const double rad = 0.5 * p.diameter[k];
        walls->for_each_wall([&](const auto& wall, size_t i) {
          Vec3& xi = p.wall_history[kRolling][i][k];
          if (!w.touching[i][k]) {
            if (norm2(xi) != 0.0) xi = Vec3{};
            return;
          }
          const WallTouch c = wall.touch(x);
          t += law.torque(c.del, c.rsq, norm(w.result[i][k].fn), p.angular_velocity[k], rad, p.mass[k], xi, dt, update);
        });
      }
      p.torque[k] += t;
    }
  });
}

// Gravity -m g z and Stokes drag -b v, each compiled in only when the scene has it.
template <bool kGravity, bool kDrag>
void apply_body_forces(ParticleStore& p, double g, double b, size_t n_owned) {
  parallel_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      if constexpr (kGravity) p.force[k].z += p.mass[k] * -g;
      if constexpr (kDrag) p.force[k] -= b * p.velocity[k];
    }
  });
}

// The half-kick factors dt / 2m and dt / 2I (I = 0.4 m R^2) of particles [k, k + n), n at
// most kBlock, in one loop the compiler vectorizes: one at a time, their two divisions
// were most of a half-kick's cost. The same divisions, so the same bits.
struct KickFactors {
  static constexpr size_t kBlock = 16;
  double linear[kBlock], angular[kBlock];
  void fill(const ParticleStore& p, size_t k, size_t n, double dtf, double dtfrotate) {
    for (size_t l = 0; l < n; ++l) {
      linear[l] = dtf / p.mass[k + l];
      const double rad = 0.5 * p.diameter[k + l];
      angular[l] = dtfrotate / (rad * rad * p.mass[k + l]);
    }
  }
};

// Velocity Verlet as LAMMPS nve/sphere: half kick of v, drift of x, half kick of w; over
// the particles [begin, end).
template <bool kFrozen>
void first_half_of(ParticleStore& p, double dt, size_t begin, size_t end) {
  const double dtf = 0.5 * dt;
  const double dtfrotate = dtf / 0.4;
  KickFactors f;
  for (size_t b = begin; b < end; b += KickFactors::kBlock) {
    const size_t n = std::min(KickFactors::kBlock, end - b);
    f.fill(p, b, n, dtf, dtfrotate);
    for (size_t l = 0; l < n; ++l) {
      const size_t k = b + l;
      if constexpr (kFrozen) {
        if (p.frozen[k]) continue;
      }
      p.velocity[k] += f.linear[l] * p.force[k];
      p.position[k] += dt * p.velocity[k];
      p.angular_velocity[k] += f.angular[l] * p.torque[k];
    }
  }
}
template <bool kFrozen>
void integrate_first_half(ParticleStore& p, double dt, size_t n_owned) {
  parallel_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain),
                 [&](const tbb::blocked_range<size_t>& r) { first_half_of<kFrozen>(p, dt, r.begin(), r.end()); });
}

// Totals of a finished step: soundness, and the power of all forces (for the energy
// ledger), with gravity's and drag's shares.
struct StepTotals {
  bool ok = true;
  double power = 0.0, gravity_power = 0.0, drag_power = 0.0;
  MoveBounds predicted_moves;  // see integrate_second_half
  ExactSum kinetic;            // translational + rotational, as kinetic_energy_of
  int64_t mobile = 0;          // particles integrated (not frozen)
  bool moves_written = false;  // the predicted moves' bounds are in MoveReference::moved
  StepTotals operator+(const StepTotals& o) const {
    StepTotals t = *this;
    t.ok = ok && o.ok;
    t.moves_written = moves_written && o.moves_written;
    t.power += o.power, t.gravity_power += o.gravity_power, t.drag_power += o.drag_power;
    t.predicted_moves.join(o.predicted_moves);
    t.kinetic += o.kinetic;
    t.mobile += o.mobile;
    return t;
  }
};

// One particle's kinetic energy, translational and rotational (solid sphere); the one
// expression every kinetic sum uses, so that they agree to the bit.
inline double kinetic_energy_of(const ParticleStore& p, size_t k) {
  const double rad = 0.5 * p.diameter[k];
  return 0.5 * p.mass[k] * norm2(p.velocity[k]) + 0.5 * (0.4 * p.mass[k] * rad * rad) * norm2(p.angular_velocity[k]);
}

// One particle's terms of the power sums: contact power, gravity's, drag's.
struct PowerTerms {
  double power, gravity, drag;
};
inline PowerTerms power_terms(const ParticleStore& p, size_t k, double g, double b) {
  const Vec3& v = p.velocity[k];
  return {dot(p.force[k], v) + dot(p.torque[k], p.angular_velocity[k]), p.mass[k] * -g * v.z, -b * norm2(v)};
}
inline void add_power(const ParticleStore& p, size_t k, double g, double b, StepTotals& t) {
  const PowerTerms e = power_terms(p, k, g, b);
  t.power += e.power;
  t.gravity_power += e.gravity;
  t.drag_power += e.drag;
}

// A half kick's power sums over a part of the particles: those of its whole blocks of
// eight (from the part's first particle) in eight partial sums, the particle at offset o
// into lane o % 8, the lanes then added in order into the totals; the part's last
// particles (fewer than eight) after them one by one (add_power). The vector kernel keeps
// the lanes in registers: one sum a particle after another made a chain of dependent
// additions through the whole loop (a 1,000-sphere pour's second half-kick was 11 % of
// its samples); the scalar kernel adds the same terms in the same lanes, so both give the
// same bits. The sums are reports (the energy balance), cut by the parts like every
// reduction, so their last bits depend on the thread count; nothing else reads them.
struct PowerLanes {
  static constexpr size_t kLanes = 8;
  double power[kLanes] = {}, gravity[kLanes] = {}, drag[kLanes] = {};
  void add(size_t lane, const ParticleStore& p, size_t k, double g, double b) {
    const PowerTerms e = power_terms(p, k, g, b);
    power[lane] += e.power;
    gravity[lane] += e.gravity;
    drag[lane] += e.drag;
  }
  void add_into(StepTotals& t) const {
    auto in_order = [](const double* lanes) {
      double s = lanes[0];
      for (size_t l = 1; l < kLanes; ++l) s += lanes[l];
      return s;
    };
    t.power += in_order(power);
    t.gravity_power += in_order(gravity);
    t.drag_power += in_order(drag);
  }
};

// Where the next step's first half kick will put particle k, after this step's second
// half kick (dtfm = 0.5 dt / m: KickFactors): the same operations, so the same bits.
inline Vec3 next_position(const ParticleStore& p, size_t k, double dtfm, double dt) {
  Vec3 v_next = p.velocity[k];
  v_next += dtfm * p.force[k];
  Vec3 x_next = p.position[k];
  x_next += dt * v_next;
  return x_next;
}

// One particle's second half kick (integrate_second_half), its kick factors given: its
// velocities, and its share of the totals but the power sums (the caller adds those:
// PowerLanes); with `predict`, the rebuild prediction (against x_build, or a rebuild where
// there are none). The vector kernel's lanes do these operations in this order
// (core/integrate_avx512.hpp); its tails call this.
[[gnu::always_inline]] inline void second_half_one(ParticleStore& p, size_t k, double dtfm, double dtfrot, double dt,
                                                   const Container* box, double g, double b, const Vec3* x_build,
                                                   const uint8_t* wide, bool with_kinetic, StepTotals& t,
                                                   float* moved = nullptr) {
  p.velocity[k] += dtfm * p.force[k];
  const double rad = 0.5 * p.diameter[k];
  p.angular_velocity[k] += dtfrot * p.torque[k];
  const Vec3& x = p.position[k];
  const double sum = x.x + x.y + x.z + p.velocity[k].x + p.velocity[k].y + p.velocity[k].z + p.angular_velocity[k].x +
                     p.angular_velocity[k].y + p.angular_velocity[k].z;
  t.ok = t.ok && std::isfinite(sum);
  if (box) t.ok = t.ok && box->holds(x, rad);
  if (with_kinetic) t.kinetic.add(kinetic_energy_of(p, k));
  ++t.mobile;
  if (x_build) {
    const Vec3 d = next_position(p, k, dtfm, dt) - x_build[k];
    t.predicted_moves.box(wide && wide[k]).add(d);
    if (moved) moved[k] = move_bound(norm2(d));
  }
}

// What a second half kick needs besides the particles: its kick factors' numerators and
// the rebuild prediction's positions (predict: asked for; x_build: null where they do not
// fit the store, and then the prediction is a rebuild).
struct SecondHalf {
  double dtf, dtfrotate;
  bool predict;
  const Vec3* x_build;
  const uint8_t* wide;  // the wide spheres' flags (MoveReference), null where none is
  float* moved;         // the predicted moves' bounds (MoveReference), null where not asked
  SecondHalf(const ParticleStore& p, double dt, const std::vector<Vec3>* x_at_build,
             const std::vector<uint8_t>* wide_at, std::vector<float>* moved_at)
      : dtf(0.5 * dt),
        dtfrotate(0.5 * dt / 0.4),
        predict(x_at_build != nullptr),
        x_build(x_at_build && x_at_build->size() == p.size() ? x_at_build->data() : nullptr),
        wide(x_build && wide_at && wide_at->size() == p.size() ? wide_at->data() : nullptr),
        moved(x_build && moved_at && moved_at->size() == p.size() ? moved_at->data() : nullptr) {}
  // The totals a part starts from.
  StepTotals start() const {
    StepTotals t;
    t.predicted_moves.unknown = predict && !x_build;
    t.moves_written = moved != nullptr;
    return t;
  }
};

// The step's totals of a half kick over the owned particles, part by part.
template <class Part>
StepTotals totals_over_parts(size_t n_owned, const StepTotals& start, Part&& part) {
  return reduce_parts(tbb::blocked_range<size_t>(0, n_owned, kGrain), start, std::forward<Part>(part),
                      [](const StepTotals& x, const StepTotals& y) { return x + y; });
}

// Second half kick. ok is false when some particle is not finite (or, with a container,
// has left it: centre further out than one radius beyond the side wall or base).
// With x_at_build, also the bounds of the moves from there that the next step's first
// half (the same operations as integrate_first_half, so the same bits) will give the
// integrated particles: the next rebuild decision, known one step early so that ranks
// can agree on it with the step's other totals.
template <bool kFrozen>
StepTotals integrate_second_half(ParticleStore& p, double dt, const Container* box, double g, double b, size_t n_owned,
                                 const std::vector<Vec3>* x_at_build = nullptr, bool with_kinetic = true,
                                 const std::vector<uint8_t>* wide_at = nullptr, std::vector<float>* moved = nullptr) {
  const SecondHalf h(p, dt, x_at_build, wide_at, moved);
  return totals_over_parts(n_owned, h.start(), [&](const tbb::blocked_range<size_t>& r, StepTotals t) {
    KickFactors f;
    auto kick = [&](size_t k) {  // false for a frozen particle (nothing done)
      const size_t l = (k - r.begin()) % KickFactors::kBlock;
      if (l == 0) f.fill(p, k, std::min(KickFactors::kBlock, r.end() - k), h.dtf, h.dtfrotate);
      if constexpr (kFrozen) {
        if (p.frozen[k]) return false;
      }
      second_half_one(p, k, f.linear[l], f.angular[l], dt, box, g, b, h.x_build, h.wide, with_kinetic, t, h.moved);
      return true;
    };
    // The whole blocks of eight into the lanes, the rest one by one (PowerLanes).
    PowerLanes lanes;
    const size_t blocks_end = r.begin() + r.size() / PowerLanes::kLanes * PowerLanes::kLanes;
    for (size_t k = r.begin(); k < blocks_end; ++k)
      if (kick(k)) lanes.add((k - r.begin()) % PowerLanes::kLanes, p, k, g, b);
    lanes.add_into(t);
    for (size_t k = blocks_end; k < r.end(); ++k)
      if (kick(k)) add_power(p, k, g, b, t);
    return t;
  });
}

// The same totals without moving anything (after a force evaluation that starts a run).
inline StepTotals step_power(const ParticleStore& p, double g, double b, size_t n_owned) {
  StepTotals t;
  for (size_t k = 0; k < n_owned; ++k)
    if (!p.is_frozen(k)) add_power(p, k, g, b, t);
  return t;
}

}  // namespace granpack
