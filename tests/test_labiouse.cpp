// The engineering formula and the alpha(t) fit (spec section 7).
#include <gtest/gtest.h>

#include <cmath>

#include "cases/lib/labiouse.hpp"
#include "engine/errors.hpp"

namespace dem::cases {
namespace {

TEST(Labiouse, HandComputedValues) {
  // 1.765 * 5200^0.4 * 0.5^0.2 * (11.2 * 10)^0.6, worked by hand:
  // 5200^0.4 = exp(0.4 ln 5200) = exp(3.42256) = 30.6479; 0.5^0.2 = 0.870551;
  // 112^0.6 = exp(0.6 ln 112) = exp(2.83110) = 16.9641  ->  1.765 * 30.6479 * 0.870551 * 16.9641
  EXPECT_NEAR(labiouse_peak_force_kN(5200, 0.5, 11.2, 10), 798.86, 0.05);
  // scaling: (W H)^0.6, so 5x the height gives 5^0.6 = 2.62653 x the force
  EXPECT_NEAR(
      labiouse_peak_force_kN(5200, 0.5, 11.2, 50) / labiouse_peak_force_kN(5200, 0.5, 11.2, 10),
      std::pow(5.0, 0.6), 1e-12);
  EXPECT_NEAR(labiouse_peak_force_kN(1, 1, 1, 1), 1.765, 1e-12);
  EXPECT_THROW(labiouse_peak_force_kN(0, 0.5, 11.2, 10), Error);
}

TEST(AlphaFit, RecoversKnownCoefficients) {
  const double a = 1.45, b = 0.62, c = 0.71;
  std::vector<double> t, y;
  for (int h = 0; h < 5; ++h)
    for (int k = 1; k <= 5; ++k) t.push_back(k), y.push_back(a - b * std::pow(c, k));
  const AlphaFit f = fit_alpha(t, y);
  EXPECT_NEAR(f.a, a, 1e-8);
  EXPECT_NEAR(f.b, b, 1e-8);
  EXPECT_NEAR(f.c, c, 1e-8);
  EXPECT_LT(f.largest, 1e-9);
  EXPECT_EQ(f.residuals.size(), t.size());
}

TEST(AlphaFit, NoisyDataGivesResidualsAndClosePrameters) {
  const double a = 1.3, b = 0.5, c = 0.6;
  std::vector<double> t, y;
  const double noise[] = {0.004, -0.003, 0.002, -0.004, 0.001, 0.003, -0.002, 0.0, -0.001, 0.002};
  for (int k = 0; k < 10; ++k)
    t.push_back(1 + k % 5), y.push_back(a - b * std::pow(c, 1 + k % 5) + noise[k]);
  const AlphaFit f = fit_alpha(t, y);
  EXPECT_NEAR(f.a, a, 0.03);
  EXPECT_NEAR(f.c, c, 0.1);
  EXPECT_GT(f.rms, 0.0);
  EXPECT_LT(f.largest, 0.01);
}

TEST(AlphaFit, RefusesDegenerateInput) {
  EXPECT_THROW(fit_alpha({1, 2}, {1, 1.1}), Error);
  try {
    fit_alpha({1, 1, 2, 2}, {1, 1, 1.2, 1.2});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("3 distinct"), std::string::npos) << e.what();
  }
  EXPECT_THROW(fit_alpha({1, 2, 3}, {1, NAN, 1.2}), Error);
  EXPECT_THROW(fit_alpha({1, 2, 3}, {1, 1.1}), Error);
}

}  // namespace
}  // namespace dem::cases
