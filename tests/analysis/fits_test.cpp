// Synthetic profiles from each fit formula, with noise: the fits recover their parameters.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "analysis/fits.hpp"

namespace granpack::analysis {
namespace {

Profile synthetic(const std::function<double(double)>& f, double noise, uint32_t seed) {
  std::mt19937 gen(seed);
  std::normal_distribution<double> n(0.0, noise);
  Profile p;
  for (double h = 0.5; h < 90.0; h += 1.0) {
    p.h.push_back(h);
    p.sigma.push_back(f(h) + n(gen));
  }
  return p;
}

const double kRhoG = 0.6 * 1.909859317;

TEST(Fits, ModifiedJanssenRecoversL) {
  const double lbar = 8.0, l = 5.0;
  for (uint32_t seed : {1u, 2u, 3u}) {
    const auto p = synthetic([&](double h) { return janssen(lbar, l, kRhoG, h); }, 0.05, seed);
    const auto fit = fit_modified_janssen(p, kRhoG, kRhoG * lbar);
    EXPECT_NEAR(fit.l.value, l, 0.05 * l);
    EXPECT_NEAR(fit.lbar, lbar, 1e-12);
    EXPECT_NEAR(fit.chi2, 0.05 * 0.05, 0.0015);  // the noise variance
  }
}

TEST(Fits, JanssenUsesTheAsymptoteAsLength) {
  const double lbar = 6.0;
  const auto p = synthetic([&](double h) { return janssen(lbar, lbar, kRhoG, h); }, 0.0, 1);
  const auto fit = fit_janssen(p, kRhoG, kRhoG * lbar);
  EXPECT_NEAR(fit.l, lbar, 1e-12);
  EXPECT_LT(fit.chi2, 1e-20);
}

TEST(Fits, VanelClementRecoversAAndL) {
  const double a = 4.0, l = 6.0;
  for (uint32_t seed : {4u, 5u}) {
    const auto p = synthetic([&](double h) { return vanel_clement(a, l, kRhoG, h); }, 0.03, seed);
    const auto fit = fit_vanel_clement(p, kRhoG, kRhoG * (a + l));
    EXPECT_NEAR(fit.a.value, a, 0.1 * a);
    EXPECT_NEAR(fit.l.value, l, 0.05 * l);
    EXPECT_FALSE(fit.a_at_bound);
  }
}

TEST(Fits, DegenerateDataNeverAbort) {
  // All points at one depth: the Jacobian is rank-deficient; GSL must not abort.
  Profile p;
  for (int k = 0; k < 5; ++k) p.h.push_back(3.0), p.sigma.push_back(1.0);
  const auto vc = fit_vanel_clement(p, kRhoG, 2.0);
  EXPECT_TRUE(std::isfinite(vc.a.value));
  EXPECT_TRUE(std::isfinite(vc.l.value));
}

TEST(Fits, StandardErrorsMatchTheScatterOverNoiseRealizations) {
  // 40 noisy copies of one Vanel-Clement profile: the reported errors of a and l agree
  // with the spread of the estimates (within 30 %: the spread of 40 samples is known to
  // about 11 %, the linearization adds a little).
  const double a = 4.0, l = 6.0, noise = 0.05;
  std::vector<double> as, ls;
  double err_a = 0, err_l = 0;
  for (uint32_t seed = 10; seed < 50; ++seed) {
    const auto p = synthetic([&](double h) { return vanel_clement(a, l, kRhoG, h); }, noise, seed);
    const auto fit = fit_vanel_clement(p, kRhoG, kRhoG * (a + l));
    ASSERT_TRUE(fit.converged);
    as.push_back(fit.a.value), ls.push_back(fit.l.value);
    err_a += fit.a.error / 40.0, err_l += fit.l.error / 40.0;
  }
  auto spread = [](const std::vector<double>& v) {
    double m = 0, s = 0;
    for (double x : v) m += x / v.size();
    for (double x : v) s += (x - m) * (x - m) / (v.size() - 1);
    return std::sqrt(s);
  };
  EXPECT_NEAR(err_a / spread(as), 1.0, 0.3) << err_a << " vs " << spread(as);
  EXPECT_NEAR(err_l / spread(ls), 1.0, 0.3) << err_l << " vs " << spread(ls);
}

TEST(Fits, VanelClementDepthStaysNonNegative) {
  // A profile steeper than hydrostatic at the top, as a shallow pack gives: the
  // Vanel-Clement form continued to a = -1.5 d. The free fit would put a below zero;
  // the constrained fit stops at a = 0 and says so.
  const double l = 7.0, a = -1.5;
  const auto p = synthetic([&](double h) { return kRhoG * (a + l * (1.0 - std::exp(-(h - a) / l))); }, 0.01, 3);
  const auto fit = fit_vanel_clement(p, kRhoG, kRhoG * l);
  EXPECT_TRUE(fit.a_at_bound);
  EXPECT_EQ(fit.a.value, 0.0);
  EXPECT_TRUE(std::isnan(fit.a.error));
  EXPECT_GT(fit.l.value, 0.0);
  EXPECT_TRUE(std::isfinite(fit.l.error));
}

TEST(Fits, Chi2DefinitionOfTheSpec) { EXPECT_DOUBLE_EQ(chi2({1, 2, 3}, {1, 2, 5}), 4.0 / 2.0); }

}  // namespace
}  // namespace granpack::analysis
