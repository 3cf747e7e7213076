#pragma once
// An order-independent sum of doubles: each term is rounded to a multiple of 2^-64 and
// added as a 128-bit integer, so any grouping (threads, storage order, ranks) gives the
// same bits. Terms must stay below 2^62 in magnitude (a kinetic energy that large has
// failed the run's guards long before). Used where a sum steers the run (the relax
// threshold), so that the trajectory cannot depend on how the sum was split.
#include <cmath>
#include <cstdint>

namespace granpack {

class ExactSum {
 public:
  static constexpr double kScale = 18446744073709551616.0;      // 2^64
  static constexpr double kLimit = 4.6e18;                      // below 2^62
  static constexpr double kInt64Range = 9223372036854775808.0;  // 2^63

  void add(double x) {
    // Clamped as fmax(fmin(x, limit), -limit) would (a NaN gives +limit), by comparisons:
    // fmin and fmax are calls into the C library, which cost the second half-kick's loop
    // its registers.
    const double below = x < kLimit ? x : kLimit;
    const double clamped = below > -kLimit ? below : -kLimit;
    const double scaled = std::nearbyint(clamped * kScale);
    // Terms below 2^63 once scaled (below 0.5 before: a particle's kinetic energy in any
    // settled or slow scene) convert in one instruction; the rest through the 128-bit
    // conversion of the runtime library. Both give the same integer.
    if (std::fabs(scaled) < kInt64Range)
      acc_ += static_cast<int64_t>(scaled);
    else
      acc_ += static_cast<__int128>(scaled);
  }
  // A term that add() would have clamped, scaled and rounded to `scaled` (below 2^63 in
  // magnitude), those steps taken elsewhere (in vector lanes).
  void add_scaled(int64_t scaled) { acc_ += scaled; }
  ExactSum& operator+=(const ExactSum& o) {
    acc_ += o.acc_;
    return *this;
  }
  double value() const { return static_cast<double>(acc_) / kScale; }

 private:
  __int128 acc_ = 0;
};

}  // namespace granpack
