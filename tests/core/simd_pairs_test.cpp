// The AVX-512 pair kernel against the scalar one: the same bits in every output (results,
// touching flags, histories, per-particle sums, the overlap), for Hooke and Hertz, with
// and without the history update, through sticking, sliding, opening and closing contacts.
#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstring>
#include <random>

#include "core/kernels.hpp"
#include "core/lammps_data.hpp"
#include "core/pair_kernel_avx512.hpp"

namespace granpack {
namespace {

bool same_bits(const Vec3& a, const Vec3& b) { return std::memcmp(&a, &b, sizeof(Vec3)) == 0; }

// The shared settled pack, shaken so that contacts slide, open and close (velocities of
// `shake` d/tau, spins alike), with its pair list; with `spread`, its positions first
// scaled by 1 + spread about the origin (the axis, the base), so that most contacts open.
struct Shaken {
  ParticleStore p;
  PairList pl;
  std::vector<Vec3> x_build;  // the positions of the list's build
};
Shaken shaken_pack(double shake, double spread = 0.0, size_t ghosts = 0) {
  auto data = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
  Shaken s{std::move(data.particles), {}, {}};
  for (Vec3& x : s.p.position) x = (1.0 + spread) * x;
  std::mt19937_64 rng(7);
  std::normal_distribution<double> nd(0.0, shake);
  for (size_t k = 0; k < s.p.size(); ++k) {
    s.p.velocity[k] += Vec3{nd(rng), nd(rng), nd(rng)};
    s.p.angular_velocity[k] += Vec3{nd(rng), nd(rng), nd(rng)};
  }
  NeighborFinder nf(0.3);
  s.pl.channels = history_bit(kSliding);
  nf.rebuild(s.p, s.pl, s.p.size() - ghosts);
  s.x_build = nf.positions_at_build();
  return s;
}

// How the vector kernel used its close pairs over a comparison.
struct CloseUse {
  long evaluations = 0;  // that tested the close pairs only
  long builds = 0;       // times they were sorted out
  bool off = false;
};

// Counts the pairs of `pl` whose test the vector kernel skips with the present moves
// (apart at the last evaluation, their gap at the build beyond the two moves), and the
// others: worked out here from the rule, not from the kernel.
void count_skippable(const PairList& pl, size_t& skippable, size_t& due) {
  for (size_t k = 0; k < pl.size(); ++k) {
    const bool skip = !pl.touching[k] && pl.gap_at_build[k] > pl.moved[pl.i[k]] + pl.moved[pl.j[k]];
    (skip ? skippable : due) += 1;
  }
}

// One comparison of the vector kernel with the scalar one over 60 evaluations of a shaken
// pack. rows_split: evaluate in two calls over row subsets (as the MPI split does),
// alternating runs of rows so that the vector kernel's ranges break; the vector kernel's
// second call keeps the pair set its first chose (PairPass::later_in_step). close_gap: the
// vector kernel's (0: the whole list); the gather of each side is compared too.
// spread: shaken_pack's; a pack so spread that few listed pairs touch is evaluated as a
// sparse one (row sums over the touching pairs, a gather that skips those apart), which
// the comparison then checks it was at every step after the first. with_moves: the
// vector kernel is given the particles' moves since the build (PairList::moved, as the
// neighbour stage measures them) and skips the test of pairs they cannot have closed.
// ghosts: the last particles of the store are taken for another rank's ghosts (the list
// without pairs between two of them, the gather over the owned ones), as under MPI.
// hot_every: every so many particles is thrown at hot_speed d/tau and moves by its
// velocity times dt per evaluation (as a step moves it), the others 20 times that.
struct Case {
  double shake = 0.02, gamma_t = 10.0, mu = 0.5;
  bool rows_split = false;
  double close_gap = 0.0;
  double spread = 0.0;
  bool with_moves = false;
  size_t ghosts = 0;
  size_t hot_every = 0;
  double hot_speed = 3.0;
};

// How far the ghosts move per evaluation, in dt x velocity: twenty times as far as the owned
// particles (20), so that pairs with a ghost close within the life of a close set (left
// out of the set, they would be missed: the comparison fails).
constexpr double kGhostStride = 400.0;

template <class Factor>
void expect_same_as_scalar(const Case& cs, CloseUse* close_use = nullptr) {
  if constexpr (!kSimdPairs) {
    GTEST_SKIP() << "the build does not target AVX-512: no vector kernel to compare";
  } else {
    CloseUse use;
    using Law = SpringDashpot<Factor, true>;
    const Law law(2.0e5, 2.0e5 * 2.0 / 7.0, 50.0, cs.gamma_t, cs.mu);
    Shaken a = shaken_pack(cs.shake, cs.spread, cs.ghosts);
    auto hot = [&](size_t q) { return cs.hot_every > 0 && q % cs.hot_every == 0; };
    std::mt19937_64 rng(11);
    std::normal_distribution<double> nd;
    for (size_t q = 0; q < a.p.size(); ++q)
      if (hot(q)) {
        const Vec3 u{nd(rng), nd(rng), nd(rng)};
        a.p.velocity[q] = (cs.hot_speed / norm(u)) * u;
      }
    Shaken b = a;
    const size_t n_owned = a.p.size() - cs.ghosts;
    const double dt = 1e-4;
    size_t touching = 0, opened = 0, closed = 0, sliding = 0, hot_touching = 0;
    int sparse_steps = 0;
    double moved_most = 0.0;
    size_t skippable = 0, due = 0;  // with_moves: pairs apart the kernel may skip, and the rest
    std::vector<uint8_t> was = a.pl.touching;
    for (int step = 0; step < 60; ++step) {
      const bool update = step % 7 != 3;  // the first force evaluation of a run does not update
      if (cs.with_moves) {
        measure_moves(b.p, b.p.size(), b.x_build, b.pl.moved);
        moved_most = std::max(moved_most, static_cast<double>(*std::max_element(b.pl.moved.begin(), b.pl.moved.end())));
        count_skippable(b.pl, skippable, due);
      }
      double oa, ob;
      if (cs.rows_split) {
        std::vector<uint32_t> first, second;
        for (uint32_t q = 0; q < a.p.size(); ++q) ((q / 37) % 3 == 1 ? second : first).push_back(q);
        oa = evaluate_pairs<Law, true, false>(a.p, a.pl, law, dt, update, Rows(first));
        b.pl.moves_valid = cs.with_moves;  // every particle's position is the present one
        ob = evaluate_pairs_simd(b.p, b.pl, law, dt, update, PairPass{Rows(first)}, cs.close_gap, n_owned);
        // The ghosts' update arrives between the passes, as the ghost exchange's between
        // the interior and the boundary rows: the first pass chose the set with the
        // ghosts where they were a step before.
        for (Shaken* s : {&a, &b})
          for (size_t q = n_owned; q < s->p.size(); ++q) s->p.position[q] += kGhostStride * dt * s->p.velocity[q];
        oa = std::max(oa, evaluate_pairs<Law, true, false>(a.p, a.pl, law, dt, update, Rows(second)));
        b.pl.moves_valid = cs.with_moves;
        ob = std::max(
            ob, evaluate_pairs_simd(b.p, b.pl, law, dt, update, PairPass{Rows(second), true}, cs.close_gap, n_owned));
      } else {
        oa = evaluate_pairs<Law, true, false>(a.p, a.pl, law, dt, update);
        b.pl.moves_valid = cs.with_moves;
        ob = evaluate_pairs_simd(b.p, b.pl, law, dt, update, PairPass{}, cs.close_gap, n_owned);
        EXPECT_FALSE(b.pl.moves_valid);  // spent
      }
      use.evaluations += b.pl.close.valid;
      use.builds = std::max(use.builds, b.pl.close.builds);
      use.off = use.off || b.pl.close.off;
      ASSERT_EQ(std::memcmp(&oa, &ob, sizeof(double)), 0) << "step " << step;
      b.pl.settle_results();  // where close mode kept them in the copies
      sparse_steps += b.pl.touching_share < kSparseTouchingShare;
      for (size_t k = 0; k < a.pl.size(); ++k) {
        ASSERT_EQ(a.pl.touching[k], b.pl.touching[k]) << "pair " << k << " step " << step;
        ASSERT_TRUE(same_bits(a.pl.shear()[k], b.pl.shear()[k])) << "pair " << k << " step " << step;
        ASSERT_TRUE(same_bits(a.pl.result[k].force, b.pl.result[k].force)) << "pair " << k;
        ASSERT_TRUE(same_bits(a.pl.result[k].n_cross_ft, b.pl.result[k].n_cross_ft)) << "pair " << k;
        ASSERT_TRUE(same_bits(a.pl.result[k].fn, b.pl.result[k].fn)) << "pair " << k;
        touching += a.pl.touching[k];
        hot_touching += a.pl.touching[k] && (hot(a.pl.i[k]) || hot(a.pl.j[k]));
        opened += was[k] && !a.pl.touching[k];
        closed += !was[k] && a.pl.touching[k];
        const Vec3 ft = a.pl.result[k].ft();
        if (a.pl.touching[k] && norm(ft) >= cs.mu * norm(a.pl.result[k].fn) * (1 - 1e-12)) ++sliding;
      }
      WallContacts none;
      gather_forces<true, false>(a.p, a.pl, none, n_owned);
      gather_forces<true, false>(b.p, b.pl, none, n_owned);
      for (size_t q = 0; q < n_owned; ++q) {
        ASSERT_TRUE(same_bits(a.pl.row_sums[q].force, b.pl.row_sums[q].force)) << "particle " << q;
        ASSERT_TRUE(same_bits(a.pl.row_sums[q].torque, b.pl.row_sums[q].torque)) << "particle " << q;
        ASSERT_TRUE(same_bits(a.p.force[q], b.p.force[q])) << "particle " << q << " step " << step;
        ASSERT_TRUE(same_bits(a.p.torque[q], b.p.torque[q])) << "particle " << q << " step " << step;
      }
      was = a.pl.touching;
      // Move both packs alike: contacts open and close between evaluations (in a spread
      // pack, where few touch at first, those that closed open again once the spheres
      // turn back halfway).
      for (Shaken* s : {&a, &b})
        for (size_t q = 0; q < n_owned; ++q) {
          if (cs.spread > 0.0 && step == 30) s->p.velocity[q] = -1.0 * s->p.velocity[q];
          s->p.position[q] += (hot(q) ? 1.0 : 20.0) * dt * s->p.velocity[q];
        }
      if (!cs.rows_split)  // else they moved between the passes
        for (Shaken* s : {&a, &b})
          for (size_t q = n_owned; q < s->p.size(); ++q) s->p.position[q] += kGhostStride * dt * s->p.velocity[q];
    }
    // The comparison covered what it claims: contacts in every state, and the sparse
    // evaluation where the pack was spread.
    EXPECT_GT(touching, cs.spread > 0.0 ? 60u * 1000u : 60u * 8000u);
    EXPECT_GT(sliding, 1000u);
    EXPECT_GT(opened, 100u);
    EXPECT_GT(closed, 100u);
    if (cs.hot_every > 0) {
      EXPECT_GT(hot_touching, 60u * 100u);
    }
    if (cs.spread > 0.0 && cs.close_gap == 0.0) {
      EXPECT_EQ(sparse_steps, 60);
    }
    if (cs.with_moves) {
      EXPECT_GT(moved_most, 0.005);  // far enough for pairs to close and open
      // Both ways of the kernel's choice were taken, many times.
      EXPECT_GT(skippable, 60u * 1000u);
      EXPECT_GT(due, 60u * 100u);
    }
    if (close_use) *close_use = use;
  }
}

// The vector wall kernel against the scalar one on every wall contact: the shaken pack in
// its cylinder, or in a hopper whose cone cuts through it (deep overlaps, sliding) with its
// outlet open (the rim); contacts open and close as the pack moves.
// candidates: the vector kernel chooses its candidates at the first evaluation (as after a
// rebuild, within half a skin of 0.2 d) and tests only those from then on; the spheres
// move less than that over the comparison.
template <class Factor>
void expect_walls_same_as_scalar(const Container& box, double gamma_t, double mu, bool candidates = false) {
  if constexpr (!kSimdPairs) {
    GTEST_SKIP() << "the build does not target AVX-512: no vector kernel to compare";
  } else {
    using Law = SpringDashpot<Factor, true>;
    const Law law(2.0e5, 2.0e5 * 2.0 / 7.0, 50.0, gamma_t, mu);
    Shaken a = shaken_pack(0.05);
    a.p.enable_wall_history(history_bit(kSliding), box.wall_count());
    WallContacts wa;
    wa.resize(a.p.size(), box.wall_count());
    Shaken b = a;
    WallContacts wb = wa;
    if (candidates) {
      wb.choose_candidates = true;
      wb.candidate_reach = 0.1;
    }
    const double dt = 1e-4;
    size_t touching = 0, opened = 0, sliding = 0;
    for (int step = 0; step < 60; ++step) {
      const bool update = step % 7 != 3;
      const std::vector<std::vector<uint8_t>> was(wa.touching.begin(), wa.touching.end());
      const double oa = box.visit_walls([&](const auto& walls) {
        return evaluate_walls<Law, true, false>(a.p, wa, law, walls, dt, update, a.p.size());
      });
      const double ob = box.visit_walls(
          [&](const auto& walls) { return evaluate_walls_simd(b.p, wb, law, walls, dt, update, b.p.size()); });
      ASSERT_EQ(std::memcmp(&oa, &ob, sizeof(double)), 0) << "step " << step;
      if (candidates) {
        ASSERT_TRUE(wb.candidates_valid);
        for (size_t w = 0; w < box.wall_count(); ++w) {
          EXPECT_LT(wb.candidates[w].size(), b.p.size() / 4) << "wall " << w;  // the others skipped
          EXPECT_GT(wb.candidates[w].size(), 0u) << "wall " << w;
        }
      }
      for (size_t w = 0; w < box.wall_count(); ++w)
        for (size_t k = 0; k < a.p.size(); ++k) {
          ASSERT_EQ(wa.touching[w][k], wb.touching[w][k]) << "wall " << w << " particle " << k << " step " << step;
          ASSERT_TRUE(same_bits(a.p.wall_history[kSliding][w][k], b.p.wall_history[kSliding][w][k]))
              << "wall " << w << " particle " << k << " step " << step;
          const ContactForce &ca = wa.result[w][k], &cb = wb.result[w][k];
          ASSERT_TRUE(same_bits(ca.force, cb.force) && same_bits(ca.n_cross_ft, cb.n_cross_ft) &&
                      same_bits(ca.fn, cb.fn))
              << "wall " << w << " particle " << k << " step " << step;
          touching += wa.touching[w][k];
          opened += was[w][k] && !wa.touching[w][k];
          if (wa.touching[w][k] && norm(ca.ft()) >= mu * norm(ca.fn) * (1 - 1e-12)) ++sliding;
        }
      for (Shaken* s : {&a, &b})
        for (size_t q = 0; q < s->p.size(); ++q) s->p.position[q] += 20.0 * dt * s->p.velocity[q];
    }
    EXPECT_GT(touching, 60u * 500u);
    EXPECT_GT(opened, 20u);
    EXPECT_GT(sliding, 100u);
  }
}

// A hopper whose cone starts at cone_top inside the pack, its outlet open. Where the cone
// cuts deep, centres lie beyond it: a state the soundness check stops (the Hertz factor of
// a negative overlap is NaN, whose bits no kernel promises); Hooke's forces stay finite.
Container open_hopper(double cone_top) {
  Container h{10.0};
  h.shape = ContainerShape::hopper;
  h.hopper_half_angle = 30.0;
  h.cone_top = cone_top;
  h.outlet_diameter = 4.0;
  h.outlet_open = true;
  return h;
}

TEST(SimdWalls, CylinderMatchesTheScalarKernelBitForBit) {
  expect_walls_same_as_scalar<HookeFactor>(Container{10.0}, 10.0, 0.5);
}
TEST(SimdWalls, HookeThroughAnOpenHopperMatchesTheScalarKernelBitForBit) {
  expect_walls_same_as_scalar<HookeFactor>(open_hopper(6.0), 25.0, 0.3);
}
TEST(SimdWalls, HertzInAnOpenHopperMatchesTheScalarKernelBitForBit) {
  expect_walls_same_as_scalar<HertzFactor>(open_hopper(1.0), 25.0, 0.3);
}
// Each wall's candidates only (WallContacts::candidates), the cylinder's and base's vector
// tests and the cone's and rim's own, with the same bits.
TEST(SimdWalls, CandidatesOfACylinderMatchTheScalarKernelOnEveryParticle) {
  expect_walls_same_as_scalar<HookeFactor>(Container{10.0}, 10.0, 0.5, true);
}
TEST(SimdWalls, CandidatesOfAnOpenHopperMatchTheScalarKernelOnEveryParticle) {
  expect_walls_same_as_scalar<HookeFactor>(open_hopper(6.0), 25.0, 0.3, true);
}

TEST(SimdPairs, HookeMatchesTheScalarKernelBitForBit) { expect_same_as_scalar<HookeFactor>({.gamma_t = 0.0}); }
TEST(SimdPairs, HookeWithTangentialDampingMatchesTheScalarKernel) {
  expect_same_as_scalar<HookeFactor>({.shake = 0.05, .gamma_t = 25.0, .mu = 0.3});
}
TEST(SimdPairs, HertzMatchesTheScalarKernelBitForBit) { expect_same_as_scalar<HertzFactor>({}); }
TEST(SimdPairs, RowSubsetsAsTheMpiSplitMakesThemMatchTheScalarKernel) {
  expect_same_as_scalar<HookeFactor>({.rows_split = true});
}

// Where few listed pairs touch (a pour's falling spheres, a sedimenting cloud): the
// sparse evaluation, on the whole list and on row subsets.
TEST(SimdPairs, SparseContactsMatchTheScalarKernelBitForBit) {
  expect_same_as_scalar<HookeFactor>({.shake = 0.05, .spread = 0.002});
}
TEST(SimdPairs, SparseContactsOnRowSubsetsMatchTheScalarKernelBitForBit) {
  expect_same_as_scalar<HertzFactor>({.shake = 0.05, .rows_split = true, .spread = 0.002});
}

// With the moves since the build, in a sparse pack (where the kernel uses them): the test
// skipped where a pair's gap at the build exceeds the moves of its particles (nearly
// every pair at first, fewer as they move), on the whole list and on row subsets.
TEST(SimdPairs, SkippingPairsTheMovesCannotHaveClosedKeepsTheBits) {
  expect_same_as_scalar<HookeFactor>({.shake = 0.05, .spread = 0.002, .with_moves = true});
}
TEST(SimdPairs, SkippingPairsOnRowSubsetsKeepsTheBits) {
  expect_same_as_scalar<HookeFactor>({.shake = 0.05, .rows_split = true, .spread = 0.002, .with_moves = true});
}
TEST(SimdPairs, SkippingPairsWithHertzKeepsTheBits) {
  expect_same_as_scalar<HertzFactor>({.shake = 0.05, .spread = 0.002, .with_moves = true});
}

// Close pairs only, sorted out again as the pack moves (at most 0.49 of the gap between
// sortings; the fastest spheres move about 2e-4 d per evaluation at a shake of 0.02): the
// results, flags, histories and gathered forces those of the scalar kernel on the whole
// list, through contacts that open and close, with the close pairs in use throughout.
template <class Factor>
void expect_close_pairs_match(const Case& c) {
  if constexpr (!kSimdPairs) GTEST_SKIP() << "the build does not target AVX-512: no vector kernel to compare";
  CloseUse use;
  expect_same_as_scalar<Factor>(c, &use);
  EXPECT_EQ(use.evaluations, 60);
  EXPECT_GE(use.builds, 2);
  EXPECT_FALSE(use.off);
}
TEST(SimdPairs, CloseHookeMatchesTheScalarKernelBitForBit) {
  expect_close_pairs_match<HookeFactor>({.close_gap = 0.008});
}
TEST(SimdPairs, CloseHertzMatchesTheScalarKernelBitForBit) {
  expect_close_pairs_match<HertzFactor>({.shake = 0.05, .gamma_t = 25.0, .mu = 0.3, .close_gap = 0.02});
}
// As under MPI: the rows in two passes of a step, the second keeping the set the first
// chose, and a sixth of the particles another rank's ghosts, whose pairs stay in the set.
TEST(SimdPairs, CloseOnRowSubsetsWithGhostsMatchesTheScalarKernelBitForBit) {
  expect_close_pairs_match<HookeFactor>({.rows_split = true, .close_gap = 0.008, .ghosts = 1300});
}
// A twentieth of the spheres thrown at 3 d/tau, moving 0.018 d over the comparison,
// more than 0.49 of the common gap (0.004) within 13 evaluations: their close gaps are
// widened for their speed (0.078 d), so the set lasts as the slow spheres let it, and
// their pairs within it are tested at every evaluation.
TEST(SimdPairs, CloseWithFastSpheresMatchesTheScalarKernelBitForBit) {
  expect_close_pairs_match<HookeFactor>({.close_gap = 0.008, .hot_every = 20});
}
// The vector law's slip test against the scalar law's sqrt(fs2) > fn_cap, lane for lane:
// fs2 within a few units in the last place of fn_cap^2 on either side (where the test
// falls back on the square root), farther off, and zero, subnormal, huge, infinite and
// not-a-number values of either.
TEST(SimdPairs, SlipTestAgreesWithTheSquareRootEverywhere) {
  if constexpr (!kSimdPairs) {
    GTEST_SKIP() << "the build does not target AVX-512: no vector kernel to compare";
  } else {
    std::vector<double> caps{0.0, 1e-170, 1e-160, 1e-155,  1.5e-154, 1e-3,     0.37,
                             1.0, 2.5e3,  1e150,  1.2e154, 1e155,    INFINITY, NAN};
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> ud(-3.0, 3.0);
    for (int k = 0; k < 200; ++k) caps.push_back(std::pow(10.0, ud(rng)));
    std::vector<std::pair<double, double>> cases;  // (fs2, fn_cap)
    for (double cap : caps) {
      const double c2 = cap * cap;
      double up = c2, down = c2;
      for (int step = 0; step < 24; ++step) {  // the neighbours of fn_cap^2 a ulp apart
        cases.push_back({up, cap}), cases.push_back({down, cap});
        up = std::nextafter(up, INFINITY), down = std::nextafter(down, 0.0);
      }
      for (double f : {0.0, 0.5, 0.999, 1.001, 2.0}) cases.push_back({f * c2, cap});
      for (double fs2 : std::initializer_list<double>{0.0, 5e-324, 1e-320, 1e300, DBL_MAX, INFINITY, NAN})
        cases.push_back({fs2, cap});
    }
    size_t slipped = 0;
    for (size_t q = 0; q < cases.size(); q += 8) {
      alignas(64) double fs2[8] = {}, cap[8] = {}, mag[8];
      const unsigned lanes = static_cast<unsigned>(std::min<size_t>(8, cases.size() - q));
      for (unsigned l = 0; l < lanes; ++l) fs2[l] = cases[q + l].first, cap[l] = cases[q + l].second;
      const auto live = static_cast<__mmask8>((1u << lanes) - 1u);
      const simd::SlipTest t = simd::slip_test(_mm512_load_pd(fs2), _mm512_load_pd(cap), live);
      _mm512_store_pd(mag, t.fs_mag);
      for (unsigned l = 0; l < lanes; ++l) {
        const double fs_mag = std::sqrt(fs2[l]);
        const bool slip = fs_mag > cap[l];
        ASSERT_EQ(((t.slip >> l) & 1u) != 0, slip) << "fs2 " << fs2[l] << " fn_cap " << cap[l];
        if (slip) {
          EXPECT_EQ(std::memcmp(&mag[l], &fs_mag, sizeof(double)), 0) << "fs2 " << fs2[l];
        }
        slipped += slip;
      }
    }
    EXPECT_GT(slipped, cases.size() / 4);
  }
}

// A gap so small that the set goes stale within a few evaluations: the kernel gives the
// close pairs up (for this list and the next ones), with the same bits.
TEST(SimdPairs, CloseSetStaleTooSoonIsGivenUpWithTheSameBits) {
  if constexpr (!kSimdPairs) GTEST_SKIP() << "the build does not target AVX-512: no vector kernel to compare";
  CloseUse use;
  expect_same_as_scalar<HookeFactor>({.close_gap = 0.001}, &use);
  EXPECT_TRUE(use.off);
  EXPECT_GE(use.evaluations, 1);
  EXPECT_LT(use.evaluations, kCloseMinEvaluations);
}

}  // namespace
}  // namespace granpack
