#pragma once
// A cheap clock for the timers inside a step (the stages, a rank's work and its waits):
// the processor's time-stamp counter where it runs at a constant rate (x86-64 with an
// invariant counter), steady_clock elsewhere. On this project's virtual machines a
// steady_clock read costs some 30 ns (the kernel's kvm-clock page) against 12 for the
// counter, and a 1,000-sphere pour on 2 ranks, whose steps take some 15 us with a dozen
// timed stages each, spent 3.6 % of its samples there (docs/BENCHMARKS.md).
#include <chrono>
#include <cstdint>

#if defined(__x86_64__)
#include <cpuid.h>
#include <x86intrin.h>
#endif

namespace granpack {

class TickClock {
 public:
  // Ticks since some fixed origin (monotonic).
  static uint64_t now() {
#if defined(__x86_64__)
    if (counter_usable()) return __rdtsc();
#endif
    return static_cast<uint64_t>(
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
            .count());
  }
  // A span of ticks in seconds, at the rate measured against steady_clock on first use.
  static double seconds(uint64_t ticks) { return static_cast<double>(ticks) * seconds_per_tick(); }
  static double seconds_per_tick() {
    static const double rate = calibrate();
    return rate;
  }

 private:
  static bool counter_usable() {
#if defined(__x86_64__)
    static const bool usable = [] {
      unsigned a = 0, b = 0, c = 0, d = 0;
      // CPUID 0x80000007, EDX bit 8: the counter is invariant (constant rate, never stops).
      return __get_cpuid(0x80000007, &a, &b, &c, &d) != 0 && ((d >> 8) & 1u) != 0;
    }();
    return usable;
#else
    return false;
#endif
  }
  // Ticks against steady_clock over 2 ms (a relative error near 1e-5: each read is
  // good to some 30 ns).
  static double calibrate() {
    if (!counter_usable()) return 1e-9;
    using Clock = std::chrono::steady_clock;
    const Clock::time_point t0 = Clock::now();
    const uint64_t c0 = now();
    Clock::time_point t1 = t0;
    while (t1 - t0 < std::chrono::milliseconds(2)) t1 = Clock::now();
    const uint64_t c1 = now();
    return c1 > c0 ? std::chrono::duration<double>(t1 - t0).count() / static_cast<double>(c1 - c0) : 1e-9;
  }
};

}  // namespace granpack
