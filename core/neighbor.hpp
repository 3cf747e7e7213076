#pragma once
// Cell binning plus a Verlet pair list with a skin. At each rebuild particles are
// reordered by cell (z-major), pairs are stored once with the lower id first, and the
// history of surviving contacts (every channel the list keeps) is carried over.
#include <array>
#include <cstdint>
#include <vector>

#include "core/contact_history.hpp"
#include "core/contact_law.hpp"
#include "core/domain.hpp"
#include "core/particles.hpp"

namespace granpack {

// Pairs are sorted by i (storage index), and within one i by the partner's id, so the
// pairs of particle a as i are the contiguous range [i_offsets[a], i_offsets[a+1]).
// The pair kernel sums those itself (partial_force/torque); the gather adds, for each
// particle, the pairs in which it is j, listed in j_entries by the partner's id. Both
// orders are fixed by the ids, so the sums do not depend on the thread count.
struct PairList {
  std::vector<uint32_t> i, j;  // storage indices; id[i] < id[j]
  // The history channels the scene's laws keep (contact_history.hpp), one value per pair
  // in each; the arrays of the other channels stay empty.
  HistoryMask channels = 0;
  std::array<std::vector<Vec3>, kHistoryChannels> history;
  std::vector<ContactForce> result;                 // force of the last evaluation (zero when apart)
  std::vector<uint8_t> touching;                    // contact at the last evaluation
  std::vector<uint32_t> i_offsets;                  // size()+1 of the particles
  std::vector<uint32_t> j_offsets;                  // size()+1 of the particles
  std::vector<uint32_t> j_entries;                  // pair indices
  std::vector<Vec3> partial_force, partial_torque;  // per particle, its pairs as i
  // With rolling resistance only (the kRolling channel): the rolling torque on i of the
  // last evaluation, and per particle the sum of those of its pairs as i.
  std::vector<Vec3> roll_torque, partial_roll;
  // The largest |i - j| of a pair (build_pair_entries): every partner of particle a lies
  // within a +- partner_span in storage order.
  size_t partner_span = 0;

  size_t size() const { return i.size(); }
  bool keeps(size_t c) const { return has_channel(channels, c); }  // c: a HistoryChannel
  bool keeps_history() const { return channels != 0; }
  std::vector<Vec3>& shear() { return history[kSliding]; }
  const std::vector<Vec3>& shear() const { return history[kSliding]; }
  // Pair k's record, every channel (zero where not kept); and its assignment.
  ContactHistory history_of(size_t k) const;
  void set_history(size_t k, const ContactHistory& h);
  size_t bytes() const;
};

class NeighborFinder {
 public:
  explicit NeighborFinder(double skin) : skin_(skin) {}

  double skin() const { return skin_; }
  // True when some particle moved more than half the skin since the last rebuild.
  bool needs_rebuild(const ParticleStore& p) const;
  // Reorders the particles by cell (unless the store holds ghosts, which must stay
  // behind the n_owned owned particles in their order) and rebuilds the pairs, except
  // those between two ghosts; keeps the history of touching pairs in the channels of
  // `pairs`, from the old list or, after a migration, from `carried`.
  void rebuild(ParticleStore& p, PairList& pairs, size_t n_owned = SIZE_MAX,
               const std::vector<PairHistory>* carried = nullptr);
  long rebuild_count() const { return rebuilds_; }
  // Forces a rebuild at the next check (after particles were replaced).
  void invalidate() { x_at_build_.clear(); }

  // Restore the positions of the last rebuild (for an exact resume).
  const std::vector<Vec3>& positions_at_build() const { return x_at_build_; }
  void set_positions_at_build(std::vector<Vec3> x) { x_at_build_ = std::move(x); }

 private:
  double skin_;
  std::vector<Vec3> x_at_build_;
  long rebuilds_ = 0;
};

// Sorts the particles by cell (z-major), stably: the order depends on positions only.
void sort_by_cell(ParticleStore& p, double cell);

// Rebuilds the per-particle indexing (i_offsets, j_offsets, j_entries) from the pairs,
// which must be sorted by i; throws std::invalid_argument otherwise.
void build_pair_entries(const ParticleStore& p, PairList& pairs);

// Brute-force O(N^2) list of pairs closer than cutoff + skin; the oracle for tests.
std::vector<std::pair<int64_t, int64_t>> brute_force_pairs(const ParticleStore& p, double skin);

}  // namespace granpack
