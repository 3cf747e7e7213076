#include "core/run_share.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "core/tick_clock.hpp"

namespace granpack {

std::vector<PairHistory> touching_pair_history(const ParticleStore& p, const PairList& pairs,
                                               const std::vector<uint8_t>* leaving) {
  std::vector<PairHistory> history;
  if (!pairs.keeps_history()) return history;
  for (size_t k = 0; k < pairs.size(); ++k) {
    if (!pairs.touching[k]) continue;
    const uint32_t a = pairs.i[k], b = pairs.j[k];
    if (leaving && ((*leaving)[a] || (*leaving)[b])) continue;
    history.push_back({p.id[a], p.id[b], p.position[a].z, p.position[b].z, pairs.history_of(k)});
  }
  return history;
}

// The cost model of the balance, in units of half the cost of checking one listed pair
// (each pair is shared by its two particles), from stage timings on one thread of the
// shared settled pack: a listed pair that does not touch costs 4.8 ns (from the change
// with the skin: 3.4 more pairs per particle at skin 0.6 than at 0.2), a touching pair
// about 41 ns, a particle's own stages (integration, walls, body forces) about 23 ns.
constexpr int64_t kParticleCost = 10;      // 2 x 23 / 4.8
constexpr int64_t kListedPairCost = 1;     // per particle of the pair
constexpr int64_t kTouchingPairExtra = 7;  // per particle, beyond the listed cost (41 / 4.8 - 1)
constexpr int64_t kWallContactCost = 17;   // a whole contact, one particle: 2 x 41 / 4.8

std::vector<int64_t> particle_costs(const ParticleStore& p, const PairList& pairs, const WallContacts& walls,
                                    size_t n_owned) {
  std::vector<int64_t> cost(n_owned, kParticleCost);
  auto pair_cost = [&](uint32_t e) { return kListedPairCost + kTouchingPairExtra * pairs.touching[e]; };
  if (pairs.i_offsets.size() == p.size() + 1 && pairs.j_offsets.size() == p.size() + 1)
    for (size_t k = 0; k < n_owned; ++k) {
      for (uint32_t e = pairs.i_offsets[k]; e < pairs.i_offsets[k + 1]; ++e) cost[k] += pair_cost(e);
      for (uint32_t e = pairs.j_offsets[k]; e < pairs.j_offsets[k + 1]; ++e) cost[k] += pair_cost(pairs.j_entries[e]);
    }
  if (walls.size() == p.size())
    for (size_t w = 0; w < walls.count; ++w)
      for (size_t k = 0; k < n_owned; ++k) cost[k] += kWallContactCost * walls.touching[w][k];
  return cost;
}

void MeasuredCost::end_interval(const std::vector<int64_t>& cost) {
  int64_t total = 0;
  for (int64_t c : cost) total += c;
  if (total == 0) {
    factor_ = 0.0;  // what the rank measures next is of particles it gets now
  } else if (steps_ >= kMinSteps && seconds_ > 0.0) {
    const double per_cost = seconds_ / (static_cast<double>(steps_) * static_cast<double>(total));
    // Only a glitch of the clock could leave these bounds.
    const double measured = std::clamp(per_cost / kNominalSeconds, 1e-4, 1e4);
    factor_ = factor_ > 0.0 ? 0.5 * (factor_ + measured) : measured;
  }
  seconds_ = 0.0;
  steps_ = 0;
}

std::vector<int64_t> MeasuredCost::weights(const std::vector<int64_t>& cost, double mean) const {
  const double relative = measured() && mean > 0.0 ? std::clamp(factor_ / mean, 0.2, 5.0) : 1.0;
  // In 1/64 of a unit: a factor's resolution well below the cost of a particle.
  const double scale = 64.0 * relative;
  std::vector<int64_t> w(cost.size());
  for (size_t k = 0; k < cost.size(); ++k) w[k] = std::llround(static_cast<double>(cost[k]) * scale);
  return w;
}

namespace {

// Keeps the particles not flagged in `leaving` (of the first leaving.size() or fewer).
void drop_flagged(ParticleStore& p, const std::vector<uint8_t>& leaving, size_t n) {
  std::vector<uint8_t> keep(n);
  for (size_t k = 0; k < n; ++k) keep[k] = !leaving[k];
  p.filter(keep);
}

// Whether the step's pair evaluation may read the particles' moves since the rebuild:
// only over a sparse list (a dense pack's evaluation tests every pair, and measuring the
// moves, a square root and a store per particle, was 1.9 % of its step).
bool reads_moves(const PairList& pl) { return pl.touching_share < kSparseTouchingShare; }

// The whole run in one process: every particle owned, no ghosts, nothing to agree on.
class WholeRun final : public RunShare {
 public:
  bool parallel() const override { return false; }
  void keep_initial_share(ParticleStore&) const override {}
  bool take_new_particles(RankData) const override { return true; }
  MoveReference rebuild_prediction(const NeighborFinder&) const override { return {}; }

  bool refresh_neighbors(RankData d) override {
    // The moves since the rebuild come with the check where a sparse list will read them
    // (the vector pair kernel's filter); a rebuild zeroes them.
    const bool measure = reads_moves(d.pairs);
    const bool rebuild = d.neighbors.needs_rebuild(d.particles, measure ? &d.pairs.moved : nullptr);
    if (rebuild) d.neighbors.rebuild(d.particles, d.pairs);
    d.pairs.moves_valid = measure || rebuild;
    return rebuild;
  }
  void remove(RankData d, const std::vector<uint8_t>& leaving) override {
    const std::vector<PairHistory> history = touching_pair_history(d.particles, d.pairs, &leaving);
    drop_flagged(d.particles, leaving, d.particles.size());
    d.n_owned = d.particles.size();
    d.neighbors.rebuild(d.particles, d.pairs, SIZE_MAX, &history);
  }
  void particles_replaced(RankData, bool) const override {}
  long balance_rebuilds() const override { return 0; }

  void add_contact_stages(StepGraph& g, const SceneKernels& k, bool has_walls, ContactOverlaps& o, RankData) override {
    g.add(
        {"pair_forces", {"pair_list"}, {}, {"pair_contacts"}, [&o, pairs = k.pairs] { o.pairs = pairs(PairPass{}); }});
    // Walls after the pairs (optional need) rather than beside them: two loops sharing the
    // cores lose the cache affinity of the static partition (16.1 against 13.3 M
    // particle-steps/s at 2 threads on the shared packing, docs/BENCHMARKS.md).
    if (has_walls)
      g.add({"wall_forces", {"pair_list"}, {"pair_contacts"}, {"wall_contacts"}, [&o, walls = k.walls] {
               o.walls = walls();
             }});
  }
  void agree_step(StepTotals&, double&) override {}
  void forget_agreement() override {}

  ParticleStore particles_between(const ParticleStore& p, size_t, double zlo, double zhi) const override {
    ParticleStore out;
    for (size_t k = 0; k < p.size(); ++k)
      if (p.position[k].z >= zlo && p.position[k].z < zhi)
        out.append(
            {p.id[k], p.position[k], p.velocity[k], p.angular_velocity[k], p.diameter[k], p.mass[k], p.is_frozen(k)});
    return out;
  }
  std::optional<GatheredContacts> gather(const ContactView&) const override { return std::nullopt; }

  double max(double x) const override { return x; }
  int64_t max(int64_t x) const override { return x; }
  double sum(double x) const override { return x; }
  int64_t sum(int64_t x) const override { return x; }
  ExactSum sum(const ExactSum& x) const override { return x; }
  void sum(double*, int) const override {}
};

// One slab of the run among MPI ranks (core/domain.hpp).
class SlabShare final : public RunShare {
 public:
  SlabShare(Domain& domain, double skin) : domain_(domain), skin_(skin), watch_(domain.balance_check()) {}

  bool parallel() const override { return true; }
  void keep_initial_share(ParticleStore& p) const override {
    if (domain_.rank() != 0) p.filter(std::vector<uint8_t>(p.size(), 0));
  }
  bool take_new_particles(RankData d) const override {
    if (domain_.rank() != 0) return false;
    drop_ghosts(d);
    return true;
  }
  MoveReference rebuild_prediction(const NeighborFinder& n) const override { return n.move_reference(); }
  // A sparse list reads the moves: the second half kick writes them with its prediction
  // (where that prediction stands, the next neighbour stage need not measure them; a
  // 1,000-sphere pour on 2 ranks spent 2 % of its time measuring them).
  std::vector<float>* predicted_moves_into(PairList& pairs) const override {
    return reads_moves(pairs) ? &pairs.moved : nullptr;
  }

  void step_begins() override { step_start_ = TickClock::now(); }
  bool refresh_neighbors(RankData d) override {
    // The step's work counts its first half kick, per particle (a pour's top slab holds
    // the falling spheres: more particles for its pairs than the bottom's, 0.8 s more of
    // first half kicks on the 2,000-sphere pour).
    const uint64_t now = TickClock::now();
    kick_ticks_ = step_start_ != 0 && now > step_start_ ? now - step_start_ : 0;
    step_start_ = 0;
    work_from_ = now - kick_ticks_;
    timing_step_ = true;
    // The moves since the rebuild come with the check; those of the owned particles are
    // for the present positions (the ghosts' are a step old), so only the interior rows,
    // among owned particles alone, use them.
    moves_measured_ = reads_moves(d.pairs);
    // Where the last step agreed that this one keeps the list, the real moves only confirm
    // its prediction (the same operations, to the bit): a pass over the positions every
    // kConfirmEvery steps, not at every step (1.5 % of a dense pack's step on 2 ranks),
    // unless the list reads the moves and the prediction did not write them.
    const bool moves_written = moves_predicted_;
    moves_predicted_ = false;
    const bool confirm = !agreed_rebuild_ || (moves_measured_ && !moves_written) ||
                         (!*agreed_rebuild_ && ++steps_unconfirmed_ >= kConfirmEvery);
    std::optional<MoveBounds> owned;
    if (confirm) {
      steps_unconfirmed_ = 0;
      owned = d.neighbors.moves_since_build(d.particles, d.n_owned, moves_measured_ ? &d.pairs.moved : nullptr);
    }
    if (agree_on_rebuild(owned ? &*owned : nullptr)) {
      refresh(d, nullptr);
      moves_measured_ = true;  // zero at the rebuild's positions
      return true;
    }
    domain_.begin_ghost_update(d.particles);  // finished by the ghost_exchange stage
    ghost_update_pending_ = true;
    return false;
  }
  void remove(RankData d, const std::vector<uint8_t>& leaving) override { refresh(d, &leaving); }
  void particles_replaced(RankData d, bool frozen_anywhere) const override {
    if (frozen_anywhere) d.particles.enable_frozen();  // the same features on every rank
    d.neighbors.invalidate();                          // distribute the particles at the next step
  }

  void add_contact_stages(StepGraph& g, const SceneKernels& k, bool has_walls, ContactOverlaps& o, RankData d) override;
  void agree_step(StepTotals& t, double& max_overlap) override {
    // Every rank stops together, with the same message source: the overlap and the
    // soundness are agreed first, and the next step's rebuild with them (one reduction).
    double work = 0.0;
    if (timing_step_) {
      const uint64_t worked = TickClock::now() - work_from_;
      work = TickClock::seconds(worked > ghost_wait_ ? worked - ghost_wait_ : 0);
      measured_.add_step(work);
    }
    watch_.add_step(work);
    timing_step_ = false;
    ghost_wait_ = 0;
    StepAgreement a{max_overlap, t.ok ? 0.0 : 1.0, t.predicted_moves, t.kinetic, t.mobile};
    domain_.agree(a);
    max_overlap = a.max_overlap;
    t.ok = a.unsound == 0.0;
    agreed_moves_ = a.moves;
    moves_predicted_ = t.moves_written;
    agreed_rebuild_ = !a.moves.keep_list(skin_) || (t.ok && balance_due());
    t.kinetic = a.kinetic;
    t.mobile = a.mobile;
  }
  void forget_agreement() override {
    agreed_rebuild_.reset();
    moves_predicted_ = false;
  }
  long balance_rebuilds() const override { return balance_rebuilds_; }

  ParticleStore particles_between(const ParticleStore& p, size_t n_owned, double zlo, double zhi) const override {
    return domain_.gather_near(p, n_owned, zlo, zhi);
  }
  std::optional<GatheredContacts> gather(const ContactView& v) const override { return gather_in_id_order(domain_, v); }

  double max(double x) const override { return domain_.max(x); }
  int64_t max(int64_t x) const override { return domain_.max_int(x); }
  double sum(double x) const override { return domain_.sum(x); }
  int64_t sum(int64_t x) const override { return domain_.sum(x); }
  ExactSum sum(const ExactSum& x) const override { return domain_.sum(x); }
  void sum(double* values, int n) const override { domain_.sum(values, n); }

 private:
  static void drop_ghosts(RankData d) {
    std::vector<uint8_t> keep(d.particles.size(), 0);
    std::fill(keep.begin(), keep.begin() + static_cast<long>(d.n_owned), 1);
    d.particles.filter(keep);
  }
  // Every rank rebuilds or none does, on the bounds of every rank's moves (`owned`: this
  // rank's). The decision was agreed at the end of the last step from the predicted
  // positions, unless something changed the particles since (then it is agreed now, one
  // more reduction). The moves must be those predicted, to the bit: a rank whose
  // particles moved beyond the agreed bounds is a bug, and it stops the run rather than
  // miss a contact.
  // `owned` may be null where the decision was agreed (the prediction not confirmed).
  bool agree_on_rebuild(const MoveBounds* owned) {
    const std::optional<bool> agreed = agreed_rebuild_;
    agreed_rebuild_.reset();
    if (!agreed) return !domain_.join(*owned).keep_list(skin_);
    if (!*agreed && owned && !agreed_moves_.holds(*owned))
      throw std::logic_error("the particles moved beyond the bounds the step's prediction agreed on");
    return *agreed;
  }
  // At the end of a step without a rebuild to come: whether the window of the balance
  // check is full and calls for one (two integer reductions, every rank at the same step).
  bool balance_due() {
    if (!watch_.due()) return false;
    const int64_t mine = watch_.work_ns();
    const bool due = watch_.calls_for_balance(domain_.max_int(mine), domain_.sum(mine), domain_.size());
    watch_.restart();
    if (due) ++balance_rebuilds_;
    return due;
  }
  void refresh(RankData d, const std::vector<uint8_t>* leaving);
  void split_rows_at_ghosts(const RankData& d);
  size_t put_near_faces_last(ParticleStore& p, double cut) const;

  Domain& domain_;
  double skin_;
  // The rank's work of a step: from its first half kick to its agreement, less the
  // rebuild (whose collectives wait for the others) and the wait for the ghosts.
  MeasuredCost measured_;
  BalanceWatch watch_;
  long balance_rebuilds_ = 0;
  uint64_t work_from_ = 0;   // TickClock ticks
  uint64_t step_start_ = 0;  // 0: no step begun since the last neighbour stage
  uint64_t kick_ticks_ = 0;  // the first half kick of the step under way
  bool timing_step_ = false;
  uint64_t ghost_wait_ = 0;
  static constexpr long kConfirmEvery = 16;
  long steps_unconfirmed_ = 0;          // steps whose agreed prediction was not confirmed
  std::optional<bool> agreed_rebuild_;  // the next step's rebuild, agreed at the end of the last
  MoveBounds agreed_moves_;             // and the moves it was agreed on
  // Particles whose pairs as i involve no ghost (evaluated while the ghost update is in
  // flight) and the others with pairs (evaluated once it has arrived).
  std::vector<uint32_t> interior_rows_, boundary_rows_;
  size_t far_rows_ = 0;  // the owned particles far from the shared faces come first
  bool ghost_update_pending_ = false;
  bool moves_measured_ = false;   // at this step's neighbour stage
  bool moves_predicted_ = false;  // by the last step's second half kick, into PairList::moved
};

// Migration, balancing and new ghosts at a rebuild: the history of every touching pair
// travels by id pair, the owned particles are sorted by cell, the ghosts appended behind.
// With `leaving` (between steps), the flagged particles are removed first.
void SlabShare::refresh(RankData d, const std::vector<uint8_t>* leaving) {
  std::vector<PairHistory> history = touching_pair_history(d.particles, d.pairs, leaving);
  std::vector<int64_t> cost = particle_costs(d.particles, d.pairs, d.walls, d.n_owned);
  drop_ghosts(d);
  if (leaving) {
    drop_flagged(d.particles, *leaving, d.n_owned);
    size_t w = 0;
    for (size_t k = 0; k < d.n_owned; ++k)
      if (!(*leaving)[k]) cost[w++] = cost[k];
    cost.resize(w);
  }
  measured_.end_interval(cost);
  double factors[2] = {measured_.measured() ? measured_.factor() : 0.0, measured_.measured() ? 1.0 : 0.0};
  domain_.sum(factors, 2);  // each rank scales its own weights by it: no rank need agree on its bits
  domain_.balance(d.particles, measured_.weights(cost, factors[1] > 0.0 ? factors[0] / factors[1] : 1.0));
  watch_.restart();
  // A removal runs between steps: the next half kick reads the migrants' forces.
  domain_.migrate(d.particles, history, leaving ? kAllFields : kMigrantFields);
  double dmax = 0.0;
  for (double dia : d.particles.diameter) dmax = std::max(dmax, dia);
  dmax = domain_.max(dmax);
  sort_by_cell(d.particles, std::max(dmax + skin_, 1e-12));
  far_rows_ = put_near_faces_last(d.particles, dmax + skin_);
  d.n_owned = d.particles.size();
  domain_.build_ghosts(d.particles, dmax + skin_);
  // A wide sphere's partners within its reach must all be owned here.
  const double wide_cut = dmax + d.neighbors.wide_reach();
  d.neighbors.set_wide_region([this, wide_cut](const Vec3& x) { return !domain_.near_shared_face(x.z, wide_cut); });
  d.neighbors.rebuild(d.particles, d.pairs, d.n_owned, &history, true);  // the order the ghosts were sent in
  split_rows_at_ghosts(d);
  work_from_ = TickClock::now() - kick_ticks_;  // the rebuild's collectives wait for the others
  kick_ticks_ = 0;
}

// The owned particles in two blocks, each still by cell: those far from the faces the
// slab shares with other ranks, then those near them (within `cut`, the ghosts' reach).
// Returns the size of the first block: none of its particles can have a ghost partner.
size_t SlabShare::put_near_faces_last(ParticleStore& p, double cut) const {
  std::vector<uint32_t> order;
  order.reserve(p.size());
  std::vector<uint32_t> near;
  for (size_t k = 0; k < p.size(); ++k)
    (domain_.near_shared_face(p.position[k].z, cut) ? near : order).push_back(static_cast<uint32_t>(k));
  const size_t far = order.size();
  if (!near.empty() && far > 0) {
    order.insert(order.end(), near.begin(), near.end());
    p.permute(order);
  }
  return far;
}

// Interior rows: the far block's (put_near_faces_last), in one run of the list, so that
// the vector kernel meets long ranges of pairs rather than the fragments an interleaving
// of rows with and without ghost partners leaves (a pour on 2 ranks: 11 pairs a range).
// Boundary rows: the near block's and the ghosts'. A far row with a ghost partner (none
// should be) would still be a boundary row.
void SlabShare::split_rows_at_ghosts(const RankData& d) {
  interior_rows_.clear();
  boundary_rows_.clear();
  for (size_t a = 0; a < d.particles.size(); ++a) {
    const uint32_t first = d.pairs.i_offsets[a], last = d.pairs.i_offsets[a + 1];
    if (first == last) continue;  // no pairs as i: its partial sums stay zero
    bool ghost = a >= far_rows_;
    for (uint32_t k = first; k < last && !ghost; ++k) ghost = d.pairs.j[k] >= d.n_owned;
    (ghost ? boundary_rows_ : interior_rows_).push_back(static_cast<uint32_t>(a));
  }
}

void SlabShare::add_contact_stages(StepGraph& g, const SceneKernels& k, bool has_walls, ContactOverlaps& o,
                                   RankData d) {
  // The ghost update travels while the pairs among owned particles and the walls are
  // evaluated; the pairs with ghosts follow once it has arrived. The split changes no
  // sum: each particle's pairs as i stay together, in the same order.
  g.add({"pair_forces(interior)", {"pair_list"}, {}, {"interior_contacts"}, [this, &o, d, pairs = k.pairs] {
           // In slices, with a poke at MPI between them: a transport moves a large message
           // only inside an MPI call, so the ghost update travels during the slices. In
           // shared memory it is there once posted: one pass (a call's fixed costs once).
           const size_t slices = domain_.shares_memory() ? 1 : 4;
           const size_t n = interior_rows_.size();
           o.interior_pairs = 0.0;
           for (size_t s = 0; s < slices; ++s) {
             const size_t lo = n * s / slices, hi = n * (s + 1) / slices;
             d.pairs.moves_valid = moves_measured_;  // measured or zeroed at this step's neighbour stage
             const PairPass pass{Rows(interior_rows_).subspan(lo, hi - lo), s > 0};
             o.interior_pairs = std::max(o.interior_pairs, pairs(pass));
             if (ghost_update_pending_) domain_.progress_ghost_update();
           }
         }});
  if (has_walls)
    g.add({"wall_forces", {"pair_list"}, {"interior_contacts"}, {"wall_contacts"}, [&o, walls = k.walls] {
             o.walls = walls();
           }});
  g.add({"ghost_exchange", {"pair_list"}, {"interior_contacts", "wall_contacts"}, {"ghosts"}, [this, d] {
           if (!ghost_update_pending_) return;  // a rebuild step sent whole ghosts
           const uint64_t from = TickClock::now();
           domain_.finish_ghost_update(d.particles, d.n_owned);
           ghost_wait_ += TickClock::now() - from;
           ghost_update_pending_ = false;
         }});
  g.add({"pair_forces(boundary)", {"ghosts"}, {}, {"pair_contacts"}, [this, &o, d, pairs = k.pairs] {
           d.pairs.moves_valid = false;  // the ghosts' moves are not known
           o.pairs = pairs(PairPass{Rows(boundary_rows_), true});
         }});
}

}  // namespace

std::unique_ptr<RunShare> make_run_share(Domain* domain, double skin) {
  if (domain && domain->parallel()) return std::make_unique<SlabShare>(*domain, skin);
  return std::make_unique<WholeRun>();
}

}  // namespace granpack
