// The share of the run one process holds (core/run_share.hpp), in one process: the
// whole run's rebuilds and removals, its reductions, and the pieces the slab share
// builds on (the history a rebuild carries, the balance's cost per particle). The slab
// share itself runs under MPI: tests/apps/mpi_test.cpp checks its bits on 1-4 ranks.
#include <gtest/gtest.h>

#include <algorithm>

#include "core/run_share.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

using test::sphere;
using test::store_of;

// Three spheres in a row: 1-2 touching (centres 0.9 apart), 2-3 merely near (1.1 apart,
// within the skin of 0.2), and a fourth far away.
ParticleStore row_of_spheres() {
  return store_of(
      {sphere(1, {0.0, 0.0, 5.0}), sphere(2, {0.9, 0.0, 5.0}), sphere(3, {2.0, 0.0, 5.0}), sphere(4, {9.0, 9.0, 5.0})});
}

struct Rank {
  ParticleStore particles;
  PairList pairs;
  WallContacts walls;
  NeighborFinder neighbors{0.2};
  size_t n_owned = 0;
  explicit Rank(ParticleStore p) : particles(std::move(p)), n_owned(particles.size()) {
    pairs.channels = history_bit(kSliding);
  }
  RankData data() { return {particles, pairs, walls, neighbors, n_owned}; }
};

// The pair index of ids (a, b), or pairs.size().
size_t pair_of(const Rank& r, int64_t a, int64_t b) {
  for (size_t k = 0; k < r.pairs.size(); ++k) {
    const int64_t i = r.particles.id[r.pairs.i[k]], j = r.particles.id[r.pairs.j[k]];
    if ((i == a && j == b) || (i == b && j == a)) return k;
  }
  return r.pairs.size();
}

// The moves' bounds (MoveBounds): one sphere past half the skin keeps the list (the box of
// the moves spans its move alone); two past it the opposite ways do not.
TEST(WholeRun, RebuildsTheListOnlyWhenTheBoundsOfTheMovesExceedTheSkin) {
  auto share = make_run_share(nullptr, 0.2);
  ASSERT_FALSE(share->parallel());
  Rank r(row_of_spheres());
  EXPECT_TRUE(share->refresh_neighbors(r.data()));  // no list yet
  EXPECT_EQ(r.pairs.size(), 2u);                    // 1-2 and 2-3; 4 has no neighbour
  EXPECT_FALSE(share->refresh_neighbors(r.data()));
  auto move = [&](int64_t id, double dx) {
    for (size_t k = 0; k < r.particles.size(); ++k)
      if (r.particles.id[k] == id) r.particles.position[k].x += dx;
  };
  move(4, -0.11);  // more than skin / 2
  EXPECT_FALSE(share->refresh_neighbors(r.data()));
  move(1, 0.11);  // the box 0.22 wide
  EXPECT_TRUE(share->refresh_neighbors(r.data()));
  EXPECT_EQ(r.n_owned, r.particles.size());
  EXPECT_EQ(share->rebuild_prediction(r.neighbors).x, nullptr);  // decided at the step itself
}

// The moves since the rebuild are measured only where a sparse list's evaluation reads
// them; a dense one's are left unmeasured (the kernel then tests every pair).
TEST(WholeRun, MeasuresTheMovesForASparseListOnly) {
  auto share = make_run_share(nullptr, 0.2);
  Rank r(row_of_spheres());
  ASSERT_TRUE(share->refresh_neighbors(r.data()));
  EXPECT_TRUE(r.pairs.moves_valid);  // zero at the rebuild
  for (size_t k = 0; k < r.particles.size(); ++k) r.particles.position[k].z += 0.03;
  r.pairs.touching_share = 0.1;
  ASSERT_FALSE(share->refresh_neighbors(r.data()));
  EXPECT_TRUE(r.pairs.moves_valid);
  ASSERT_EQ(r.pairs.moved.size(), r.particles.size());
  for (float m : r.pairs.moved) EXPECT_GE(m, 0.03f);  // an upper bound of each move
  r.pairs.touching_share = 0.9;
  ASSERT_FALSE(share->refresh_neighbors(r.data()));
  EXPECT_FALSE(r.pairs.moves_valid);
}

TEST(WholeRun, RemovingParticlesKeepsTheHistoryOfTheContactsThatRemain) {
  auto share = make_run_share(nullptr, 0.2);
  ParticleStore p = row_of_spheres();
  p.append(sphere(5, {0.0, 0.9, 5.0}));  // touches sphere 1
  Rank r(std::move(p));
  share->refresh_neighbors(r.data());
  const size_t k12 = pair_of(r, 1, 2), k15 = pair_of(r, 1, 5);
  ASSERT_LT(k12, r.pairs.size());
  ASSERT_LT(k15, r.pairs.size());
  r.pairs.touching[k12] = r.pairs.touching[k15] = 1;
  r.pairs.shear()[k12] = {0.0, 0.0, 1e-3};
  r.pairs.shear()[k15] = {0.0, 0.0, 2e-3};

  std::vector<uint8_t> leaving(r.particles.size(), 0);
  for (size_t k = 0; k < r.particles.size(); ++k) leaving[k] = r.particles.id[k] == 2;
  share->remove(r.data(), leaving);

  ASSERT_EQ(r.particles.size(), 4u);
  EXPECT_EQ(r.n_owned, 4u);
  EXPECT_EQ(std::count(r.particles.id.begin(), r.particles.id.end(), 2), 0);
  EXPECT_EQ(pair_of(r, 1, 2), r.pairs.size());  // gone with sphere 2
  const size_t kept = pair_of(r, 1, 5);
  ASSERT_LT(kept, r.pairs.size());
  EXPECT_EQ(r.pairs.shear()[kept].z, 2e-3);  // carried through the rebuild
}

TEST(WholeRun, ReductionsAreTheValuesThemselves) {
  auto share = make_run_share(nullptr, 0.2);
  EXPECT_EQ(share->max(2.5), 2.5);
  EXPECT_EQ(share->max(int64_t{7}), 7);
  EXPECT_EQ(share->sum(int64_t{-3}), -3);
  EXPECT_EQ(share->sum(1.25), 1.25);
  ExactSum e;
  e.add(0.75);
  EXPECT_EQ(share->sum(e).value(), 0.75);
  double v[2] = {1.0, 2.0};
  share->sum(v, 2);
  EXPECT_EQ(v[0], 1.0);
  EXPECT_EQ(v[1], 2.0);
  Rank r(row_of_spheres());
  EXPECT_TRUE(share->take_new_particles(r.data()));
  EXPECT_FALSE(share->gather(ContactView{r.particles, r.pairs, r.walls, std::nullopt, r.n_owned}).has_value());
}

TEST(WholeRun, TheParticlesBetweenTwoHeightsAreThoseOfTheStore) {
  auto share = make_run_share(nullptr, 0.2);
  ParticleStore p = row_of_spheres();
  p.append(sphere(6, {0.0, 0.0, 7.0}));
  const ParticleStore between = share->particles_between(p, p.size(), 4.0, 6.0);
  EXPECT_EQ(between.id, (std::vector<int64_t>{1, 2, 3, 4}));
  EXPECT_EQ(share->particles_between(p, p.size(), 7.0, 8.0).id, std::vector<int64_t>{6});
}

TEST(RunShare, TheHistoryARebuildCarriesIsThatOfTheTouchingPairsNotLeaving) {
  Rank r(row_of_spheres());
  r.neighbors.rebuild(r.particles, r.pairs);
  const size_t k12 = pair_of(r, 1, 2), k23 = pair_of(r, 2, 3);
  r.pairs.touching[k12] = 1;  // 2-3 is listed but apart
  r.pairs.shear()[k12] = {1e-4, 0.0, 0.0};
  r.pairs.shear()[k23] = {5.0, 5.0, 5.0};  // not touching: not carried

  std::vector<PairHistory> h = touching_pair_history(r.particles, r.pairs, nullptr);
  ASSERT_EQ(h.size(), 1u);
  EXPECT_EQ(std::min(h[0].i, h[0].j), 1);
  EXPECT_EQ(std::max(h[0].i, h[0].j), 2);
  EXPECT_EQ(h[0].history[kSliding].x, 1e-4);
  EXPECT_EQ(h[0].zi, 5.0);

  std::vector<uint8_t> leaving(r.particles.size(), 0);
  for (size_t k = 0; k < r.particles.size(); ++k) leaving[k] = r.particles.id[k] == 1;
  EXPECT_TRUE(touching_pair_history(r.particles, r.pairs, &leaving).empty());

  PairList none;  // a frictionless scene keeps no history to carry
  EXPECT_TRUE(touching_pair_history(r.particles, none, nullptr).empty());
}

TEST(RunShare, TheBalanceWeighsParticlesByTheirPairsAndWallContacts) {
  Rank r(row_of_spheres());
  r.neighbors.rebuild(r.particles, r.pairs);
  r.pairs.touching[pair_of(r, 1, 2)] = 1;
  r.walls.resize(r.particles.size(), 2);
  std::vector<size_t> at(5);
  for (size_t k = 0; k < r.particles.size(); ++k) at[static_cast<size_t>(r.particles.id[k])] = k;
  r.walls.touching[kBaseSlot][at[4]] = 1;

  const std::vector<int64_t> cost = particle_costs(r.particles, r.pairs, r.walls, r.n_owned);
  ASSERT_EQ(cost.size(), 4u);
  // Units of half a listed pair's check: a particle 10, each listed pair 1 per end, 7 more
  // per end when it touches, a wall contact 17.
  EXPECT_EQ(cost[at[1]], 10 + 1 + 7);        // 1-2 touching
  EXPECT_EQ(cost[at[2]], 10 + (1 + 7) + 1);  // 1-2 touching, 2-3 near
  EXPECT_EQ(cost[at[3]], 10 + 1);            // 2-3 near
  EXPECT_EQ(cost[at[4]], 10 + 17);           // alone, on the base

  // Without a list (before the first rebuild) each particle costs itself.
  Rank fresh(row_of_spheres());
  EXPECT_EQ(particle_costs(fresh.particles, fresh.pairs, fresh.walls, fresh.n_owned), std::vector<int64_t>(4, 10));
}

// A rank whose steps take `factor` times what the model prices its particles at.
void measure(MeasuredCost& m, const std::vector<int64_t>& cost, double factor, long steps) {
  int64_t total = 0;
  for (int64_t c : cost) total += c;
  for (long s = 0; s < steps; ++s) m.add_step(factor * MeasuredCost::kNominalSeconds * static_cast<double>(total));
}

TEST(MeasuredCost, WeighsTheModelsCostsByTheMeasuredFactorOverTheRanksMean) {
  MeasuredCost m;
  const std::vector<int64_t> cost{10, 24, 17};
  m.end_interval(cost);
  EXPECT_FALSE(m.measured());
  EXPECT_EQ(m.weights(cost, 0.3), (std::vector<int64_t>{640, 1536, 1088}));  // nothing measured: the model's, in 1/64
  measure(m, cost, 0.2, 100);
  m.end_interval(cost);
  EXPECT_NEAR(m.factor(), 0.2, 1e-12);                                        // the first measurement as it is
  EXPECT_EQ(m.weights(cost, 0.2), (std::vector<int64_t>{640, 1536, 1088}));   // the mean rank's: the model's
  EXPECT_EQ(m.weights(cost, 0.1), (std::vector<int64_t>{1280, 3072, 2176}));  // twice the mean
  measure(m, cost, 0.4, 100);
  m.end_interval(cost);
  EXPECT_NEAR(m.factor(), 0.3, 1e-12);  // averaged with the last: (0.2 + 0.4) / 2
  measure(m, cost, 9.0, MeasuredCost::kMinSteps - 1);
  m.end_interval(cost);
  EXPECT_NEAR(m.factor(), 0.3, 1e-12);               // too few steps: kept
  EXPECT_EQ(m.weights(cost, 0.01)[0], 10 * 64 * 5);  // 30 times the mean: clamped to 5
  EXPECT_EQ(m.weights(cost, 3.0)[0], 10 * 64 / 5);   // a tenth: clamped to 1/5
}

TEST(MeasuredCost, ARankThatHeldNoParticlesStartsAfresh) {
  MeasuredCost m;
  const std::vector<int64_t> cost{10, 10};
  measure(m, cost, 5.0, 100);
  m.end_interval(cost);
  EXPECT_NEAR(m.factor(), 5.0, 1e-12);
  m.add_step(1.0);  // a rank without particles still steps
  m.end_interval({});
  EXPECT_FALSE(m.measured());  // the stale factor of particles long gone is forgotten
  EXPECT_TRUE(m.weights({}, 1.0).empty());
  measure(m, cost, 0.5, 100);
  m.end_interval(cost);
  EXPECT_NEAR(m.factor(), 0.5, 1e-12);
}

// The check between rebuilds: due after its steps (never at 0), and the slowest rank
// against the threshold times the mean.
TEST(BalanceWatch, ComparesTheSlowestRanksWorkWithTheMeanAfterItsSteps) {
  BalanceWatch w(BalanceCheck{3, 1.05});
  for (int s = 0; s < 2; ++s) w.add_step(1e-3);
  EXPECT_FALSE(w.due());
  w.add_step(2e-3);
  EXPECT_TRUE(w.due());
  EXPECT_EQ(w.work_ns(), 4000000);
  EXPECT_TRUE(w.calls_for_balance(4'300'000, 8'000'000, 2));   // 1.075 of the mean
  EXPECT_FALSE(w.calls_for_balance(4'100'000, 8'000'000, 2));  // 1.025
  EXPECT_FALSE(w.calls_for_balance(4'000'000, 4'000'000, 1));  // one rank: nothing to balance
  EXPECT_FALSE(w.calls_for_balance(0, 0, 2));                  // nothing measured
  w.restart();
  EXPECT_FALSE(w.due());
  EXPECT_EQ(w.work_ns(), 0);
  BalanceWatch never(BalanceCheck{0, 1.05});
  for (int s = 0; s < 1000; ++s) never.add_step(1e-3);
  EXPECT_FALSE(never.due());
}

}  // namespace
}  // namespace granpack
