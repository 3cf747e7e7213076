// Cell lists and Verlet lists against brute force.
#include <gtest/gtest.h>

#include <cstring>
#include <map>
#include <random>
#include <set>

#include "core/neighbor.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

ParticleStore random_store(size_t n, double box, uint32_t seed, bool with_frozen, bool poly) {
  std::mt19937 gen(seed);
  std::uniform_real_distribution<double> u(0.0, box), dd(0.7, 1.3);
  ParticleStore s;
  for (size_t k = 0; k < n; ++k) {
    const double d = poly ? dd(gen) : 1.0;
    s.append({static_cast<int64_t>(1000 + 7 * k), {u(gen), u(gen), u(gen)}, {}, {}, d, 1.0, with_frozen && k % 3 == 0});
  }
  return s;
}

std::vector<std::pair<int64_t, int64_t>> listed(const ParticleStore& p, const PairList& l) {
  std::vector<std::pair<int64_t, int64_t>> out;
  for (size_t k = 0; k < l.size(); ++k) {
    EXPECT_LT(p.id[l.i[k]], p.id[l.j[k]]);  // canonical: lower id first
    out.emplace_back(p.id[l.i[k]], p.id[l.j[k]]);
  }
  std::sort(out.begin(), out.end());
  return out;
}

class NeighborVsBruteForce : public ::testing::TestWithParam<std::tuple<bool, bool>> {};

TEST_P(NeighborVsBruteForce, SamePairs) {
  const auto [frozen, poly] = GetParam();
  for (uint32_t seed : {1u, 2u, 3u}) {
    ParticleStore p = random_store(1500, 12.0, seed, frozen, poly);
    NeighborFinder f(0.3);
    PairList l;
    f.rebuild(p, l);
    EXPECT_EQ(listed(p, l), brute_force_pairs(p, 0.3)) << "seed " << seed;
  }
}

INSTANTIATE_TEST_SUITE_P(Scenes, NeighborVsBruteForce, ::testing::Combine(::testing::Bool(), ::testing::Bool()));

TEST(Neighbor, FarOutliersCostNoMemoryAndLoseNoPair) {
  // Spheres 1e9 d and -1e9 d away from a random box: the grid stays a few cells per
  // particle (it would have asked for ~1e18 cells) and the pairs are still exact,
  // including a close pair among the far ones.
  ParticleStore p = random_store(1500, 12.0, 4, false, false);
  p.append({1, {0.0, 0.0, 1.0e9}, {}, {}, 1.0, 1.0, false});
  p.append({2, {0.5, 0.0, 1.0e9}, {}, {}, 1.0, 1.0, false});
  p.append({3, {-1.0e9, 3.0, -1.0e9}, {}, {}, 1.0, 1.0, false});
  NeighborFinder f(0.3);
  PairList l;
  f.rebuild(p, l);
  EXPECT_EQ(listed(p, l), brute_force_pairs(p, 0.3));
}

TEST(Neighbor, PairsAreIndexedByParticleInPartnerIdOrder) {
  ParticleStore p = random_store(800, 8.0, 9, false, false);
  NeighborFinder f(0.2);
  PairList l;
  f.rebuild(p, l);
  size_t listed_i = 0, listed_j = 0;
  for (size_t a = 0; a < p.size(); ++a) {
    int64_t last = -1;
    for (uint32_t k = l.i_offsets[a]; k < l.i_offsets[a + 1]; ++k, ++listed_i) {
      EXPECT_EQ(l.i[k], a);
      EXPECT_GT(p.id[l.j[k]], last);
      last = p.id[l.j[k]];
    }
    last = -1;
    for (uint32_t e = l.j_offsets[a]; e < l.j_offsets[a + 1]; ++e, ++listed_j) {
      EXPECT_EQ(l.j[l.j_entries[e]], a);
      EXPECT_GT(p.id[l.i[l.j_entries[e]]], last);
      last = p.id[l.i[l.j_entries[e]]];
    }
  }
  EXPECT_EQ(listed_i, l.size());
  EXPECT_EQ(listed_j, l.size());
  // The partner span is the farthest any pair reaches in storage order (the pair
  // kernel asks for the partners' fields that far ahead of its rows).
  size_t farthest = 0;
  for (size_t k = 0; k < l.size(); ++k)
    farthest = std::max<size_t>(farthest, l.i[k] > l.j[k] ? l.i[k] - l.j[k] : l.j[k] - l.i[k]);
  EXPECT_GT(farthest, 0u);
  EXPECT_EQ(l.partner_span, farthest);
}

// A set of close pairs that went stale too soon: the next 2, then 4, ... lists do without
// one; a set that lasted clears the count.
TEST(Neighbor, ClosePairsBackOffAfterSetsThatWentStaleTooSoon) {
  ClosePairs c;
  c.renew();
  EXPECT_FALSE(c.off);
  for (int failures = 1; failures <= 7; ++failures) {
    c.gave_up = c.off = true;
    c.renew();
    const int skipped = 1 << std::min(failures, 6);
    for (int l = 0; l < skipped; ++l) {
      EXPECT_TRUE(c.off) << "failure " << failures << ", list " << l;
      c.renew();
    }
    EXPECT_FALSE(c.off) << "failure " << failures;
  }
  c.builds = 1;  // this list's set lasted
  c.renew();
  EXPECT_EQ(c.failures, 0);
  c.gave_up = c.off = true;
  c.renew();
  EXPECT_EQ(c.lists_to_skip, 2);
}

// A rebuild is needed only where both bounds of the moves (MoveBounds) exceed the skin:
// twice the largest move, and the diagonal of the moves' box with the origin in it.
TEST(Neighbor, RebuildNeededOnlyWhenBothBoundsOfTheMovesExceedTheSkin) {
  ParticleStore p = random_store(100, 5.0, 4, false, false);
  NeighborFinder f(0.2);
  PairList l;
  f.rebuild(p, l);
  const std::vector<Vec3> x0 = p.position;
  EXPECT_FALSE(f.needs_rebuild(p));
  p.position[10].x += 0.15;  // past half the skin, alone: the box 0.15 long
  EXPECT_FALSE(f.needs_rebuild(p));
  p.position[20].y -= 0.12;  // the box's diagonal 0.192
  EXPECT_FALSE(f.needs_rebuild(p));
  p.position[20].y -= 0.02;  // 0.205
  EXPECT_TRUE(f.needs_rebuild(p));
  p.position[20] = x0[20];
  p.position[10].x += 0.04;  // 0.19 alone
  EXPECT_FALSE(f.needs_rebuild(p));
  p.position[10].x += 0.02;  // 0.21: past the skin, which the walls' candidates allow
  EXPECT_TRUE(f.needs_rebuild(p));
  // Three moves of 0.099 along the diagonals of three faces: a box 0.24 across, but no
  // two spheres closer by more than 0.198.
  p.position = x0;
  p.position[30] += Vec3{0.07, 0.07, 0.0};
  p.position[40] += Vec3{-0.07, 0.0, 0.07};
  p.position[50] += Vec3{0.0, -0.07, -0.07};
  EXPECT_FALSE(f.needs_rebuild(p));
  p.position[50] += Vec3{0.0, -0.002, -0.002};
  EXPECT_TRUE(f.needs_rebuild(p));
}

// Whatever the moves, a list the bounds keep holds every pair that touches (brute force),
// and no two spheres came closer by more than the skin, nor one nearer a wall by more
// than it. Moves that share a drift (a pile falling as one) keep the list past the
// classic test's half skin.
TEST(Neighbor, AListTheBoundsKeepHoldsEveryTouchingPair) {
  const double skin = 0.3;
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int kept = 0, kept_past_half = 0, rebuilt = 0;
  for (int trial = 0; trial < 24; ++trial) {
    ParticleStore p = random_store(900, 10.0, 40 + trial, trial % 3 == 0, trial % 2 == 0);
    NeighborFinder f(skin);
    PairList l;
    f.rebuild(p, l);
    const std::vector<Vec3> x0 = p.position;
    const double drift = 0.015 * trial, jitter = 0.01 * (trial % 4);
    const Vec3 along{0.3 * u(rng), 0.3 * u(rng), -1.0};
    for (size_t k = 0; k < p.size(); ++k)
      if (!p.is_frozen(k)) p.position[k] += (drift / norm(along)) * along + jitter * Vec3{u(rng), u(rng), u(rng)};
    double most = 0.0, closer = 0.0;  // the largest move, and the most two spheres' moves differ
    for (size_t a = 0; a < p.size(); ++a) {
      most = std::max(most, norm(p.position[a] - x0[a]));
      for (size_t b = a + 1; b < p.size(); ++b)
        closer = std::max(closer, norm((p.position[a] - x0[a]) - (p.position[b] - x0[b])));
    }
    if (f.needs_rebuild(p)) {
      ++rebuilt;
      continue;
    }
    ++kept;
    kept_past_half += most > 0.5 * skin;
    EXPECT_LE(closer, skin) << "trial " << trial;
    EXPECT_LE(most, skin) << "trial " << trial;
    const auto in_list = listed(p, l);
    for (const auto& pair : brute_force_pairs(p, 0.0))
      EXPECT_TRUE(std::binary_search(in_list.begin(), in_list.end(), pair)) << "trial " << trial;
  }
  EXPECT_GT(kept_past_half, 2);
  EXPECT_GT(rebuilt, 2);
  EXPECT_GT(kept, rebuilt / 4);
}

// The pairs within the cut plus the skin, or plus the wide reach where one of the two
// is wide (by id), but none between two frozen particles: brute force.
std::vector<std::pair<int64_t, int64_t>> brute_force_wide_pairs(const ParticleStore& p, double skin, double reach,
                                                                const std::set<int64_t>& wide) {
  std::vector<std::pair<int64_t, int64_t>> out;
  for (size_t a = 0; a < p.size(); ++a)
    for (size_t b = a + 1; b < p.size(); ++b) {
      if (p.is_frozen(a) && p.is_frozen(b)) continue;
      const bool w = wide.count(p.id[a]) || wide.count(p.id[b]);
      const double cut = 0.5 * (p.diameter[a] + p.diameter[b]) + (w ? reach : skin);
      if (norm2(p.position[a] - p.position[b]) < cut * cut)
        out.emplace_back(std::min(p.id[a], p.id[b]), std::max(p.id[a], p.id[b]));
    }
  std::sort(out.begin(), out.end());
  return out;
}

std::set<int64_t> ids_of(const ParticleStore& p, const std::vector<uint32_t>& at) {
  std::set<int64_t> ids;
  for (uint32_t k : at) ids.insert(p.id[k]);
  return ids;
}

// Spheres in free flight (no torque) faster against the mean velocity than the skin
// allows over kWideListSteps steps (0.3 / (2 * 1000 * 1e-4) = 1.5 d/tau) are wide: each
// listed with every partner within the wide reach, the others within the skin, exactly
// as brute force finds them. A sphere as fast but turning (a contact's torque), or a
// frozen one, is not wide; nor is any where most spheres would be.
TEST(Neighbor, WideSpheresAreListedWithEveryPartnerWithinTheWideReach) {
  const double skin = 0.3, dt = 1e-4;
  std::mt19937 gen(17);
  std::normal_distribution<double> nd(0.0, 1.0);
  auto heading = [&] {
    const Vec3 v{nd(gen), nd(gen), nd(gen)};
    return (4.0 / norm(v)) * v;
  };
  for (uint32_t seed : {1u, 2u, 3u}) {
    const bool frozen = seed == 2, poly = seed != 1;
    ParticleStore p = random_store(1500, 12.0, seed, frozen, poly);
    std::set<int64_t> fast;
    for (size_t k = 0; k < p.size(); ++k) {
      if (p.is_frozen(k)) continue;
      if (k % 20 == 1 || k % 20 == 2) p.velocity[k] = heading();
      if (k % 20 == 1) fast.insert(p.id[k]);
      if (k % 20 == 2) p.torque[k] = {0.0, 0.0, 1e-3};
    }
    ASSERT_GE(fast.size(), 45u);
    NeighborFinder f(skin, dt);
    PairList l;
    f.rebuild(p, l);
    EXPECT_EQ(ids_of(p, f.wide()), fast) << "seed " << seed;
    EXPECT_TRUE(std::is_sorted(f.wide().begin(), f.wide().end()));
    EXPECT_EQ(listed(p, l), brute_force_wide_pairs(p, skin, f.wide_reach(), fast)) << "seed " << seed;
    EXPECT_GT(l.size(), brute_force_pairs(p, skin).size());
    // Most spheres fast: none is wide, the list the skin's.
    for (size_t k = 0; k < p.size(); ++k)
      if (!p.is_frozen(k) && k % 10 < 6) p.torque[k] = {}, p.velocity[k] = heading();
    f.rebuild(p, l);
    EXPECT_TRUE(f.wide().empty());
    EXPECT_EQ(listed(p, l), brute_force_pairs(p, skin)) << "seed " << seed;
  }
  // Without a step (dt 0) none is.
  ParticleStore p = random_store(300, 6.0, 4, false, false);
  for (size_t k = 0; k < p.size(); k += 10) p.velocity[k] = heading();
  NeighborFinder f(skin);
  PairList l;
  f.rebuild(p, l);
  EXPECT_TRUE(f.wide().empty());
}

// Whatever the moves, a list the bounds keep holds every pair that touches (brute force)
// where some spheres are wide: those may move up to the wide reach (far past the skin)
// while the others keep within the skin, and none moved farther than its own reach (the
// walls' candidates rely on it).
TEST(Neighbor, AListTheWideBoundsKeepHoldsEveryTouchingPair) {
  const double skin = 0.3, dt = 1e-4;
  std::mt19937_64 rng(21);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int kept = 0, kept_past_skin = 0, rebuilt = 0;
  for (int trial = 0; trial < 24; ++trial) {
    ParticleStore p = random_store(900, 10.0, 60 + trial, trial % 3 == 0, trial % 2 == 0);
    for (size_t k = 0; k < p.size(); ++k)
      if (!p.is_frozen(k) && k % 16 == 3) p.velocity[k] = {4.0 * u(rng), 4.0 * u(rng), -6.0};
    NeighborFinder f(skin, dt);
    PairList l;
    f.rebuild(p, l);
    ASSERT_FALSE(f.wide().empty());
    const std::vector<Vec3> x0 = p.position;
    std::vector<uint8_t> wide(p.size(), 0);
    for (uint32_t k : f.wide()) wide[k] = 1;
    const double fall = 0.05 * trial, jitter = 0.01 * (trial % 4);
    for (size_t k = 0; k < p.size(); ++k) {
      if (p.is_frozen(k)) continue;
      const Vec3 shake = jitter * Vec3{u(rng), u(rng), u(rng)};
      p.position[k] += wide[k] ? (fall / norm(p.velocity[k])) * p.velocity[k] + shake : shake;
    }
    // The bounds of the first n, split as a scalar loop splits them, with the moves of
    // all measured or not.
    for (size_t n : {p.size(), p.size() - 3}) {
      MoveBounds expected;
      for (size_t k = 0; k < n; ++k) (wide[k] ? expected.wide : expected).add(p.position[k] - x0[k]);
      for (std::vector<float>* moves : {&l.moved, static_cast<std::vector<float>*>(nullptr)}) {
        const MoveBounds b = f.moves_since_build(p, n, moves);
        EXPECT_TRUE(b.lo == expected.lo && b.hi == expected.hi && b.max_d2 == expected.max_d2) << n;
        EXPECT_TRUE(b.wide.lo == expected.wide.lo && b.wide.hi == expected.wide.hi &&
                    b.wide.max_d2 == expected.wide.max_d2)
            << n;
      }
    }
    if (f.needs_rebuild(p)) {
      ++rebuilt;
      continue;
    }
    ++kept;
    double most_wide = 0.0, most = 0.0;  // the largest moves of the wide spheres and of the others
    for (size_t k = 0; k < p.size(); ++k) {
      double& m = wide[k] ? most_wide : most;
      m = std::max(m, norm(p.position[k] - x0[k]));
    }
    kept_past_skin += most_wide > skin;
    EXPECT_LE(most, skin) << "trial " << trial;
    EXPECT_LE(most_wide, f.wide_reach()) << "trial " << trial;
    const auto in_list = listed(p, l);
    for (const auto& pair : brute_force_pairs(p, 0.0))
      EXPECT_TRUE(std::binary_search(in_list.begin(), in_list.end(), pair)) << "trial " << trial;
  }
  EXPECT_GT(kept_past_skin, 2);
  EXPECT_GT(rebuilt, 2);
}

// The wide spheres' moves bound apart: the list holds while the others' keep within the
// skin and all of them within the wide reach.
TEST(MoveBounds, TheWideSpheresMayMoveUpToTheWideReach) {
  const double skin = 0.2, reach = kWideReachOfSkin * skin;
  MoveBounds b;
  b.wide.add({0.9 * reach, 0.0, 0.0});
  EXPECT_TRUE(b.keep_list(skin));
  b.add({-0.09, 0.0, 0.0});  // within the skin; with the wide move 0.9 reach + 0.09 apart
  EXPECT_EQ(b.keep_list(skin), 0.9 * reach + 0.09 <= reach);
  MoveBounds c;
  c.wide.add({1.05 * reach, 0.0, 0.0});
  EXPECT_FALSE(c.keep_list(skin));
  MoveBounds d;
  d.add({0.0, 0.0, -0.21});  // a sphere that is not wide past the skin
  EXPECT_FALSE(d.keep_list(skin));
  // Joined and held box by box.
  MoveBounds e;
  e.join(b);
  EXPECT_TRUE(e.holds(b) && b.holds(e));
  MoveBounds f;
  f.add({0.9 * reach, 0.0, 0.0});  // the same move, not wide
  EXPECT_FALSE(f.holds(b));
  EXPECT_FALSE(b.holds(f));
}

TEST(MoveBounds, AreTheSameWhateverTheOrderAndSplitOfTheMoves) {
  std::mt19937_64 rng(5);
  std::normal_distribution<double> nd(0.0, 0.1);
  std::vector<Vec3> d(1000);
  for (Vec3& x : d) x = {nd(rng), nd(rng), nd(rng) - 0.2};
  MoveBounds whole;
  for (const Vec3& x : d) whole.add(x);
  EXPECT_LT(whole.lo.z, -0.4);
  EXPECT_GE(whole.hi.z, MoveBounds::kNearMove);  // the cube about the origin is in the box
  for (size_t cut : {1u, 17u, 500u, 999u}) {
    MoveBounds a, b;
    for (size_t k = d.size(); k-- > cut;) b.add(d[k]);  // backwards
    for (size_t k = 0; k < cut; ++k) a.add(d[k]);
    b.join(a);
    EXPECT_TRUE(b.lo == whole.lo && b.hi == whole.hi && b.max_d2 == whole.max_d2) << cut;
    EXPECT_TRUE(whole.holds(a) && whole.holds(b) && b.holds(whole));
  }
  MoveBounds part;
  part.add(d[0]);
  EXPECT_FALSE(part.holds(whole));
}

TEST(MoveBounds, IgnoreMovesThatAreNotNumbersAndRebuildWhereUnknown) {
  MoveBounds b;
  b.add({0.05, 0.0, 0.0});
  const MoveBounds before = b;
  b.add({NAN, NAN, NAN});
  EXPECT_TRUE(b.lo == before.lo && b.hi == before.hi && b.max_d2 == before.max_d2);
  EXPECT_TRUE(b.keep_list(0.2));
  b.unknown = true;
  EXPECT_FALSE(b.keep_list(0.2));
  EXPECT_FALSE(before.holds(b));
  MoveBounds j = before;
  j.join(b);
  EXPECT_TRUE(j.unknown);
  b.add({INFINITY, 0.0, 0.0});
  b.unknown = false;
  EXPECT_FALSE(b.keep_list(0.2));
}

// The moves the check measures: each at least the particle's distance from where it was
// at the rebuild, and within the margin of it; the decision the same as without them.
TEST(Neighbor, MovesAreMeasuredRoundedUpWithTheSameRebuildDecision) {
  ParticleStore p = random_store(100, 5.0, 4, false, false);
  NeighborFinder f(0.2);
  PairList l;
  f.rebuild(p, l);
  ASSERT_EQ(l.moved.size(), p.size());
  ASSERT_EQ(l.gap_at_build.size(), l.size());
  for (size_t k = 0; k < l.size(); ++k) {  // the gaps at the rebuild, rounded down
    const double gap = norm(p.position[l.i[k]] - p.position[l.j[k]]) - 0.5 * (p.diameter[l.i[k]] + p.diameter[l.j[k]]);
    EXPECT_LT(l.gap_at_build[k], gap);
    EXPECT_GT(l.gap_at_build[k], gap - 2 * kMoveMargin);
  }
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  const std::vector<Vec3> x0 = p.position;
  for (size_t k = 0; k < p.size(); ++k) p.position[k] += Vec3{u(rng), u(rng), u(rng)};
  EXPECT_FALSE(f.needs_rebuild(p, &l.moved));  // at most 0.087 d: below half the skin
  for (size_t k = 0; k < p.size(); ++k) {
    const double d = norm(p.position[k] - x0[k]);
    EXPECT_GE(l.moved[k], d) << k;
    EXPECT_LE(l.moved[k], d + 3 * kMoveMargin) << k;
  }
  p.position[97].z += 0.2;  // in the tail of the vector loop: the box past the skin
  EXPECT_TRUE(f.needs_rebuild(p, &l.moved));
  EXPECT_EQ(f.needs_rebuild(p, &l.moved), f.needs_rebuild(p));
  // The bounds of the first n only (the owned particles under MPI), as a scalar loop
  // gives them, vectors straddling n included; the moves of all.
  for (size_t n : {0u, 5u, 8u, 97u, 98u, 100u}) {
    MoveBounds expected;
    for (size_t k = 0; k < n; ++k) expected.add(p.position[k] - x0[k]);
    for (std::vector<float>* moves : {&l.moved, static_cast<std::vector<float>*>(nullptr)}) {
      const MoveBounds b = f.moves_since_build(p, n, moves);
      EXPECT_TRUE(b.lo == expected.lo && b.hi == expected.hi && b.max_d2 == expected.max_d2) << n;
    }
  }
  EXPECT_GE(l.moved[97], 0.15);
}

TEST(Neighbor, HistoryIsCarriedAcrossRebuildsByPairKey) {
  ParticleStore p = random_store(600, 7.0, 5, false, false);
  NeighborFinder f(0.3);
  PairList l;
  l.channels = history_bit(kSliding);
  f.rebuild(p, l);
  std::map<std::pair<int64_t, int64_t>, Vec3> given;
  for (size_t k = 0; k < l.size(); ++k) {
    l.touching[k] = 1;
    l.shear()[k] = Vec3{static_cast<double>(p.id[l.i[k]]), static_cast<double>(p.id[l.j[k]]), 0.5};
    given[{p.id[l.i[k]], p.id[l.j[k]]}] = l.shear()[k];
  }
  // Move particles slightly (the reorder changes storage indices), then rebuild.
  for (auto& x : p.position) x.z += 0.01;
  f.rebuild(p, l);
  size_t carried = 0;
  for (size_t k = 0; k < l.size(); ++k) {
    auto it = given.find({p.id[l.i[k]], p.id[l.j[k]]});
    if (it == given.end()) continue;
    EXPECT_EQ(l.shear()[k].x, it->second.x);
    EXPECT_EQ(l.shear()[k].y, it->second.y);
    ++carried;
  }
  EXPECT_EQ(carried, given.size());
}

// The rebuild carries the history from the old list by the storage indices of before the
// rebuild, or from a list of id pairs after a migration: both against a map by id pair,
// with particles jumbled (the reorder moves most of them), some pairs apart (no history to
// carry), rolling histories, and particles appended since the last rebuild (none).
std::map<std::pair<int64_t, int64_t>, std::pair<Vec3, Vec3>> touching_history(const ParticleStore& p, PairList& l,
                                                                              std::mt19937& gen) {
  std::map<std::pair<int64_t, int64_t>, std::pair<Vec3, Vec3>> given;
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (size_t k = 0; k < l.size(); ++k) {
    l.touching[k] = k % 3 != 1;
    l.shear()[k] = l.touching[k] ? Vec3{u(gen), u(gen), u(gen)} : Vec3{};
    l.history[kRolling][k] = l.touching[k] ? Vec3{u(gen), u(gen), u(gen)} : Vec3{};
    if (l.touching[k]) given[{p.id[l.i[k]], p.id[l.j[k]]}] = {l.shear()[k], l.history[kRolling][k]};
  }
  return given;
}

void expect_carried(const ParticleStore& p, const PairList& l,
                    const std::map<std::pair<int64_t, int64_t>, std::pair<Vec3, Vec3>>& given) {
  size_t carried = 0;
  for (size_t k = 0; k < l.size(); ++k) {
    auto it = given.find({p.id[l.i[k]], p.id[l.j[k]]});
    if (it == given.end()) {
      EXPECT_EQ(l.touching[k], 0) << "pair " << p.id[l.i[k]] << "-" << p.id[l.j[k]];
      EXPECT_EQ(norm2(l.shear()[k]) + norm2(l.history[kRolling][k]), 0.0);
      continue;
    }
    EXPECT_EQ(l.touching[k], 1);
    EXPECT_EQ(std::memcmp(&l.shear()[k], &it->second.first, sizeof(Vec3)), 0);
    EXPECT_EQ(std::memcmp(&l.history[kRolling][k], &it->second.second, sizeof(Vec3)), 0);
    ++carried;
  }
  EXPECT_GT(carried, given.size() / 2);  // the jumble keeps most pairs within the skin
}

TEST(Neighbor, HistoryOfJumbledParticlesIsCarriedFromTheOldListAndFromIdPairs) {
  for (bool by_ids : {false, true}) {
    std::mt19937 gen(11);
    ParticleStore p = random_store(3000, 14.0, 9, false, true);
    NeighborFinder f(0.3);
    PairList l;
    l.channels = history_bit(kSliding) | history_bit(kRolling);
    f.rebuild(p, l);
    const auto given = touching_history(p, l, gen);
    std::vector<PairHistory> carried;
    for (size_t k = 0; k < l.size(); ++k)
      if (l.touching[k]) carried.push_back({p.id[l.i[k]], p.id[l.j[k]], 0.0, 0.0, l.history_of(k)});
    std::normal_distribution<double> jitter(0.0, 0.1);
    for (auto& x : p.position) x += Vec3{jitter(gen), jitter(gen), jitter(gen)};
    // Appended after the last rebuild, near the others: in the new list, with no history.
    for (int k = 0; k < 200; ++k) {
      const Vec3 x = p.position[static_cast<size_t>(k) * 7] + Vec3{0.9, 0.0, 0.0};
      p.append({100000 + k, x, {}, {}, 1.0, 1.0, false});
    }
    const std::vector<int64_t> ids_before = p.id;
    f.rebuild(p, l, SIZE_MAX, by_ids ? &carried : nullptr);
    EXPECT_NE(p.id, ids_before) << "the rebuild reorders the particles";
    expect_carried(p, l, given);
  }
}

}  // namespace
}  // namespace granpack
