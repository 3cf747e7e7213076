// The AVX-512 half kicks against the scalar ones, to the bit: the first's velocities,
// positions and spins; the second's velocities and spins and every total (soundness, the
// power sums, the exact kinetic energy, the count, the rebuild prediction), in a cylinder
// and a hopper, with particles that are not finite or have left the container; both with
// a count of particles that leaves a tail.
#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <cmath>
#include <cstring>
#include <random>

#include "core/integrate_avx512.hpp"
#include "core/kernels.hpp"
#include "core/lammps_data.hpp"

namespace granpack {
namespace {

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof(double)) == 0; }
bool same_bits(const Vec3& a, const Vec3& b) { return std::memcmp(&a, &b, sizeof(Vec3)) == 0; }

// The shared settled pack with random forces, torques, velocities and spins, and build
// positions a little off the present ones (up to `moved` d in each coordinate).
struct Kicked {
  ParticleStore p;
  std::vector<Vec3> x_build;
};
Kicked kicked_pack(double moved) {
  Kicked s{read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data").particles, {}};
  std::mt19937_64 rng(11);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::uniform_real_distribution<double> off(-moved, moved);
  auto random = [&](double scale) { return Vec3{scale * nd(rng), scale * nd(rng), scale * nd(rng)}; };
  for (size_t k = 0; k < s.p.size(); ++k) {
    s.p.force[k] = random(50.0), s.p.torque[k] = random(5.0);
    s.p.velocity[k] = random(0.5), s.p.angular_velocity[k] = random(0.5);
    s.x_build.push_back(s.p.position[k] + Vec3{off(rng), off(rng), off(rng)});
  }
  return s;
}

// Both kernels on copies of `s` over its first n_owned particles; every output compared.
StepTotals expect_same_kick(const Kicked& s, const Container* box, size_t n_owned, const std::vector<Vec3>* x_build,
                            const std::vector<uint8_t>* wide = nullptr) {
  if constexpr (!kSimdPairs) {
    ADD_FAILURE() << "no vector kernel";  // not reached: the tests skip first
    return {};
  } else {
    ParticleStore a = s.p, b = s.p;
    const double dt = 1e-4, g = 1.0, drag = 0.2;
    // On one thread: the power sums are joined over the parts in the order TBB finishes
    // them, which on several threads may differ between two calls.
    tbb::task_arena one(1);
    StepTotals ta, tb;
    // The predicted moves' bounds, written where the prediction is asked for (the rest
    // keep their fill).
    std::vector<float> moved_a(s.p.size(), -1.0f), moved_b = moved_a;
    one.execute([&] {
      ta = integrate_second_half<false>(a, dt, box, g, drag, n_owned, x_build, true, wide, &moved_a);
      tb = integrate_second_half_simd(b, dt, box, g, drag, n_owned, x_build, true, wide, &moved_b);
    });
    const bool predicted = x_build && x_build->size() == s.p.size();  // else the prediction is a rebuild
    EXPECT_EQ(ta.moves_written, predicted);
    EXPECT_EQ(tb.moves_written, predicted);
    EXPECT_EQ(moved_a, moved_b);
    if (predicted) {
      EXPECT_GE(moved_a[n_owned - 1], 0.0f);
    }
    if (n_owned < moved_a.size()) {
      EXPECT_EQ(moved_a.back(), -1.0f);  // not owned: not predicted
    }
    for (size_t k = 0; k < a.size(); ++k) {
      EXPECT_TRUE(same_bits(a.velocity[k], b.velocity[k])) << "particle " << k;
      EXPECT_TRUE(same_bits(a.angular_velocity[k], b.angular_velocity[k])) << "particle " << k;
    }
    EXPECT_EQ(ta.ok, tb.ok);
    if (!ta.ok) return ta;  // the sums hold a NaN or an infinity, whose bits may differ
    EXPECT_TRUE(same_bits(ta.power, tb.power));
    EXPECT_TRUE(same_bits(ta.gravity_power, tb.gravity_power));
    EXPECT_TRUE(same_bits(ta.drag_power, tb.drag_power));
    EXPECT_TRUE(same_bits(ta.kinetic.value(), tb.kinetic.value()));
    EXPECT_EQ(ta.mobile, tb.mobile);
    const MoveBounds &ma = ta.predicted_moves, &mb = tb.predicted_moves;
    EXPECT_TRUE(same_bits(ma.lo, mb.lo) && same_bits(ma.hi, mb.hi) && same_bits(ma.max_d2, mb.max_d2));
    EXPECT_TRUE(same_bits(ma.wide.lo, mb.wide.lo) && same_bits(ma.wide.hi, mb.wide.hi) &&
                same_bits(ma.wide.max_d2, mb.wide.max_d2));
    EXPECT_EQ(ma.unknown, mb.unknown);
    return ta;
  }
}

#define SKIP_WITHOUT_SIMD() \
  if constexpr (!kSimdPairs) GTEST_SKIP() << "the build does not target AVX-512: no vector kernel to compare"

TEST(SimdIntegrate, SecondHalfMatchesTheScalarKernelBitForBit) {
  SKIP_WITHOUT_SIMD();
  const Kicked s = kicked_pack(0.01);
  const Container cylinder{10.0};
  // A tail of five particles behind the last full vector of the last part (and three
  // particles left out, as ghosts would be).
  const size_t n = s.p.size() - 3;
  const StepTotals quiet = expect_same_kick(s, &cylinder, n, &s.x_build);
  EXPECT_TRUE(quiet.ok);
  // The predicted moves: the build positions 0.01 d off per coordinate, either way.
  EXPECT_FALSE(quiet.predicted_moves.unknown);
  EXPECT_GT(quiet.predicted_moves.max_d2, 0.009 * 0.009);
  EXPECT_LT(quiet.predicted_moves.max_d2, 3 * 0.011 * 0.011);
  EXPECT_LT(quiet.predicted_moves.lo.x, -0.009);
  EXPECT_GT(quiet.predicted_moves.hi.z, 0.009);
  EXPECT_EQ(quiet.mobile, static_cast<int64_t>(n));
  EXPECT_GT(quiet.kinetic.value(), 0.0);
  // With wide spheres (every seventh, one among the last three, left out as a ghost):
  // their moves in the wide box, in lanes as in the scalar loop.
  std::vector<uint8_t> wide(s.p.size(), 0);
  for (size_t k = 0; k < wide.size(); k += 7) wide[k] = 1;
  wide[s.p.size() - 2] = 1;
  const MoveBounds split = expect_same_kick(s, &cylinder, n, &s.x_build, &wide).predicted_moves;
  EXPECT_GT(split.wide.max_d2, 0.009 * 0.009);
  EXPECT_LE(split.max_d2, quiet.predicted_moves.max_d2);
  MoveBox joined = split;
  joined.join(split.wide);
  EXPECT_TRUE(same_bits(joined.lo, quiet.predicted_moves.lo) && same_bits(joined.hi, quiet.predicted_moves.hi) &&
              same_bits(joined.max_d2, quiet.predicted_moves.max_d2));
  // The exact kinetic sum's two paths: terms below 0.5 fit 64 bits once scaled by 2^64,
  // the others go through the 128-bit conversion; the pack has both after the kick.
  {
    ParticleStore kicked = s.p;
    integrate_second_half<false>(kicked, 1e-4, &cylinder, 1.0, 0.2, n, nullptr, false);
    size_t large = 0;
    for (size_t k = 0; k < n; ++k) large += kinetic_energy_of(kicked, k) >= 0.5;
    EXPECT_GT(large, 8u);
    EXPECT_LT(large, n / 2);
  }
  // Build positions that do not fit the store: a rebuild.
  const std::vector<Vec3> none;
  EXPECT_TRUE(expect_same_kick(s, &cylinder, n, &none).predicted_moves.unknown);
  // Without a container or a prediction.
  EXPECT_TRUE(expect_same_kick(s, nullptr, s.p.size(), nullptr).ok);
}

TEST(SimdIntegrate, UnsoundParticlesAreFoundAsTheScalarKernelFindsThem) {
  SKIP_WITHOUT_SIMD();
  const Container cylinder{10.0};
  Kicked nan = kicked_pack(0.0);
  nan.p.velocity[4001].y = NAN;
  EXPECT_FALSE(expect_same_kick(nan, &cylinder, nan.p.size(), nullptr).ok);
  Kicked inf = kicked_pack(0.0);
  inf.p.torque[7998].z = INFINITY;  // in the tail
  EXPECT_FALSE(expect_same_kick(inf, &cylinder, inf.p.size(), nullptr).ok);
  Kicked out = kicked_pack(0.0);
  out.p.position[17].x = 12.0;  // beyond the side wall by more than a radius
  EXPECT_FALSE(expect_same_kick(out, &cylinder, out.p.size(), nullptr).ok);
  EXPECT_TRUE(expect_same_kick(out, nullptr, out.p.size(), nullptr).ok);  // no container: sound
  Kicked below = kicked_pack(0.0);
  below.p.position[42].z = -0.75;  // under the base by more than a radius
  EXPECT_FALSE(expect_same_kick(below, &cylinder, below.p.size(), nullptr).ok);
  below.p.position[42].z = -0.25;  // under the base by less: still held
  EXPECT_TRUE(expect_same_kick(below, &cylinder, below.p.size(), nullptr).ok);
  Kicked edge = kicked_pack(0.0);
  edge.p.position[43] = Vec3{10.3, 0.0, 5.0};  // beyond the side by less than a radius: held
  EXPECT_TRUE(expect_same_kick(edge, &cylinder, edge.p.size(), nullptr).ok);
}

TEST(SimdIntegrate, InAHopperWithItsOutletOpenMatchesTheScalarKernel) {
  SKIP_WITHOUT_SIMD();
  Container hopper{10.0};
  hopper.shape = ContainerShape::hopper;
  hopper.hopper_half_angle = 30.0;
  hopper.cone_top = 6.0;  // the cone cuts through the pack: some spheres lie outside it
  hopper.outlet_diameter = 4.0;
  hopper.outlet_open = true;
  const Kicked s = kicked_pack(0.01);
  EXPECT_FALSE(expect_same_kick(s, &hopper, s.p.size(), &s.x_build).ok);
  hopper.cone_top = 0.5;  // a cone below the pack holds every sphere
  EXPECT_TRUE(expect_same_kick(s, &hopper, s.p.size(), &s.x_build).ok);
}

TEST(SimdIntegrate, FirstHalfMatchesTheScalarKernelBitForBit) {
  SKIP_WITHOUT_SIMD();
  const Kicked s = kicked_pack(0.01);
  // 8000 particles, and a count that leaves a tail of 5 to the scalar loop.
  for (const size_t n_owned : {s.p.size(), size_t{8 * 777 + 5}}) {
    ParticleStore a = s.p, b = s.p;
    integrate_first_half<false>(a, 1e-4, n_owned);
#ifdef GRANPACK_SIMD_PAIRS
    integrate_first_half_simd(b, 1e-4, n_owned);
#endif
    size_t moved = 0;
    for (size_t k = 0; k < a.size(); ++k) {
      EXPECT_TRUE(same_bits(a.velocity[k], b.velocity[k])) << "particle " << k;
      EXPECT_TRUE(same_bits(a.position[k], b.position[k])) << "particle " << k;
      EXPECT_TRUE(same_bits(a.angular_velocity[k], b.angular_velocity[k])) << "particle " << k;
      moved += !same_bits(a.position[k], s.p.position[k]);
    }
    EXPECT_EQ(moved, n_owned);  // the kick reached every owned particle, and only those
  }
}

}  // namespace
}  // namespace granpack
