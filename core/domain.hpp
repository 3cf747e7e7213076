#pragma once
// Domain decomposition over MPI ranks: slabs along z (silos are tall), boundaries at the
// particle-count quantiles, recomputed at every neighbour rebuild so that they follow a
// growing pile. A rank owns the particles of its slab and holds exact copies (ghosts) of
// the particles within the cutoff of it. Results do not depend on the decomposition:
// every pair is evaluated identically wherever it is evaluated, each particle sums its
// contacts in id order, and the sums that steer the run are exact (docs/SCALING.md).
#include <mpi.h>

#include <cstdint>
#include <vector>

#include "core/exact_sum.hpp"
#include "core/particles.hpp"

namespace granpack {

// Tangential history of one touching pair, by ids (travels with migrating particles).
struct PairHistory {
  int64_t i, j;
  Vec3 shear;
};

class Domain {
 public:
  explicit Domain(MPI_Comm comm = MPI_COMM_WORLD);
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool parallel() const { return size_ > 1; }
  MPI_Comm comm() const { return comm_; }

  // Collectives.
  bool any(bool local) const;
  double max(double local) const;
  int64_t sum(int64_t local) const;
  int64_t max_int(int64_t local) const;
  double sum(double local) const;  // not exact: for reports only
  ExactSum sum(const ExactSum& local) const;

  // New slab boundaries from the z of every rank's owned particles.
  void balance(const ParticleStore& owned);
  int owner_of(double z) const;
  double imbalance() const { return imbalance_; }  // max over mean particles per rank

  // Sends every owned particle to the owner of its slab, and each touching pair's history
  // to the owners of both particles. p holds owned particles only, before and after.
  void migrate(ParticleStore& p, std::vector<PairHistory>& history) const;

  // Appends to p (owned particles only) the ghosts other ranks send: their particles
  // within cut of this rank's slab. Remembers what to send for update_ghosts.
  void build_ghosts(ParticleStore& p, double cut);
  // Refreshes the ghosts' positions, velocities and spins (every step).
  void update_ghosts(ParticleStore& p, size_t n_owned) const;

  // Every rank's owned particles with zlo <= z < zhi, on every rank (for insertion).
  ParticleStore gather_near(const ParticleStore& p, size_t n_owned, double zlo, double zhi) const;
  // Rank 0's text (or flag) on every rank.
  void broadcast(std::string& text) const;
  bool broadcast(bool flag) const;
  // Rows of doubles from every rank, concatenated in rank order on rank 0.
  std::vector<double> gather_to_root(const std::vector<double>& rows) const;

 private:
  std::vector<double> exchange(const std::vector<std::vector<double>>& out) const;
  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
  std::vector<double> bounds_;  // size_-1 upper bounds of slabs 0..size_-2
  double imbalance_ = 1.0;
  std::vector<std::vector<uint32_t>> ghost_send_;  // local indices sent to each rank
};

}  // namespace granpack
