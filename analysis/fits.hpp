#pragma once
// Fits of the vertical stress profile sigma_zz(h), h the depth below the pack top
// (SPEC.md section 5), by non-linear least squares (GSL's trust-region solver), each
// fitted parameter with its standard error.
#include <functional>
#include <vector>

namespace granpack::analysis {

struct Profile {
  std::vector<double> h, sigma;
};

using Model = std::function<double(const std::vector<double>&, double)>;

struct LeastSquares {
  std::vector<double> p;      // the best point reached (p0 when the solver broke down)
  std::vector<double> error;  // standard errors; NaN where the data do not determine a parameter
  bool converged = false;
};

// Minimizes sum (model(p, x_i) - y_i)^2 from p0. The standard errors are those of the
// linearized problem at the solution, sqrt(diag(s^2 (J^T J)^-1)) with s^2 = SSR/(N - P)
// and J by central differences: GSL's covariance, in the parameters as the model takes them.
LeastSquares least_squares(const Model& model, std::vector<double> p0, const std::vector<double>& x,
                           const std::vector<double>& y);

// chi2 = sum (y_i - x_i)^2 / (N - 1), x data, y fit.
double chi2(const std::vector<double>& data, const std::vector<double>& fit);

double janssen(double lbar, double l, double rho_g, double h);     // rho g lbar (1 - exp(-h/l))
double vanel_clement(double a, double l, double rho_g, double h);  // hydrostatic then Janssen

struct Estimate {
  double value, error;  // error NaN: not determined
};

struct JanssenFit {
  double l, chi2;  // l = lbar, set by the asymptote
};
struct ModifiedJanssenFit {
  Estimate l;
  double lbar, chi2;
  bool converged;
};
struct VanelClementFit {
  Estimate a, l;
  double chi2;
  bool converged;
  bool a_at_bound;  // the free fit wanted a < 0: refitted with a = 0 (its error is then NaN)
};

// sigma_sat: the stress of the depth-independent region; lbar = sigma_sat / (rho g).
JanssenFit fit_janssen(const Profile& p, double rho_g, double sigma_sat);
ModifiedJanssenFit fit_modified_janssen(const Profile& p, double rho_g, double sigma_sat);
// a >= 0: the hydrostatic part cannot have a negative depth.
VanelClementFit fit_vanel_clement(const Profile& p, double rho_g, double sigma_sat);

}  // namespace granpack::analysis
