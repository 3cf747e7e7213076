#pragma once
// The discharge's measurements, apart from the phase so that they are tested alone.
#include <cstdint>
#include <vector>

namespace granpack {

// One row of discharge.csv: time since the outlet opened, particles and their mass still
// in the container, and the mass flow rate over the interval that ends here.
struct DischargeSample {
  double time;
  int64_t particles;
  double mass_left;
  double rate;
};

// The steady mass flow rate: the slope of the mass discharged against time, fitted over
// the samples whose mass left lies in [to_left, from_left] of start_mass, with its
// standard error; points < 3 means no fit.
struct SteadyRate {
  double rate = 0.0, error = 0.0;
  double from_time = 0.0, to_time = 0.0;
  int64_t points = 0;
};
SteadyRate fit_steady_rate(const std::vector<DischargeSample>& samples, double start_mass, double from_left,
                           double to_left);

}  // namespace granpack
