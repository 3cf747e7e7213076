// Synthetic profiles from each fit formula, with noise: the fits recover their parameters.
#include <gtest/gtest.h>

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
    EXPECT_NEAR(fit.l, l, 0.05 * l);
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
    EXPECT_NEAR(fit.a, a, 0.1 * a);
    EXPECT_NEAR(fit.l, l, 0.05 * l);
  }
}

TEST(Fits, DegenerateDataNeverAbort) {
  // All points at one depth: the Jacobian is rank-deficient; GSL must not abort.
  Profile p;
  for (int k = 0; k < 5; ++k) p.h.push_back(3.0), p.sigma.push_back(1.0);
  const auto vc = fit_vanel_clement(p, kRhoG, 2.0);
  EXPECT_TRUE(std::isfinite(vc.a));
  EXPECT_TRUE(std::isfinite(vc.l));
}

TEST(Fits, Chi2DefinitionOfTheSpec) {
  EXPECT_DOUBLE_EQ(chi2({1, 2, 3}, {1, 2, 5}), 4.0 / 2.0);
}

}  // namespace
}  // namespace granpack::analysis
