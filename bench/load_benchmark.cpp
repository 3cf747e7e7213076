// How a Vec3 field of eight particles is best read into three vectors on this processor:
// three gathers of eight doubles, or eight loads and a transpose in registers
// (simd::load_vec3s, which the pair and wall kernels use). Random partners within a
// settled pack's partner span, as the pair kernel meets them; nanoseconds per eight
// particles, the fastest of five repetitions of each.
//   granpack-load-benchmark [particles]      # default 8000
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "core/pair_kernel_avx512.hpp"

#ifdef GRANPACK_SIMD_PAIRS
namespace {

using granpack::Vec3;
namespace simd = granpack::simd;

// The sum of every lane, so that nothing read is dropped by the compiler.
double lanes_sum(simd::V v) {
  alignas(64) double lanes[8];
  _mm512_store_pd(lanes, v);
  double sum = 0.0;
  for (double x : lanes) sum += x;
  return sum;
}

template <class Read>
double fastest_ns_per_block(const std::vector<uint32_t>& idx, Read&& read, double& sink) {
  double best = 1e30;
  for (int rep = 0; rep < 5; ++rep) {
    simd::V acc = _mm512_setzero_pd();
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t b = 0; b + 8 <= idx.size(); b += 8) acc = simd::add(acc, read(&idx[b]));
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    sink += lanes_sum(acc);
    best = std::min(best, s * 1e9 / static_cast<double>(idx.size() / 8));
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  const size_t n = argc > 1 ? std::strtoul(argv[1], nullptr, 10) : 8000;
  std::vector<Vec3> field(n);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (Vec3& v : field) v = {u(rng), u(rng), u(rng)};
  // Lanes as a pair list's: each block's particles within 700 of one another.
  std::vector<uint32_t> idx;
  std::uniform_int_distribution<uint32_t> near(0, 700);
  for (size_t rep = 0; rep < 400; ++rep)
    for (uint32_t a = 0; a + 701 < n; a += 8)
      for (int l = 0; l < 8; ++l) idx.push_back(a + near(rng));
  double sink = 0.0;
  const double* base = &field[0].x;
  const double gathers = fastest_ns_per_block(
      idx,
      [&](const uint32_t* at) {
        const __m256i i = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(at));
        const __m256i i3 = _mm256_add_epi32(i, _mm256_add_epi32(i, i));
        auto gather = [&](const double* b) { return _mm512_mask_i32gather_pd(_mm512_setzero_pd(), 0xFF, i3, b, 8); };
        return simd::add(simd::add(gather(base), gather(base + 1)), gather(base + 2));
      },
      sink);
  const double loads = fastest_ns_per_block(
      idx,
      [&](const uint32_t* at) {
        const simd::Xyz v = simd::load_vec3s(field.data(), simd::LaneIndices(at, 0xFF));
        return simd::add(simd::add(v.x, v.y), v.z);
      },
      sink);
  std::printf(
      "%zu particles, %zu blocks of eight: three gathers %.2f ns, eight loads and a transpose %.2f ns "
      "(%.2fx) [%g]\n",
      n, idx.size() / 8, gathers, loads, gathers / loads, sink);
  return 0;
}
#else
int main() {
  std::printf("built without AVX-512: nothing to compare\n");
  return 0;
}
#endif
