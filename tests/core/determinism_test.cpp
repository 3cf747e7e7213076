// Bitwise identical results for 1, 2 and 4 threads on the shared settled packing.
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cstring>

#include "core/lammps_data.hpp"
#include "core/simulation.hpp"
#include "core/snapshot.hpp"

namespace granpack {
namespace {

SceneConfig settled_scene() {
  SceneConfig s;
  s.container = Container{10.0};
  return s;
}

ParticleStore run_with_threads(int threads, int steps) {
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  tbb::task_arena arena(threads);
  ParticleStore out;
  arena.execute([&] {
    auto data = read_lammps_data(std::string(GRANPACK_TEST_DATA) + "/settled-s2-n8000-r10.data");
    // Stir it so that contacts open, close and slide during the run.
    for (auto& v : data.particles.velocity) v.z += 0.05;
    Simulation sim(settled_scene(), std::move(data.particles));
    sim.step(steps);
    out = sorted_by_id(sim.particles());
  });
  return out;
}

bool same_bits(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(Vec3)) == 0;
}

TEST(Determinism, BitwiseIdenticalForOneTwoAndFourThreads) {
  const auto one = run_with_threads(1, 300);
  for (int t : {2, 4}) {
    const auto other = run_with_threads(t, 300);
    EXPECT_TRUE(same_bits(one.position, other.position)) << t << " threads";
    EXPECT_TRUE(same_bits(one.velocity, other.velocity)) << t << " threads";
    EXPECT_TRUE(same_bits(one.angular_velocity, other.angular_velocity)) << t << " threads";
  }
}

}  // namespace
}  // namespace granpack
