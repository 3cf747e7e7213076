#pragma once
// Counter-based random numbers (Random123 Philox4x32-10): a value is a pure function of
// (seed, purpose, a, b, c), so no generator state needs saving and the draws do not
// depend on threads, ranks or the order of evaluation.
#include <Random123/philox.h>

#include <cstdint>

namespace granpack {

enum class RandomPurpose : uint32_t { pour = 1, sediment = 2, rough_base = 3, velocity = 4, test = 99 };

class CounterRandom {
 public:
  CounterRandom(uint64_t seed, RandomPurpose purpose) : seed_(seed), purpose_(static_cast<uint32_t>(purpose)) {}

  // Four uniform numbers in [0, 1), 53 random bits each, for the counter (a, b, c).
  void uniform4(uint64_t a, uint32_t b, uint32_t c, double out[4]) const {
    r123::Philox4x32 rng;
    const r123::Philox4x32::key_type key = {
        {static_cast<uint32_t>(seed_) ^ (purpose_ << 24), static_cast<uint32_t>(seed_ >> 32) + purpose_ * 0x9E3779B9u}};
    for (uint32_t half = 0; half < 2; ++half) {
      const r123::Philox4x32::ctr_type ctr = {
          {static_cast<uint32_t>(a), static_cast<uint32_t>(a >> 32), b, (c << 1) | half}};
      const auto r = rng(ctr, key);
      for (int k = 0; k < 2; ++k) {
        const uint64_t bits = ((static_cast<uint64_t>(r[2 * k]) << 32) | r[2 * k + 1]) >> 11;
        out[2 * half + k] = static_cast<double>(bits) * 0x1.0p-53;
      }
    }
  }

 private:
  uint64_t seed_;
  uint32_t purpose_;
};

}  // namespace granpack
