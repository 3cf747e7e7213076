#include "analysis/fits.hpp"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_matrix.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace granpack::analysis {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct FitData {
  const Model* model;
  const std::vector<double>* x;
  const std::vector<double>* y;
  size_t np;
};

int residuals(const gsl_vector* params, void* data, gsl_vector* f) {
  auto* d = static_cast<FitData*>(data);
  std::vector<double> p(d->np);
  for (size_t k = 0; k < d->np; ++k) p[k] = gsl_vector_get(params, k);
  for (size_t i = 0; i < d->x->size(); ++i) gsl_vector_set(f, i, (*d->model)(p, (*d->x)[i]) - (*d->y)[i]);
  return GSL_SUCCESS;
}

// Standard errors at p: J by central differences, covariance by GSL (which drops the
// directions the data do not determine: those parameters get NaN).
std::vector<double> standard_errors(const Model& model, const std::vector<double>& p, const std::vector<double>& x,
                                    const std::vector<double>& y) {
  const size_t n = x.size(), np = p.size();
  std::vector<double> err(np, kNaN);
  if (n <= np) return err;
  gsl_matrix* J = gsl_matrix_alloc(n, np);
  gsl_matrix* cov = gsl_matrix_alloc(np, np);
  double ssr = 0.0;
  for (size_t i = 0; i < n; ++i) ssr += (model(p, x[i]) - y[i]) * (model(p, x[i]) - y[i]);
  for (size_t k = 0; k < np; ++k) {
    const double step = 1e-6 * std::max(1.0, std::fabs(p[k]));
    auto hi = p, lo = p;
    hi[k] += step;
    lo[k] -= step;
    for (size_t i = 0; i < n; ++i) gsl_matrix_set(J, i, k, (model(hi, x[i]) - model(lo, x[i])) / (2.0 * step));
  }
  if (gsl_multifit_nlinear_covar(J, 1e-10, cov) == GSL_SUCCESS) {
    const double s2 = ssr / static_cast<double>(n - np);
    for (size_t k = 0; k < np; ++k) {
      const double c = gsl_matrix_get(cov, k, k);
      if (c > 0.0 && std::isfinite(c)) err[k] = std::sqrt(c * s2);
    }
  }
  gsl_matrix_free(J);
  gsl_matrix_free(cov);
  return err;
}

}  // namespace

LeastSquares least_squares(const Model& model, std::vector<double> p0, const std::vector<double>& x,
                           const std::vector<double>& y) {
  const size_t n = x.size(), np = p0.size();
  if (n < np) throw std::invalid_argument("least_squares: fewer data points than parameters");
  // GSL's default handler aborts the process; report failures through the status instead.
  gsl_set_error_handler_off();
  FitData data{&model, &x, &y, np};
  gsl_multifit_nlinear_fdf fdf;
  fdf.f = residuals;
  fdf.df = nullptr;  // finite-difference Jacobian
  fdf.fvv = nullptr;
  fdf.n = n;
  fdf.p = np;
  fdf.params = &data;
  gsl_multifit_nlinear_parameters params = gsl_multifit_nlinear_default_parameters();
  gsl_multifit_nlinear_workspace* w = gsl_multifit_nlinear_alloc(gsl_multifit_nlinear_trust, &params, n, np);
  gsl_vector* start = gsl_vector_alloc(np);
  for (size_t k = 0; k < np; ++k) gsl_vector_set(start, k, p0[k]);
  int info = 0;
  int status = gsl_multifit_nlinear_init(start, &fdf, w);
  if (status == GSL_SUCCESS) status = gsl_multifit_nlinear_driver(200, 1e-10, 1e-10, 1e-12, nullptr, nullptr, &info, w);
  bool finite = true;
  for (size_t k = 0; k < np; ++k) finite = finite && std::isfinite(gsl_vector_get(gsl_multifit_nlinear_position(w), k));
  LeastSquares out;
  // A fit that does not converge keeps the best point reached; one that broke keeps p0.
  if ((status == GSL_SUCCESS || status == GSL_EMAXITER || status == GSL_ENOPROG) && finite)
    for (size_t k = 0; k < np; ++k) p0[k] = gsl_vector_get(gsl_multifit_nlinear_position(w), k);
  out.converged = status == GSL_SUCCESS && finite;
  gsl_vector_free(start);
  gsl_multifit_nlinear_free(w);
  out.p = p0;
  out.error = standard_errors(model, out.p, x, y);
  return out;
}

double chi2(const std::vector<double>& data, const std::vector<double>& fit) {
  if (data.size() < 2) return 0.0;
  double s = 0.0;
  for (size_t i = 0; i < data.size(); ++i) s += (fit[i] - data[i]) * (fit[i] - data[i]);
  return s / static_cast<double>(data.size() - 1);
}

double janssen(double lbar, double l, double rho_g, double h) { return rho_g * lbar * (1.0 - std::exp(-h / l)); }

double vanel_clement(double a, double l, double rho_g, double h) {
  if (h < a) return rho_g * h;
  return rho_g * (a + l * (1.0 - std::exp(-(h - a) / l)));
}

namespace {
std::vector<double> evaluate(const Profile& p, const std::function<double(double)>& f) {
  std::vector<double> out;
  for (double h : p.h) out.push_back(f(h));
  return out;
}
// Lengths enter the models as |l|: the solver may step through zero, the value cannot.
double length(double q) { return std::max(std::fabs(q), 1e-9); }
}  // namespace

JanssenFit fit_janssen(const Profile& p, double rho_g, double sigma_sat) {
  const double lbar = sigma_sat / rho_g;
  return {lbar, chi2(p.sigma, evaluate(p, [&](double h) { return janssen(lbar, lbar, rho_g, h); }))};
}

ModifiedJanssenFit fit_modified_janssen(const Profile& p, double rho_g, double sigma_sat) {
  const double lbar = sigma_sat / rho_g;
  auto model = [&](const std::vector<double>& q, double h) { return janssen(lbar, length(q[0]), rho_g, h); };
  const auto fit = least_squares(model, {std::max(lbar, 1e-3)}, p.h, p.sigma);
  const double l = length(fit.p[0]);
  return {{l, fit.error[0]},
          lbar,
          chi2(p.sigma, evaluate(p, [&](double h) { return janssen(lbar, l, rho_g, h); })),
          fit.converged};
}

VanelClementFit fit_vanel_clement(const Profile& p, double rho_g, double sigma_sat) {
  // Asymptote rho g (a + l) = sigma_sat gives a start; a and l are both free.
  const double total = std::max(sigma_sat / rho_g, 1e-3);
  auto model = [&](const std::vector<double>& q, double h) { return vanel_clement(q[0], length(q[1]), rho_g, h); };
  auto fit = least_squares(model, {0.3 * total, 0.7 * total}, p.h, p.sigma);
  VanelClementFit out;
  out.a_at_bound = fit.p[0] < 0.0;
  if (out.a_at_bound) {
    // The constrained optimum lies on the bound a = 0: fit l alone there.
    auto on_bound = [&](const std::vector<double>& q, double h) { return vanel_clement(0.0, length(q[0]), rho_g, h); };
    const auto l_only = least_squares(on_bound, {std::max(fit.p[1], 0.7 * total)}, p.h, p.sigma);
    fit.p = {0.0, l_only.p[0]};
    fit.error = {kNaN, l_only.error[0]};
    fit.converged = l_only.converged;
  }
  const double a = fit.p[0], l = length(fit.p[1]);
  out.a = {a, fit.error[0]};
  out.l = {l, fit.error[1]};
  out.converged = fit.converged;
  out.chi2 = chi2(p.sigma, evaluate(p, [&](double h) { return vanel_clement(a, l, rho_g, h); }));
  return out;
}

}  // namespace granpack::analysis
