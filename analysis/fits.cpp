#include "analysis/fits.hpp"

#include <gsl/gsl_errno.h>
#include <gsl/gsl_multifit_nlinear.h>
#include <gsl/gsl_vector.h>

#include <cmath>
#include <stdexcept>

namespace granpack::analysis {

namespace {
struct FitData {
  const std::function<double(const std::vector<double>&, double)>* model;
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
}  // namespace

std::vector<double> least_squares(const std::function<double(const std::vector<double>&, double)>& model,
                                  std::vector<double> p0, const std::vector<double>& x, const std::vector<double>& y) {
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
  // A fit that does not converge keeps the best point reached; one that broke keeps p0.
  if ((status == GSL_SUCCESS || status == GSL_EMAXITER || status == GSL_ENOPROG) && finite)
    for (size_t k = 0; k < np; ++k) p0[k] = gsl_vector_get(gsl_multifit_nlinear_position(w), k);
  gsl_vector_free(start);
  gsl_multifit_nlinear_free(w);
  return p0;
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
}  // namespace

JanssenFit fit_janssen(const Profile& p, double rho_g, double sigma_sat) {
  const double lbar = sigma_sat / rho_g;
  return {lbar, chi2(p.sigma, evaluate(p, [&](double h) { return janssen(lbar, lbar, rho_g, h); }))};
}

ModifiedJanssenFit fit_modified_janssen(const Profile& p, double rho_g, double sigma_sat) {
  const double lbar = sigma_sat / rho_g;
  // Fit log(l) so that l stays positive.
  auto model = [&](const std::vector<double>& q, double h) { return janssen(lbar, std::exp(q[0]), rho_g, h); };
  auto q = least_squares(model, {std::log(std::max(lbar, 1e-3))}, p.h, p.sigma);
  const double l = std::exp(q[0]);
  return {l, lbar, chi2(p.sigma, evaluate(p, [&](double h) { return janssen(lbar, l, rho_g, h); }))};
}

VanelClementFit fit_vanel_clement(const Profile& p, double rho_g, double sigma_sat) {
  // Asymptote rho g (a + l) = sigma_sat gives a start; a and l are both free.
  const double total = sigma_sat / rho_g;
  auto model = [&](const std::vector<double>& q, double h) { return vanel_clement(q[0], std::exp(q[1]), rho_g, h); };
  auto q = least_squares(model, {0.3 * total, std::log(std::max(0.7 * total, 1e-3))}, p.h, p.sigma);
  const double a = q[0], l = std::exp(q[1]);
  return {l, a, chi2(p.sigma, evaluate(p, [&](double h) { return vanel_clement(a, l, rho_g, h); }))};
}

}  // namespace granpack::analysis
