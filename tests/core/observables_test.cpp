// The observables on plain data (core/observables.hpp): the springs' energy of a contact
// against its closed form, the counts of a rank's own contacts, the guard's reasons.
#include "core/observables.hpp"

#include <gtest/gtest.h>

#include <cmath>

namespace granpack {
namespace {

// Two unit spheres 0.9 apart (overlap 0.1), the lower one 0.45 above the base.
struct TwoSpheres {
  ParticleStore p;
  PairList pairs;
  WallContacts walls;
  std::optional<Container> box = Container{5.0};
  explicit TwoSpheres(HistoryMask channels) {
    p.append({1, {0, 0, 0.45}, {}, {}, 1.0, 1.0, false});
    p.append({2, {0, 0, 1.35}, {}, {}, 1.0, 1.0, false});
    pairs.channels = channels;
    NeighborFinder(0.2).rebuild(p, pairs);
    walls.resize(p.size(), box->wall_count());
  }
  ContactView view(size_t n_owned) const { return {p, pairs, walls, box, n_owned}; }
};

TEST(SpringEnergy, AHookePairStoresKnDeltaSquaredAndKtShearSquaredOverTwo) {
  TwoSpheres s(history_bit(kSliding));
  ASSERT_EQ(s.pairs.size(), 1u);
  s.pairs.touching[0] = 1;
  s.pairs.history[kSliding][0] = {0.01, 0.02, 0.0};
  ContactParams c;
  const double delta = 1.0 - 0.9;
  const double expected = 0.5 * c.kn * delta * delta + 0.5 * c.kt * (0.01 * 0.01 + 0.02 * 0.02);
  EXPECT_NEAR(SpringEnergy(c).pair(s.view(2), 0), expected, 1e-12 * expected);
}

TEST(SpringEnergy, AHertzPairStoresTwoFifthsKnDeltaToTheFiveHalvesOverRootD) {
  TwoSpheres s(0);
  s.pairs.touching[0] = 1;
  ContactParams c;
  c.law = LawKind::hertz;
  const double delta = 0.1;
  EXPECT_NEAR(SpringEnergy(c).pair(s.view(2), 0), 0.4 * c.kn * std::pow(delta, 2.5), 1e-9);
}

TEST(SpringEnergy, TheTotalCountsTheRanksOwnContactsOnly) {
  TwoSpheres s(0);
  s.pairs.touching[0] = 1;
  s.walls.touching[kBaseSlot][0] = 1;  // the lower sphere on the base, overlap 0.05
  ContactParams c;
  const SpringEnergy e(c);
  const double pair = 0.5 * c.kn * 0.1 * 0.1, base = 0.5 * c.kn * 0.05 * 0.05;
  EXPECT_NEAR(e.wall(s.view(2), 0.45, 0, kBaseSlot), base, 1e-9);
  EXPECT_NEAR(e.total(s.view(2)), pair + base, 1e-9);
  // As a rank owning neither (both ghosts): nothing of its own.
  EXPECT_EQ(e.total(s.view(0)), 0.0);
}

TEST(LocalObservables, CountEachTouchingPairForBothEndsAndTheWallsOnce) {
  TwoSpheres s(0);
  s.pairs.touching[0] = 1;
  s.walls.touching[kBaseSlot][0] = 1;
  s.p.velocity[1] = {1.0, 0, 0};  // moving: not part of the pile
  const LocalObservables o = local_observables(s.view(2));
  EXPECT_EQ(o.mobile, 2);
  EXPECT_EQ(o.contact_ends, 3);
  EXPECT_DOUBLE_EQ(o.max_v2, 1.0);
  EXPECT_DOUBLE_EQ(o.pile_top, 0.95);
}

TEST(ContactRecords, ListThePairOnceAndTheWallContactWithTheWallsId) {
  TwoSpheres s(history_bit(kSliding));
  s.pairs.touching[0] = 1;
  s.walls.touching[kBaseSlot][0] = 1;
  const auto records = contact_records(s.view(2));
  ASSERT_EQ(records.size(), 2u);
  EXPECT_EQ(records[0].i, 1);
  EXPECT_TRUE(records[0].j == 2 || records[1].j == 2);
  EXPECT_TRUE(records[0].j == FlatBase::kId || records[1].j == FlatBase::kId);
}

TEST(UnsoundState, GivesTheFirstReasonOrNone) {
  TwoSpheres s(0);
  EXPECT_FALSE(unsound_state(s.p, s.box, true, 0.1, 0.2));
  EXPECT_NE(unsound_state(s.p, s.box, true, 0.3, 0.2)->find("exceeds the bound 0.2 d"), std::string::npos);
  EXPECT_EQ(*unsound_state(s.p, s.box, false, 0.1, 0.2), "non-finite angular velocity");
  s.p.position[1].x = 7.0;  // beyond the side wall
  EXPECT_NE(unsound_state(s.p, s.box, false, 0.1, 0.2)->find("particle 2 left the container"), std::string::npos);
  s.p.velocity[0].z = NAN;  // the first particle's reason comes first
  EXPECT_NE(unsound_state(s.p, s.box, false, 0.1, 0.2)->find("particle 1 has a non-finite"), std::string::npos);
}

}  // namespace
}  // namespace granpack
