#pragma once
// Domain decomposition over MPI ranks: slabs along z (silos are tall), boundaries at the
// quantiles of the particles' cost (the particle, its pairs, its contacts), recomputed at
// every neighbour rebuild so that they follow a growing pile. A rank owns the particles
// of its slab and holds exact copies (ghosts) of the particles within the cutoff of it,
// which only the ranks of nearby slabs send. Results do not depend on the decomposition:
// every pair is evaluated identically wherever it is evaluated, each particle sums its
// contacts in id order, and the sums that steer the run are exact (docs/SCALING.md).
#include <mpi.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "core/contact_history.hpp"
#include "core/exact_sum.hpp"
#include "core/move_bounds.hpp"
#include "core/node_mailbox.hpp"
#include "core/particles.hpp"

namespace granpack {

// The history of one touching pair, by ids, with the heights of both particles when it
// was taken: it travels to the owners of both after a migration.
struct PairHistory {
  int64_t i, j;
  double zi = 0.0, zj = 0.0;
  ContactHistory history;
};

// Slab boundaries that split a histogram of cost over z into `parts` shares as equal as
// the bins allow: parts-1 upper bounds, each a bin edge, and the largest share over the
// mean (1 is perfect balance). Pure, so that the rule is tested without MPI.
struct SlabCut {
  std::vector<double> bounds;
  double imbalance = 1.0;
};
SlabCut cut_slabs(const std::vector<int64_t>& cost_per_bin, double zlo, double zhi, int parts);

// Open MPI's shared-memory transport sends a message of more than 4 KB by default through
// a system call that copies it out of the other process (CMA): a pour's ghost exchange at
// every step (100-400 spheres of a slab face, 7-30 KB) then spends microseconds in the
// kernel. Sets, before MPI_Init, eager messages up to 32 KB copied through the shared
// segment and no single-copy call above (a 1,000-sphere pour on 2 ranks 29.5 -> 22.2 s,
// docs/BENCHMARKS.md); as defaults only: what the user set (environment, mpirun --mca)
// wins, and other MPI libraries ignore the names.
void prefer_eager_shared_memory();

// What every rank needs after a step, agreed in one reduction: maxima (the largest
// overlap; flags as 0 or 1), the bounds of the next step's moves and exact sums.
struct StepAgreement {
  double max_overlap = 0.0, unsound = 0.0;
  MoveBounds moves;  // the next step's, predicted: joined
  ExactSum kinetic;
  int64_t mobile = 0;
};

// How the step's exchanges travel (the ghost update, the agreement): through memory the
// ranks share where they all run on one machine (NodeMailbox), else as MPI messages; or
// as messages always. The results are the same to the bit.
enum class StepExchange { kSharedWhereOneMachine, kMessages };

// When the ranks rebalance between rebuilds (a rebuild always does): every `every_steps`
// steps without one they compare their work over those steps, and where the slowest
// rank's exceeds `threshold` times the mean, the next step rebuilds and the slabs move
// to the measured cost (0 steps: at rebuilds only). A dense pack rebuilds rarely (the
// shared settled pack once in 20,000 steps), while the cores under the ranks of a shared
// machine change speed: there the slabs made at its one rebuild left one rank 1.3x the
// other's work (docs/BENCHMARKS.md). A rebuild of that pack costs some 40 steps on 2
// ranks, hence a check every 1,000. As LAMMPS' `fix balance` with its Nfreq and thresh.
struct BalanceCheck {
  long every_steps = 1000;
  double threshold = 1.05;
};

class Domain {
 public:
  explicit Domain(MPI_Comm comm = MPI_COMM_WORLD, StepExchange exchange = StepExchange::kSharedWhereOneMachine,
                  BalanceCheck balance_check = {});
  ~Domain();
  Domain(const Domain&) = delete;
  Domain& operator=(const Domain&) = delete;
  void agree(StepAgreement& a) const;  // in place: one MPI_Allreduce, or one shared gather
  // Whether the step's exchanges go through shared memory.
  bool shares_memory() const { return mailbox_ != nullptr; }
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool parallel() const { return size_ > 1; }
  // Ranks sharing this rank's machine (their threads share its cores).
  int ranks_on_node() const { return ranks_on_node_; }
  const BalanceCheck& balance_check() const { return balance_check_; }
  MPI_Comm comm() const { return comm_; }

  // Collectives.
  bool any(bool local) const;
  double max(double local) const;
  void max(double* values, int n) const;  // element-wise, in place
  void sum(double* values, int n) const;  // element-wise, in place; for reports only
  int64_t sum(int64_t local) const;
  int64_t max_int(int64_t local) const;
  double sum(double local) const;  // not exact: for reports only
  ExactSum sum(const ExactSum& local) const;
  MoveBounds join(const MoveBounds& local) const;  // exact: minima and maxima

  // New slab boundaries from every rank's owned particles and their costs (any positive
  // integers; a particle's share of the work).
  void balance(const ParticleStore& owned, const std::vector<int64_t>& cost);
  int owner_of(double z) const;
  // Whether height z of this rank's slab lies within cut of a face it shares with another
  // rank (where its particles meet ghosts).
  bool near_shared_face(double z, double cut) const { return z < slab_lo(rank_) + cut || z >= slab_hi(rank_) - cut; }
  double imbalance() const { return imbalance_; }                    // cost: max over mean per rank
  double particle_imbalance() const { return particle_imbalance_; }  // particles: max over mean
  // Ranks this one exchanges ghosts with (slabs closer than the ghost cut), ascending.
  const std::vector<int>& partners() const { return partners_; }

  // Sends every owned particle to the owner of its slab, and each touching pair's history
  // to the owners of both particles. p holds owned particles only, before and after.
  // fields: what a migrant takes along (kMigrantFields at a rebuild inside a step, whose
  // forces are recomputed; kAllFields between steps, where the next half kick reads them).
  void migrate(ParticleStore& p, std::vector<PairHistory>& history, FieldMask fields = kMigrantFields) const;

  // Appends to p (owned particles only) the ghosts the partner ranks send: their
  // particles within cut of this rank's slab. Remembers what to send for the updates.
  void build_ghosts(ParticleStore& p, double cut);
  // Refreshes the ghosts' positions, velocities and spins (every step), in two halves so
  // that work on the owned particles can run between them: begin posts the messages,
  // finish waits for them and writes the ghosts.
  void begin_ghost_update(const ParticleStore& p);
  void progress_ghost_update();  // lets the transport move the messages meanwhile
  void finish_ghost_update(ParticleStore& p, size_t n_owned);

  // Every rank's owned particles with zlo <= z < zhi, on every rank (for insertion).
  ParticleStore gather_near(const ParticleStore& p, size_t n_owned, double zlo, double zhi) const;
  // Rank 0's text (or flag) on every rank.
  void broadcast(std::string& text) const;
  bool broadcast(bool flag) const;
  // Items from every rank, concatenated in rank order on rank 0 (empty elsewhere).
  template <class T>
  std::vector<T> gather_to_root(const std::vector<T>& items) const {
    static_assert(std::is_trivially_copyable_v<T>);
    if (!parallel()) return items;
    const auto* b = reinterpret_cast<const std::byte*>(items.data());
    const auto all = gather_bytes_to_root(std::vector<std::byte>(b, b + items.size() * sizeof(T)));
    std::vector<T> out(all.size() / sizeof(T));
    if (!out.empty()) std::memcpy(out.data(), all.data(), all.size());
    return out;
  }

  // Runs f on rank 0 alone and tells every rank how it went: a failure there is raised
  // on every rank, with its kind and message, so no rank waits for one that stopped.
  void on_root(const std::function<void()>& f) const;

 private:
  using Bytes = std::vector<std::byte>;
  std::vector<std::byte> gather_bytes_to_root(const Bytes& mine) const;
  // out[r] to rank r, for the ranks with something to get; returns what arrived, in
  // source order.
  Bytes exchange_sparse(const std::vector<Bytes>& out) const;
  // With the partners only: out[k] goes to partners_[k]; returns what each one sent.
  std::vector<Bytes> exchange_with_partners(const std::vector<Bytes>& out) const;
  double slab_lo(int r) const;
  double slab_hi(int r) const;

  MPI_Comm comm_;
  BalanceCheck balance_check_;
  int rank_ = 0, size_ = 1;
  MPI_Datatype agreement_type_ = MPI_DATATYPE_NULL;
  MPI_Op agreement_op_ = MPI_OP_NULL;
  std::vector<double> bounds_;  // size_-1 upper bounds of slabs 0..size_-2
  double imbalance_ = 1.0, particle_imbalance_ = 1.0;
  int ranks_on_node_ = 1;
  std::vector<int> partners_;
  mutable uint64_t sparse_round_ = 0;              // the same on every rank: all take part in each
  std::vector<std::vector<uint32_t>> ghost_send_;  // per partner: local indices sent
  std::vector<uint8_t> ghost_send_run_;            // per partner: whether they are consecutive
  std::vector<size_t> ghost_recv_;                 // per partner: ghosts received
  // The update in flight between begin and finish.
  std::vector<Bytes> update_out_;
  Bytes update_in_;
  std::vector<MPI_Request> update_requests_;
  std::unique_ptr<NodeMailbox> mailbox_;           // null: the exchanges are messages
  mutable std::vector<StepAgreement> agreements_;  // every rank's, from the mailbox
};

}  // namespace granpack
