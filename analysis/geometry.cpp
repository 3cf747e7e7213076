#include "analysis/geometry.hpp"

#include <algorithm>
#include <array>
#include <cmath>

namespace granpack::analysis {

double sphere_slab_volume(double a, double zc, double z1, double z2) {
  const double lo = std::max(z1, zc - a) - zc, hi = std::min(z2, zc + a) - zc;
  if (hi <= lo) return 0.0;
  // integral of pi (a^2 - z^2) dz
  auto F = [a](double z) { return M_PI * (a * a * z - z * z * z / 3.0); };
  return F(hi) - F(lo);
}

double disk_disk_area(double s, double rho, double r) {
  if (s <= 0.0 || r <= 0.0) return 0.0;
  if (rho >= s + r) return 0.0;
  if (rho <= std::fabs(r - s)) {
    const double m = std::min(r, s);
    return M_PI * m * m;
  }
  const double c1 = std::clamp((rho * rho + s * s - r * r) / (2.0 * rho * s), -1.0, 1.0);
  const double c2 = std::clamp((rho * rho + r * r - s * s) / (2.0 * rho * r), -1.0, 1.0);
  const double k = (-rho + s + r) * (rho + s - r) * (rho - s + r) * (rho + s + r);
  return s * s * std::acos(c1) + r * r * std::acos(c2) - 0.5 * std::sqrt(std::max(0.0, k));
}

namespace {
// Gauss-Legendre nodes and weights on [-1, 1], computed once by Newton iteration.
struct GaussLegendre {
  static constexpr int n = 48;
  std::array<double, n> x{}, w{};
  GaussLegendre() {
    for (int i = 0; i < n; ++i) {
      double z = std::cos(M_PI * (i + 0.75) / (n + 0.5));
      for (int it = 0; it < 100; ++it) {
        double p1 = 1.0, p2 = 0.0;
        for (int j = 1; j <= n; ++j) {
          const double p3 = p2;
          p2 = p1;
          p1 = ((2.0 * j - 1.0) * z * p2 - (j - 1.0) * p3) / j;
        }
        const double pp = n * (z * p1 - p2) / (z * z - 1.0);
        const double dz = p1 / pp;
        z -= dz;
        if (std::fabs(dz) < 1e-15) {
          x[i] = z;
          w[i] = 2.0 / ((1.0 - z * z) * pp * pp);
          break;
        }
      }
    }
  }
};
const GaussLegendre& gl() {
  static const GaussLegendre g;
  return g;
}
}  // namespace

double sphere_cylinder_volume(double a, double rho, double zc, double r, double z1, double z2) {
  const double lo = std::max(z1, zc - a) - zc, hi = std::min(z2, zc + a) - zc;
  if (hi <= lo) return 0.0;
  if (rho + a <= r) return sphere_slab_volume(a, zc, z1, z2);  // wholly inside radially
  if (rho - a >= r) return 0.0;
  // Substitution z = a sin(t) removes the square-root end singularity of the slices.
  const double t_lo = std::asin(std::clamp(lo / a, -1.0, 1.0));
  const double t_hi = std::asin(std::clamp(hi / a, -1.0, 1.0));
  // The slice area has kinks where a slice disk becomes tangent to the cylinder: split
  // the interval there so each piece is smooth.
  std::array<double, 8> cuts{};
  int nc = 0;
  cuts[nc++] = t_lo;
  for (double sk : {std::fabs(r - rho), rho - r, rho + r}) {
    if (sk <= 0.0 || sk >= a) continue;
    const double tk = std::acos(sk / a);
    for (double t : {-tk, tk})
      if (t > t_lo && t < t_hi) cuts[nc++] = t;
  }
  cuts[nc++] = t_hi;
  // At most 8 cuts: an insertion sort (std::sort's bounds are beyond what the compiler
  // can see here, and it warns).
  for (int i = 1; i < nc; ++i)
    for (int j = i; j > 0 && cuts[j] < cuts[j - 1]; --j) std::swap(cuts[j], cuts[j - 1]);
  const auto& g = gl();
  double total = 0.0;
  for (int piece = 0; piece + 1 < nc; ++piece) {
    const double mid = 0.5 * (cuts[piece] + cuts[piece + 1]), half = 0.5 * (cuts[piece + 1] - cuts[piece]);
    if (half <= 0.0) continue;
    double sum = 0.0;
    for (int k = 0; k < GaussLegendre::n; ++k) {
      const double t = mid + half * g.x[k];
      const double sl = a * std::cos(t);  // slice radius
      sum += g.w[k] * disk_disk_area(sl, rho, r) * a * std::cos(t);
    }
    total += sum * half;
  }
  return total;
}

}  // namespace granpack::analysis
