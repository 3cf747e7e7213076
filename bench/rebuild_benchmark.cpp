// Times the neighbour rebuild with history on a LAMMPS data file of spheres (the shared
// settled pack, or a stack of it from bench/stack_pack.py): every pair of the first list
// is marked touching with a history, the particles are jittered by 0.05 d between
// rebuilds (the cell order changes, the pairs mostly stay), REPS rebuilds are timed.
//   granpack-rebuild-benchmark FILE [THREADS] [REPS]
//     -> particles, pairs, threads, milliseconds per rebuild (median of REPS)
#include <tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "core/lammps_data.hpp"
#include "core/neighbor.hpp"

using namespace granpack;

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: granpack-rebuild-benchmark FILE [THREADS] [REPS]\n");
    return 2;
  }
  const int threads = argc > 2 ? std::atoi(argv[2]) : 1;
  const int reps = argc > 3 ? std::atoi(argv[3]) : 10;
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<size_t>(std::max(1, threads)));
  ParticleStore p = read_lammps_data(argv[1]).particles;
  NeighborFinder finder(0.2);
  PairList pairs;
  pairs.channels = history_bit(kSliding);
  finder.rebuild(p, pairs);
  for (size_t k = 0; k < pairs.size(); ++k) {
    pairs.touching[k] = 1;
    pairs.shear()[k] = Vec3{1e-3, 2e-3, 3e-3};
  }
  std::mt19937 gen(5);
  std::normal_distribution<double> jitter(0.0, 0.05);
  std::vector<double> ms;
  for (int r = 0; r < reps; ++r) {
    for (auto& x : p.position) x += Vec3{jitter(gen), jitter(gen), jitter(gen)};
    const auto t0 = std::chrono::steady_clock::now();
    finder.rebuild(p, pairs);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    std::fill(pairs.touching.begin(), pairs.touching.end(), uint8_t{1});
  }
  std::nth_element(ms.begin(), ms.begin() + static_cast<long>(ms.size() / 2), ms.end());
  std::printf("%zu %zu %d %.3f\n", p.size(), pairs.size(), threads, ms[ms.size() / 2]);
  return 0;
}
