#pragma once
// How far the particles have moved since the neighbour list was built, as the list's
// validity test needs it. A pair the list left out was farther apart than its cut plus
// the skin; it cannot have come within its cut while |d_a - d_b| <= skin for the
// displacements d of its two particles. Two bounds on |d_a - d_b| are kept: twice the
// largest |d| (the classic test: no particle moved more than half the skin), and the
// diagonal of a box holding every d and the origin (the walls and the frozen spheres
// stand still, and the walls' candidates rely on |d| <= the diagonal). The list holds
// while either bound is within the skin. Where the particles move together the box is
// the sharper: a sphere falling onto a pile at rest stretches the box one way only, its
// diagonal about |d| against the classic 2 |d| (a pour rebuilds 25 % less often,
// docs/BENCHMARKS.md, "The list's test on the moves' box").
//
// The box starts as the cube of half-side kNearMove about the origin, and only the moves
// longer than that widen it: a settled pack's moves all lie within, and its step skips
// the box's six minima and maxima (they cost the second half kick 10 % under MPI). A box
// larger than the moves' own is as safe a bound, and the rule does not depend on which
// moves were taken together: minima and maxima are exact, so the bounds of a set do not
// depend on how it was split among threads or ranks, and every rank reaches the same
// decision. A displacement that is not a number is ignored here (the step's soundness
// check stops such a run).
//
// The wide spheres (NeighborFinder: fast, in free flight, listed with every partner within
// the wide reach of kWideReachOfSkin skins) have bounds of their own: a pair with one of
// them stays apart while the moves of all spheres, wide or not, keep within the wide
// reach; a pair of two others while theirs keep within the skin. A sphere falling onto a
// pile thus calls for a new list after about a wide reach rather than a skin (a pour of
// 1,000 spheres rebuilds 6,678 -> 3,900 times, docs/BENCHMARKS.md, "Wide spheres").
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/vec3.hpp"

namespace granpack {

// How far a wide sphere's list reaches, in skins.
constexpr double kWideReachOfSkin = 3.0;

// A box holding displacements and the origin, and their largest |d|^2.
struct MoveBox {
  static constexpr double kNearMove = 1.0 / 256.0;  // in d: 2 % of the default skin
  static constexpr double kNearMove2 = kNearMove * kNearMove;
  Vec3 lo{-kNearMove, -kNearMove, -kNearMove}, hi{kNearMove, kNearMove, kNearMove};
  double max_d2 = 0.0;

  void add(const Vec3& d) {
    const double d2 = norm2(d);
    max_d2 = std::max(max_d2, d2);  // (max_d2 < d2 ? d2 : max_d2): a NaN leaves it, as in lanes
    if (!(d2 > kNearMove2)) return;
    lo = {std::min(lo.x, d.x), std::min(lo.y, d.y), std::min(lo.z, d.z)};
    hi = {std::max(hi.x, d.x), std::max(hi.y, d.y), std::max(hi.z, d.z)};
  }
  void join(const MoveBox& o) {
    lo = {std::min(lo.x, o.lo.x), std::min(lo.y, o.lo.y), std::min(lo.z, o.lo.z)};
    hi = {std::max(hi.x, o.hi.x), std::max(hi.y, o.hi.y), std::max(hi.z, o.hi.z)};
    max_d2 = std::max(max_d2, o.max_d2);
  }
  bool holds(const MoveBox& o) const {
    return o.lo.x >= lo.x && o.lo.y >= lo.y && o.lo.z >= lo.z && o.hi.x <= hi.x && o.hi.y <= hi.y && o.hi.z <= hi.z &&
           o.max_d2 <= max_d2;
  }
  // Whether any two of the displacements differ by at most `cut`.
  bool within(double cut) const {
    const double cut2 = cut * cut;
    return !(4.0 * max_d2 > cut2) || !(norm2(hi - lo) > cut2);
  }
};

// The moves of the spheres that are not wide (the base: lo, hi, max_d2), of the wide ones
// (`wide`), and whether there were positions of the build to compare with (unknown:
// rebuild).
struct MoveBounds : MoveBox {
  MoveBox wide;
  bool unknown = false;

  // The box a sphere's moves go to.
  MoveBox& box(bool is_wide) { return is_wide ? wide : *this; }

  void join(const MoveBounds& o) {
    MoveBox::join(o);
    wide.join(o.wide);
    unknown = unknown || o.unknown;
  }
  // a joined with b, for reductions.
  static MoveBounds joined(MoveBounds a, const MoveBounds& b) {
    a.join(b);
    return a;
  }
  // Whether every displacement of `o` lies within these bounds.
  bool holds(const MoveBounds& o) const { return !o.unknown && MoveBox::holds(o) && wide.holds(o.wide); }
  // Whether no pair left out of a list with this skin (and the wide reach) can have come
  // within its cut.
  bool keep_list(double skin) const {
    if (unknown) return false;
    MoveBox all = *this;
    all.join(wide);
    return within(skin) && all.within(kWideReachOfSkin * skin);
  }
};

// What the gaps and moves of PairList are rounded by, in d: far more than the rounding
// of a float (6e-8 of a value below the skin) or of the distances.
constexpr double kMoveMargin = 1e-6;
// A move of squared length d2 rounded up to a float, as PairList::moved holds it.
inline float move_bound(double d2) { return static_cast<float>(std::sqrt(d2) * (1.0 + kMoveMargin) + kMoveMargin); }

// The positions the moves are measured from (the last rebuild's) and which spheres are
// wide there (a flag per sphere; empty where none is). With `moved`, the second half
// kick also writes there each owned particle's predicted move, rounded as measure_moves
// rounds it (the next step's list, sparse, reads them: its neighbour stage need not
// measure them again). A frozen sphere's entry is left as it was: it has not moved since
// it was last measured or zeroed at the rebuild, so that value still bounds its move.
struct MoveReference {
  const std::vector<Vec3>* x = nullptr;
  const std::vector<uint8_t>* wide = nullptr;
  std::vector<float>* moved = nullptr;
};

}  // namespace granpack
