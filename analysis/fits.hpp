#pragma once
// Fits of the vertical stress profile sigma_zz(h), h the depth below the pack top
// (SPEC.md section 5), by non-linear least squares (GSL's trust-region solver).
#include <functional>
#include <vector>

namespace granpack::analysis {

struct Profile {
  std::vector<double> h, sigma;
};

// Non-linear least squares: minimizes sum (model(p, h_i) - y_i)^2 from p0.
std::vector<double> least_squares(const std::function<double(const std::vector<double>&, double)>& model,
                                  std::vector<double> p0, const std::vector<double>& x, const std::vector<double>& y);

// chi2 = sum (y_i - x_i)^2 / (N - 1), x data, y fit.
double chi2(const std::vector<double>& data, const std::vector<double>& fit);

double janssen(double lbar, double l, double rho_g, double h);             // rho g lbar (1 - exp(-h/l))
double vanel_clement(double a, double l, double rho_g, double h);          // hydrostatic then Janssen

struct JanssenFit { double l, chi2; };
struct ModifiedJanssenFit { double l, lbar, chi2; };
struct VanelClementFit { double l, a, chi2; };

// sigma_sat: the stress of the depth-independent region; lbar = sigma_sat / (rho g).
JanssenFit fit_janssen(const Profile& p, double rho_g, double sigma_sat);
ModifiedJanssenFit fit_modified_janssen(const Profile& p, double rho_g, double sigma_sat);
VanelClementFit fit_vanel_clement(const Profile& p, double rho_g, double sigma_sat);

}  // namespace granpack::analysis
