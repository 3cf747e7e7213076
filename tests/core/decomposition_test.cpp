// The pieces of the domain decomposition that need no MPI: the slab cut of a cost
// histogram and the particle records that every message between ranks is made of.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <numeric>

#include "core/domain.hpp"
#include "core/kernels.hpp"
#include "core/neighbor.hpp"
#include "core/random.hpp"
#include "core/particles.hpp"

namespace granpack {
namespace {

TEST(MpiTransport, EagerSharedMemoryIsADefaultTheUserOverrides) {
  unsetenv("OMPI_MCA_btl_vader_eager_limit");
  setenv("OMPI_MCA_btl_vader_single_copy_mechanism", "cma", 1);  // as a user would
  prefer_eager_shared_memory();
  EXPECT_STREQ(std::getenv("OMPI_MCA_btl_vader_eager_limit"), "32768");
  EXPECT_STREQ(std::getenv("OMPI_MCA_btl_sm_eager_limit"), "32768");
  EXPECT_STREQ(std::getenv("OMPI_MCA_btl_vader_single_copy_mechanism"), "cma");
  unsetenv("OMPI_MCA_btl_vader_single_copy_mechanism");
}

TEST(SlabCut, UniformCostSplitsIntoEqualSlabs) {
  const std::vector<int64_t> hist(100, 7);
  const SlabCut c = cut_slabs(hist, 0.0, 10.0, 4);
  ASSERT_EQ(c.bounds.size(), 3u);
  EXPECT_DOUBLE_EQ(c.bounds[0], 2.5);
  EXPECT_DOUBLE_EQ(c.bounds[1], 5.0);
  EXPECT_DOUBLE_EQ(c.bounds[2], 7.5);
  EXPECT_DOUBLE_EQ(c.imbalance, 1.0);
}

TEST(SlabCut, APileAtTheBottomGetsNarrowSlabs) {
  // Cost 90 in the lowest tenth, 10 spread over the rest: a settled pile under a stream.
  std::vector<int64_t> hist(100, 0);
  for (int b = 0; b < 10; ++b) hist[b] = 9;
  for (int b = 10; b < 100; ++b) hist[b] = b % 9 == 0 ? 1 : 0;
  const int64_t total = std::accumulate(hist.begin(), hist.end(), int64_t{0});
  const SlabCut c = cut_slabs(hist, 0.0, 100.0, 2);
  ASSERT_EQ(c.bounds.size(), 1u);
  EXPECT_LT(c.bounds[0], 10.0);  // the boundary lies inside the pile
  // Brute force: the best single bin edge, and the imbalance it gives.
  double best = INFINITY;
  for (size_t e = 0; e <= hist.size(); ++e) {
    const int64_t below = std::accumulate(hist.begin(), hist.begin() + static_cast<long>(e), int64_t{0});
    best = std::min(best, std::max(below, total - below) / (total / 2.0));
  }
  EXPECT_DOUBLE_EQ(c.imbalance, best);
}

TEST(SlabCut, BoundariesNeverDecreaseAndEveryCostIsCounted) {
  // One heavy bin: several boundaries may coincide, none may go backwards.
  std::vector<int64_t> hist(50, 0);
  hist[20] = 1000;
  hist[3] = 1;
  const SlabCut c = cut_slabs(hist, -5.0, 5.0, 5);
  ASSERT_EQ(c.bounds.size(), 4u);
  for (size_t k = 1; k < c.bounds.size(); ++k) EXPECT_GE(c.bounds[k], c.bounds[k - 1]);
  EXPECT_NEAR(c.imbalance, 1000.0 / (1001.0 / 5.0), 1e-12);  // the heavy bin is one rank's
}

TEST(SlabCut, NoCostOrOnePartLeavesOneSlab) {
  EXPECT_TRUE(cut_slabs(std::vector<int64_t>(8, 3), 0.0, 1.0, 1).bounds.empty());
  const SlabCut c = cut_slabs(std::vector<int64_t>(8, 0), 0.0, 1.0, 3);
  ASSERT_EQ(c.bounds.size(), 2u);
  EXPECT_TRUE(std::isinf(c.bounds[0]) && std::isinf(c.bounds[1]));
}

ParticleStore two_particles(bool frozen, bool walls) {
  ParticleStore p;
  if (frozen) p.enable_frozen();
  if (walls) p.enable_wall_history();
  p.append({7, {1, 2, 3}, {4, 5, 6}, {7, 8, 9}, 1.0, 0.5, false});
  p.append({3, {-1, -2, -3}, {-4, -5, -6}, {-7, -8, -9}, 1.1, 0.6, frozen});
  p.force[1] = {10, 11, 12};
  p.torque[1] = {13, 14, 15};
  if (walls) p.wall_history[kSliding][0][1] = {0.1, 0.2, 0.3}, p.wall_history[kSliding][1][1] = {0.4, 0.5, 0.6};
  return p;
}

TEST(ParticleRecords, EveryFieldOfTheChosenRolesRoundTrips) {
  for (bool frozen : {false, true})
    for (bool walls : {false, true}) {
      const ParticleStore p = two_particles(frozen, walls);
      const size_t vecs = 3 + 2 + (walls ? 2 : 0);
      EXPECT_EQ(p.record_bytes(kAllFields), 8 + 2 * 8 + vecs * 24 + (frozen ? 1 : 0));
      EXPECT_EQ(p.record_bytes(kMotion), 3 * 24u);
      std::vector<std::byte> rec;
      p.pack_record(1, kAllFields, rec);
      ASSERT_EQ(rec.size(), p.record_bytes(kAllFields));
      ParticleStore q;
      if (frozen) q.enable_frozen();
      if (walls) q.enable_wall_history();
      const std::byte* c = rec.data();
      q.append_record(c, kAllFields);
      EXPECT_EQ(c, rec.data() + rec.size());
      ASSERT_EQ(q.size(), 1u);
      EXPECT_EQ(q.id[0], 3);
      EXPECT_EQ(q.position[0], p.position[1]);
      EXPECT_EQ(q.angular_velocity[0], p.angular_velocity[1]);
      EXPECT_EQ(q.mass[0], 0.6);
      EXPECT_EQ(q.torque[0], p.torque[1]);
      EXPECT_EQ(q.is_frozen(0), frozen);
      if (walls) {
        EXPECT_EQ(q.wall_history[kSliding][1][0], p.wall_history[kSliding][1][1]);
      }
    }
}

TEST(ParticleRecords, GhostRecordsLeaveTheRestZeroAndUpdatesTouchOnlyMotion) {
  const ParticleStore p = two_particles(true, true);
  std::vector<std::byte> rec;
  p.pack_record(1, kGhostFields, rec);
  ParticleStore q;
  q.enable_frozen();
  q.enable_wall_history();
  const std::byte* c = rec.data();
  q.append_record(c, kGhostFields);
  EXPECT_EQ(q.force[0], Vec3{});                      // reduced: not sent
  EXPECT_EQ(q.wall_history[kSliding][0][0], Vec3{});  // history: migrants only
  EXPECT_TRUE(q.is_frozen(0));
  // A motion update from particle 0 changes x, v, w and nothing else.
  rec.clear();
  p.pack_record(0, kMotion, rec);
  c = rec.data();
  q.read_record(0, c, kMotion);
  EXPECT_EQ(q.position[0], p.position[0]);
  EXPECT_EQ(q.velocity[0], p.velocity[0]);
  EXPECT_EQ(q.id[0], 3);
  EXPECT_EQ(q.diameter[0], 1.1);
}

// The ghost updates' field-by-field layout: the motion of the chosen particles, in the
// order given, written over a run of particles; the other fields untouched.
TEST(ParticleRecords, FieldByFieldUpdatesCarryTheMotionOfTheChosenParticles) {
  const ParticleStore p = two_particles(true, true);
  std::vector<std::byte> out;
  p.pack_fields({1, 0}, kMotion, out);
  EXPECT_EQ(out.size(), 2 * p.record_bytes(kMotion));
  ParticleStore q = two_particles(true, true);
  for (size_t k = 0; k < 2; ++k) q.append({100 + static_cast<int64_t>(k), {}, {}, {}, 2.0, 3.0, false});
  const std::byte* c = out.data();
  q.read_fields(2, 2, c, kMotion);
  EXPECT_EQ(c, out.data() + out.size());
  EXPECT_EQ(q.position[2], p.position[1]);
  EXPECT_EQ(q.velocity[2], p.velocity[1]);
  EXPECT_EQ(q.angular_velocity[2], p.angular_velocity[1]);
  EXPECT_EQ(q.position[3], p.position[0]);
  EXPECT_EQ(q.angular_velocity[3], p.angular_velocity[0]);
  EXPECT_EQ(q.id[3], 101);                  // identity: not sent
  EXPECT_EQ(q.diameter[2], 2.0);            // identity: not sent
  EXPECT_EQ(q.force[2], Vec3{});            // reduced: not sent
  EXPECT_EQ(q.position[0], p.position[0]);  // the particles before the run untouched
}

// A run of consecutive particles copied straight from the fields has pack_fields' bytes.
TEST(ParticleRecords, ACopiedRunOfParticlesHasThePackedLayout) {
  ParticleStore p = two_particles(true, true);
  p.append({7, {0.5, 0.25, 2.0}, {0.1, -0.2, 0.3}, {1.0, 2.0, 3.0}, 0.9, 1.2, false});
  std::vector<std::byte> packed;
  p.pack_fields({1, 2}, kMotion, packed);
  std::vector<std::byte> copied(packed.size() + 8, std::byte{0x5a});
  EXPECT_EQ(p.copy_fields(1, 2, kMotion, copied.data()), packed.size());
  EXPECT_TRUE(std::equal(packed.begin(), packed.end(), copied.begin()));
  EXPECT_EQ(copied.back(), std::byte{0x5a});  // nothing written past the run
  EXPECT_EQ(p.copy_fields(1, 0, kMotion, copied.data()), 0u);
}

}  // namespace
}  // namespace granpack

namespace granpack {
namespace {

// The rebuild decision under MPI is taken one step early, from the positions the second
// half kick predicts for the next drift: it must equal, to the last bit, the check on the
// positions the next first half then produces, even for particles within rounding of
// the threshold.
// The bounds of the moves the second half kick predicts are those the next drift gives;
// the trials straddle the classic threshold (half the skin).
TEST(RebuildPrediction, EqualsTheBoundsAfterTheNextDrift) {
  const double dt = 1e-4, skin = 0.2, limit2 = 0.25 * skin * skin;
  const CounterRandom rng(11, RandomPurpose::test);
  int agreed_moves = 0;
  for (uint64_t trial = 0; trial < 400; ++trial) {
    ParticleStore p;
    std::vector<Vec3> x_build;
    for (int k = 0; k < 6; ++k) {
      double r[12];
      rng.uniform4(trial, static_cast<uint32_t>(k), 0, r);
      rng.uniform4(trial, static_cast<uint32_t>(k), 1, r + 4);
      rng.uniform4(trial, static_cast<uint32_t>(k), 2, r + 8);
      auto u = [&](int s) { return r[s] - 0.5; };
      p.append({k + 1, {u(0), u(1), u(2)}, {40 * u(3), 40 * u(4), 40 * u(5)}, {}, 1.0, 1.0 + u(6), false});
      p.force.back() = {1e4 * u(7), 1e4 * u(8), 1e4 * u(9)};
      // Where the next drift will put it (after this step's second kick), and a build
      // position at half the skin from there, give or take a few ulps.
      Vec3 v = p.velocity.back();
      v += (0.5 * dt / p.mass.back()) * p.force.back();
      v += (0.5 * dt / p.mass.back()) * p.force.back();
      Vec3 x = p.position.back();
      x += dt * v;
      const double shrink = 1.0 + (static_cast<double>(trial % 7) - 3.0) * 1e-16;
      x_build.push_back(x - Vec3{0.5 * skin * shrink, 0.0, 0.0});
    }
    std::vector<uint8_t> wide(p.size(), 0);  // half the trials with wide spheres
    if (trial % 2)
      for (size_t k = 0; k < wide.size(); k += 3) wide[k] = 1;
    std::vector<float> predicted_moved(p.size(), -1.0f);
    const StepTotals t =
        integrate_second_half<false>(p, dt, nullptr, 0.0, 0.0, p.size(), &x_build, true, &wide, &predicted_moved);
    EXPECT_TRUE(t.moves_written);
    integrate_first_half<false>(p, dt, p.size());
    // Each move's bound as the next neighbour stage would measure it, to the bit.
    std::vector<float> measured;
    measure_moves(p, p.size(), x_build, measured, wide);
    EXPECT_EQ(predicted_moved, measured) << "trial " << trial;
    MoveBounds drifted;
    for (size_t k = 0; k < p.size(); ++k) (wide[k] ? drifted.wide : drifted).add(p.position[k] - x_build[k]);
    const MoveBounds& predicted = t.predicted_moves;
    EXPECT_FALSE(predicted.unknown);
    EXPECT_TRUE(predicted.lo == drifted.lo && predicted.hi == drifted.hi) << "trial " << trial;
    EXPECT_EQ(predicted.max_d2, drifted.max_d2) << "trial " << trial;
    EXPECT_TRUE(predicted.wide.lo == drifted.wide.lo && predicted.wide.hi == drifted.wide.hi) << "trial " << trial;
    EXPECT_EQ(predicted.wide.max_d2, drifted.wide.max_d2) << "trial " << trial;
    agreed_moves += predicted.max_d2 > limit2;
  }
  // Both outcomes occur: the threshold really is straddled.
  EXPECT_GT(agreed_moves, 0);
  EXPECT_LT(agreed_moves, 400);
}

}  // namespace
}  // namespace granpack

#include "core/simulation.hpp"
#include "test_scenes.hpp"

namespace granpack {
namespace {

// The step sums the kinetic energy in its integration (so that relax needs no extra pass
// and, under MPI, no extra reduction): the bits must equal a separate pass over the
// particles, here forced by restoring the state, which drops the step's sum.
TEST(StepKineticEnergy, EqualsASeparatePassToTheBit) {
  Simulation sim(test::free_scene(), test::colliding_lattice(6, 3, true));
  for (int chunk = 0; chunk < 5; ++chunk) {
    sim.step(40);
    const double from_step = sim.kinetic_energy();
    const double per_particle = sim.kinetic_energy_per_particle();
    sim.restore(sim.capture());
    EXPECT_EQ(from_step, sim.kinetic_energy()) << "after " << sim.step_count() << " steps";
    EXPECT_EQ(per_particle, sim.kinetic_energy_per_particle());
    EXPECT_GT(from_step, 0.0);
  }
}

}  // namespace
}  // namespace granpack
