#pragma once
// Cell binning plus a Verlet pair list with a skin. At each rebuild particles are
// reordered by cell (z-major), pairs are stored once with the lower id first, and the
// history of surviving contacts (every channel the list keeps) is carried over.
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <vector>

#include "core/contact_history.hpp"
#include "core/contact_law.hpp"
#include "core/domain.hpp"
#include "core/move_bounds.hpp"
#include "core/particles.hpp"

namespace granpack {

// A force and an n x F_t, a cache line to itself: the vector kernel stores one with a
// single aligned store, which leaves its own values in `scratch`. A particle's sums over
// its pairs as i (PairList::row_sums).
struct alignas(64) ForceRecord {
  Vec3 force, torque;
  double scratch[2] = {0.0, 0.0};
};
// A close pair's force and n x F_t in the gather's order (ClosePairs::j_results): 48
// bytes, not a line of 64, since the stream outgrows the caches from 64,000 spheres on
// (there the gather 1.93 -> 1.68 s per 2,000 steps; the same at 8,000, docs/BENCHMARKS.md).
struct PairForce {
  Vec3 force, torque;
};

// The pairs of a list that were close to touching when last sorted out (use_close_pairs),
// in the list's order: pair (a, b) where its gap was below (g_a + g_b) / 2, each
// particle's close gap g being the common `gap`, or wider for a particle whose speed then
// would carry it 0.49 of that within kCloseLifeSteps steps (a pour's falling spheres), or
// unbounded for a ghost. While no particle has moved 0.49 of its g from where it was
// then, no other pair can touch: the vector kernel tests only these, and the gather sums
// only these (every other result is zero, and adding +0 changes no sum: the same bits).
// In the shared settled pack two pairs in three of the list are close at a gap of a tenth
// of the skin (docs/BENCHMARKS.md, "Close pairs"); every sphere's g is the common one.
struct ClosePairs {
  bool valid = false;
  bool off = false;      // not used with the present list
  bool gave_up = false;  // a set of the present list went stale too soon
  double gap = 0.0;      // the gap it was sorted out at
  long evaluations = 0;  // since then
  long builds = 0;       // since the list's last rebuild
  int failures = 0;      // lists in a row whose set went stale too soon (at most 6)
  int lists_to_skip = 0;
  std::vector<uint32_t> i, j, k;    // k: the pair's index in the list
  std::vector<uint8_t> touching;    // the list's flag of pair k[q], kept in step with it
  std::vector<uint32_t> offsets;    // per particle, its close pairs as i: [offsets[a], offsets[a+1])
  std::vector<uint32_t> j_offsets;  // per particle, its close pairs as j: [j_offsets[a], j_offsets[a+1]), by partner id
  // The force and n x F_t of the close pairs as j at e, in that order (zero when apart), kept by the
  // vector kernel beside (or, PairList::results_in_copies, instead of) the list's results:
  // the gather reads them in its order, one stream instead of a read of the result per
  // pair; j_slot[q]: close pair q's e.
  std::vector<PairForce> j_results;
  std::vector<uint32_t> j_slot;
  // Per pair of the list, its normal force where the kernel keeps the results in the
  // copies (PairList::results_in_copies; written for the touching close pairs only).
  std::vector<Vec3> fn;
  std::vector<Vec3> x_ref;          // the positions it was sorted out at
  std::vector<double> move_limit2;  // per particle, (0.49 g)^2: how far it may move from x_ref, squared
  size_t bytes() const;
  // For a rebuilt list: its set is sorted out afresh at the next evaluation, except that
  // after one went stale too soon the next 2, 4, ... 64 lists do without (a pour's falling
  // spheres stay fast over many rebuilds, and sorting out costs a third of an evaluation).
  void renew();
};

// Pairs are sorted by i (storage index), and within one i by the partner's id, so the
// pairs of particle a as i are the contiguous range [i_offsets[a], i_offsets[a+1]).
// The pair kernel sums those itself (row_sums); the gather adds, for each
// particle, the pairs in which it is j, listed in j_entries by the partner's id. Both
// orders are fixed by the ids, so the sums do not depend on the thread count.
struct PairList {
  std::vector<uint32_t> i, j;  // storage indices; id[i] < id[j]
  // The history channels the scene's laws keep (contact_history.hpp), one value per pair
  // in each; the arrays of the other channels stay empty.
  HistoryMask channels = 0;
  std::array<std::vector<Vec3>, kHistoryChannels> history;
  // The force of the last evaluation (zero when apart). Where results_in_copies, the
  // vector kernel in close mode left the touching pairs' results in the close set's
  // copies (ClosePairs::j_results and fn) rather than here, and settle_results() writes
  // them here when asked (the Simulation asks before it hands out its state): a write of
  // 72 bytes per touching pair and step that nothing reads between most steps (at 64,000
  // spheres the pair stage 8.2 -> 7.3 s per 2,000 steps, docs/BENCHMARKS.md). A cache,
  // hence mutable.
  mutable std::vector<ContactForce> result;
  mutable bool results_in_copies = false;
  std::vector<uint8_t> touching;      // contact at the last evaluation
  std::vector<uint32_t> i_offsets;    // size()+1 of the particles
  std::vector<uint32_t> j_offsets;    // size()+1 of the particles
  std::vector<uint32_t> j_entries;    // pair indices
  std::vector<ForceRecord> row_sums;  // per particle, its pairs as i
  // With rolling resistance only (the kRolling channel): the rolling torque on i of the
  // last evaluation, and per particle the sum of those of its pairs as i.
  std::vector<Vec3> roll_torque, partial_roll;
  // The largest |i - j| of a pair (build_pair_entries): every partner of particle a lies
  // within a +- partner_span in storage order.
  size_t partner_span = 0;
  ClosePairs close;  // renewed by build_pair_entries
  // Where the particles' moves since the rebuild are known (a run on one rank): per pair,
  // its gap at the rebuild (distance less the radii, rounded down by kMoveMargin), and per
  // particle an upper bound of how far it has moved since, for the present positions
  // while moves_valid (set by the step's neighbour stage, spent by the pair evaluation). A
  // pair whose gap exceeds the moves of its two particles is apart: the vector kernel
  // skips its contact test (in a pour nine pairs in ten of the list).
  std::vector<float> gap_at_build;
  std::vector<float> moved;
  bool moves_valid = false;
  // The share of the evaluated pairs that touched, as the last vector pair evaluation
  // found it (1 until one ran): the gather's choice of loop, never its results.
  double touching_share = 1.0;

  size_t size() const { return i.size(); }
  // The touching close pairs' results from their copies, where they are there.
  void settle_results() const;
  bool keeps(size_t c) const { return has_channel(channels, c); }  // c: a HistoryChannel
  bool keeps_history() const { return channels != 0; }
  std::vector<Vec3>& shear() { return history[kSliding]; }
  const std::vector<Vec3>& shear() const { return history[kSliding]; }
  // Pair k's record, every channel (zero where not kept); and its assignment.
  ContactHistory history_of(size_t k) const;
  void set_history(size_t k, const ContactHistory& h);
  size_t bytes() const;
};

// The wide spheres: at a rebuild, a sphere in free flight (no torque: no contact gave it
// one) whose speed against the median velocity would carry it half the skin within
// kWideListSteps steps is listed with every partner within the wide reach
// (kWideReachOfSkin skins) rather than the skin, and its moves are bounded apart from
// the others' (MoveBounds): a pour's falling spheres no longer call for a list every
// skin they fall. None where more than kWideShareLimit of the owned spheres would be
// wide, or where their pairs would number more than kWidePairsPerSphere per owned
// sphere (a dense or crowded flow: the longer lists would cost more than the rebuilds
// saved), nor where the run share says a sphere's partners within the reach might not
// all be its own (near a face shared with another rank).
constexpr double kWideListSteps = 1000.0;
constexpr double kWideShareLimit = 0.25;
constexpr double kWidePairsPerSphere = 2.0;

class NeighborFinder {
 public:
  // dt: the step, for the wide spheres' speed (0: none is wide).
  explicit NeighborFinder(double skin, double dt = 0.0)
      : skin_(skin), wide_speed_(dt > 0.0 ? skin / (2.0 * kWideListSteps * dt) : INFINITY) {}

  double skin() const { return skin_; }
  double wide_reach() const { return kWideReachOfSkin * skin_; }
  // The bounds of the moves of particles [0, n) since the last rebuild (unknown where the
  // store does not match it). With `moved`, each particle's move since then, rounded up,
  // for every particle of the store.
  MoveBounds moves_since_build(const ParticleStore& p, size_t n, std::vector<float>* moved = nullptr) const;
  // Whether the list still holds every pair that may touch, after moves within `b`.
  bool keeps_list(const MoveBounds& b) const { return b.keep_list(skin_); }
  // Whether the moves of every particle since the last rebuild call for a new list.
  bool needs_rebuild(const ParticleStore& p, std::vector<float>* moved = nullptr) const;
  // Reorders the particles by cell (unless the store holds ghosts, which must stay
  // behind the n_owned owned particles in their order, or `keep_order`: the caller has
  // ordered them) and rebuilds the pairs, except those between two ghosts; keeps the
  // history of touching pairs in the channels of `pairs`, from the old list or, after a
  // migration, from `carried`.
  void rebuild(ParticleStore& p, PairList& pairs, size_t n_owned = SIZE_MAX,
               const std::vector<PairHistory>* carried = nullptr, bool keep_order = false);
  long rebuild_count() const { return rebuilds_; }
  // Forces a rebuild at the next check (after particles were replaced).
  void invalidate() {
    x_at_build_.clear();
    forget_wide();
  }
  // Where a sphere may be wide at the next rebuilds; null: anywhere.
  using WideRegion = std::function<bool(const Vec3& x)>;
  void set_wide_region(WideRegion allowed) { wide_allowed_ = std::move(allowed); }
  // The wide spheres of the last rebuild: storage indices, ascending.
  const std::vector<uint32_t>& wide() const { return wide_; }
  // What the moves are measured from: the rebuild's positions and wide spheres.
  MoveReference move_reference() const { return {&x_at_build_, &wide_at_}; }

  // The positions of the last rebuild (for an exact resume), and their restoration (every
  // sphere then counts as not wide: a wider list than needed is as sound).
  const std::vector<Vec3>& positions_at_build() const { return x_at_build_; }
  void set_positions_at_build(std::vector<Vec3> x) {
    x_at_build_ = std::move(x);
    forget_wide();
  }

 private:
  void choose_wide(const ParticleStore& p, size_t n_owned);
  void forget_wide() { wide_.clear(), wide_at_.clear(); }
  double skin_;
  double wide_speed_;
  WideRegion wide_allowed_;
  std::vector<Vec3> x_at_build_;
  std::vector<uint32_t> wide_;    // the wide spheres, ascending
  std::vector<uint8_t> wide_at_;  // per sphere, whether wide (empty where none is)
  long rebuilds_ = 0;
};

// Each particle's move from x_ref, rounded up to a float (moved: resized to p.size());
// returns the bounds of the moves of particles [0, n).
// The moves of the wide spheres (flag set in `wide`, empty where none is) go to the
// bounds' wide box.
MoveBounds measure_moves(const ParticleStore& p, size_t n, const std::vector<Vec3>& x_ref, std::vector<float>& moved,
                         const std::vector<uint8_t>& wide = {});

// Sorts the particles by cell (z-major), stably: the order depends on positions only.
void sort_by_cell(ParticleStore& p, double cell);

// Rebuilds the per-particle indexing (i_offsets, j_offsets, j_entries) from the pairs,
// which must be sorted by i; throws std::invalid_argument otherwise.
void build_pair_entries(const ParticleStore& p, PairList& pairs);

// Whether the pair kernel may test only the close pairs of `pairs` at a common gap of `gap`
// (> 0), steps of `dt` (the speeds' horizon; 0: every particle at the common gap): sorts
// them out again where some particle has moved more than 0.49 of its close gap since the
// last time (the 2 % margin covers the rounding of the distances), or says no, for the
// rest of the list and some lists after it (ClosePairs::renew), once a set went stale
// within kCloseMinEvaluations evaluations. A pair left out that still touched at the last
// evaluation is apart now: its result, history and flag are cleared, as the kernel's test
// would. Under MPI the particles from n_owned on are ghosts, whose positions may be a step
// old while the interior rows are evaluated: their pairs are always close, so only the
// owned particles' moves count.
constexpr long kCloseMinEvaluations = 16;
// The close gap the kernels use, as a share of the skin.
constexpr double kCloseShareOfSkin = 0.1;
// The steps a set should last at the particles' speeds when sorted out: a sphere falling
// at 9 d/tau (a pour from 40 d) gets a close gap beyond the skin, every pair of its list,
// and the list's rebuild (at half the skin) comes before its move makes the set stale.
constexpr double kCloseLifeSteps = 128.0;
bool use_close_pairs(const ParticleStore& p, PairList& pairs, double gap, double dt = 0.0, size_t n_owned = SIZE_MAX);

// Brute-force O(N^2) list of pairs closer than cutoff + skin; the oracle for tests.
std::vector<std::pair<int64_t, int64_t>> brute_force_pairs(const ParticleStore& p, double skin);

}  // namespace granpack
