#pragma once
// What of the run this process holds, and how it agrees with the other processes: the
// whole run (WholeRun, one process) or one slab of it among MPI ranks (SlabShare: the
// owned particles then the ghosts, migration and balance at a rebuild, the ghost update
// overlapped with the pairs that need no ghost, the step's totals agreed in one
// reduction). Simulation calls it wherever the two differ, so that its own code has no
// branch on the number of ranks.
#include <algorithm>
#include <memory>
#include <optional>
#include <vector>

#include "core/domain.hpp"
#include "core/exact_sum.hpp"
#include "core/kernels.hpp"
#include "core/neighbor.hpp"
#include "core/observables.hpp"
#include "core/particles.hpp"
#include "core/scene_kernels.hpp"
#include "core/state_gather.hpp"
#include "core/step_graph.hpp"

namespace granpack {

// One rank's data, the Simulation's, as the share works on it: the particles (owned ones
// [0, n_owned), then ghosts), the pair list, the wall contacts, the neighbour finder.
struct RankData {
  ParticleStore& particles;
  PairList& pairs;
  WallContacts& walls;
  NeighborFinder& neighbors;
  size_t& n_owned;
};

// The deepest overlap over d each contact stage found, which the gather combines.
struct ContactOverlaps {
  double pairs = 0.0, interior_pairs = 0.0, walls = 0.0;
  double deepest() const { return std::max({pairs, interior_pairs, walls}); }
};

// The history of the touching pairs by id pair (what a rebuild carries), without the
// pairs of the particles flagged in `leaving` (indices of this store).
std::vector<PairHistory> touching_pair_history(const ParticleStore& p, const PairList& pairs,
                                               const std::vector<uint8_t>* leaving);

// Each owned particle's share of a step's work, as the slab balance weighs it: itself,
// its share of the pairs of the current list (more for those touching), its wall
// contacts (units and their measurement in core/run_share.cpp).
std::vector<int64_t> particle_costs(const ParticleStore& p, const PairList& pairs, const WallContacts& walls,
                                    size_t n_owned);

// The cost model corrected by what a rank measures, as LAMMPS' `fix balance ... weight
// time` does: the rank's seconds of work per step between two balances over the model's
// cost of its particles then. A slower core, or particles the model under-rates (a
// pour's falling spheres, whose per-particle stages it prices low), make the rank's
// particles weigh more, and the next cut gives it fewer. The fixed cost of a step counts
// as work too; the cut still converges (a rank's share moves by less than its error each
// time). Only where the slabs fall changes: no result depends on them.
class MeasuredCost {
 public:
  static constexpr double kNominalSeconds = 4.8e-9;  // a cost unit, as the model prices it
  static constexpr long kMinSteps = 8;               // fewer steps measure nothing
  // A step's work on this rank, in seconds.
  void add_step(double seconds) {
    seconds_ += seconds;
    ++steps_;
  }
  // Ends the interval: the rank's measured seconds per cost unit over the nominal, the
  // model's cost of its particles then being `cost` (averaged with the last interval's;
  // kept where too few steps were measured; forgotten where the rank holds no
  // particles). Starts the next interval.
  void end_interval(const std::vector<int64_t>& cost);
  bool measured() const { return factor_ > 0.0; }
  double factor() const { return measured() ? factor_ : 1.0; }
  // The weights for the balance, in 1/64 of a unit: the model's costs scaled by this
  // rank's factor over `mean`, the mean factor of the ranks that measured one (clamped to
  // 1/5-5). Only the ranks' ratios move the cut; the nominal unit is that of one machine
  // and one kernel (since made faster: the factors of the settled pack were 0.15 of it,
  // so that an absolute clamp held every rank at 1/5 and no core's speed counted).
  std::vector<int64_t> weights(const std::vector<int64_t>& cost, double mean) const;

 private:
  double seconds_ = 0.0;
  long steps_ = 0;
  double factor_ = 0.0;  // 0: not measured (or the rank held no particles)
};

// The check of BalanceCheck over the steps since the last rebuild or check: each rank's
// work (its seconds from the neighbour stage to the agreement, less the waits) summed
// over a window, and the rule on the ranks' totals. Pure, so that the rule is tested
// without MPI; the counting is the same on every rank (one add per agreed step, a
// restart at every rebuild), so all take the check at the same step.
class BalanceWatch {
 public:
  explicit BalanceWatch(BalanceCheck check) : check_(check) {}
  void add_step(double work_seconds) {
    work_seconds_ += work_seconds;
    ++steps_;
  }
  bool due() const { return check_.every_steps > 0 && steps_ >= check_.every_steps; }
  // The window's work in whole nanoseconds: integers, so that their sum and maximum over
  // the ranks are exact and every rank takes the same decision from them.
  int64_t work_ns() const { return static_cast<int64_t>(work_seconds_ * 1e9); }
  // Whether the slowest rank's work (max_ns) exceeds the threshold times the mean of the
  // `ranks` ranks' (sum_ns in all).
  bool calls_for_balance(int64_t max_ns, int64_t sum_ns, int ranks) const {
    return ranks > 1 && sum_ns > 0 &&
           static_cast<double>(max_ns) * ranks > check_.threshold * static_cast<double>(sum_ns);
  }
  void restart() {
    work_seconds_ = 0.0;
    steps_ = 0;
  }

 private:
  BalanceCheck check_;
  double work_seconds_ = 0.0;
  long steps_ = 0;
};

class RunShare {
 public:
  virtual ~RunShare() = default;
  virtual bool parallel() const = 0;

  // The particles this process starts from, given every particle of the run: all of them
  // in one process; under MPI rank 0 keeps them (the first rebuild distributes them).
  virtual void keep_initial_share(ParticleStore& p) const = 0;
  // Whether new particles enter here (every rank computes the same insertion; under MPI
  // rank 0 takes them in, its ghosts dropped first, and the next rebuild distributes them).
  virtual bool take_new_particles(RankData d) const = 0;
  // The positions (and wide spheres) the end of a step compares with to decide the next
  // step's rebuild (under MPI, so that the ranks agree on it with the step's other
  // totals); null positions: decided at the step itself.
  virtual MoveReference rebuild_prediction(const NeighborFinder& n) const = 0;
  // Where the end of a step also writes its predicted moves for the next step's pair
  // evaluation (MoveReference::moved): null where that step measures them itself.
  virtual std::vector<float>* predicted_moves_into(PairList&) const { return nullptr; }

  // A step begins (its first half kick comes next): under MPI the rank's measured work
  // of the step counts from here.
  virtual void step_begins() {}
  // The neighbour stage of a step: whether the list is rebuilt (on every rank or on none),
  // and the rebuild; without one, under MPI, the ghosts' update sets off.
  virtual bool refresh_neighbors(RankData d) = 0;
  // Removes the flagged particles (indices of this rank's store) between steps and
  // rebuilds the list.
  virtual void remove(RankData d, const std::vector<uint8_t>& leaving) = 0;
  // The particles were replaced or restored from outside: under MPI the next step
  // distributes them; frozen_anywhere gives every rank the frozen handling.
  virtual void particles_replaced(RankData d, bool frozen_anywhere) const = 0;

  // The stages that evaluate the pairs and the walls (has_walls) into g, their overlaps
  // into `overlaps` (which must outlive the graph).
  virtual void add_contact_stages(StepGraph& g, const SceneKernels& k, bool has_walls, ContactOverlaps& overlaps,
                                  RankData d) = 0;
  // The end of a step: the totals that steer the run and the deepest overlap, agreed over
  // the ranks (with the next step's rebuild decision).
  virtual void agree_step(StepTotals& totals, double& max_overlap) = 0;
  // What the last step agreed for the next no longer holds: the particles changed.
  virtual void forget_agreement() = 0;
  // Rebuilds made to rebalance the ranks between those the moves called for (BalanceCheck).
  virtual long balance_rebuilds() const = 0;

  // Every rank's owned particles with zlo <= z < zhi, on every rank (for insertion).
  virtual ParticleStore particles_between(const ParticleStore& p, size_t n_owned, double zlo, double zhi) const = 0;
  // Under MPI the whole run's contacts gathered on rank 0 in id order; none in one process.
  virtual std::optional<GatheredContacts> gather(const ContactView& v) const = 0;

  // Over the ranks (the value itself in one process).
  virtual double max(double x) const = 0;
  virtual int64_t max(int64_t x) const = 0;
  virtual double sum(double x) const = 0;  // not exact: for reports only
  virtual int64_t sum(int64_t x) const = 0;
  virtual ExactSum sum(const ExactSum& x) const = 0;
  virtual void sum(double* values, int n) const = 0;  // element-wise, in place
};

// A SlabShare when domain spans several ranks, else a WholeRun.
std::unique_ptr<RunShare> make_run_share(Domain* domain, double skin);

}  // namespace granpack
