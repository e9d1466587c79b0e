// The chi-square functions of vgyro/core/chi_square.h against independent references:
// - closed forms: for even nu = 2k the survival is exp(-x/2) sum_{j<k} (x/2)^j / j!; for nu = 1 it is
//   erfc(sqrt(x/2)); for nu = 3 it is erfc(sqrt(x/2)) + sqrt(2x/pi) exp(-x/2) (integration by parts);
// - tabulated quantiles (NIST/SEMATECH e-Handbook of Statistical Methods, table 1.3.6.7.4, upper critical
//   values of the chi-square distribution), printed to 3 decimals: tolerance 5e-4 (half the last digit);
// - the normal limit for large nu: X ~ nu + sqrt(2 nu) Z (Wilson-Hilferty branch).
// Tolerances of the closed forms: the series and continued fraction stop at a relative term of 1e-16;
// the common factor exp(a ln x - x - lgamma(a)) carries the absolute rounding of an exponent of up to
// ~100 (~2e-14), so 1e-12 relative leaves a margin of ~50.
#include "vgyro/core/chi_square.h"

#include <cmath>

#include <gtest/gtest.h>

namespace vgyro {
namespace {

double EvenDofSurvival(double x, int nu) {
  double term = 1.0, sum = 0.0;
  for (int j = 0; j < nu / 2; ++j) {
    if (j > 0) term *= 0.5 * x / j;
    sum += term;
  }
  return std::exp(-0.5 * x) * sum;
}

TEST(ChiSquare, SurvivalMatchesClosedForms) {
  for (double x : {0.01, 0.5, 1.0, 3.0, 10.0, 40.0, 150.0}) {
    for (int nu : {2, 4, 10, 60}) {
      const double ref = EvenDofSurvival(x, nu);
      EXPECT_NEAR(ChiSquareSurvival(x, nu), ref, 1e-12 * ref + 1e-300) << "x " << x << " nu " << nu;
      EXPECT_NEAR(ChiSquareCdf(x, nu), 1.0 - ref, 1e-12) << "x " << x << " nu " << nu;
    }
    const double ref1 = std::erfc(std::sqrt(0.5 * x));
    EXPECT_NEAR(ChiSquareSurvival(x, 1.0), ref1, 1e-12 * ref1 + 1e-300) << "x " << x;
    const double ref3 = ref1 + std::sqrt(2.0 * x / M_PI) * std::exp(-0.5 * x);
    EXPECT_NEAR(ChiSquareSurvival(x, 3.0), ref3, 1e-12 * ref3 + 1e-300) << "x " << x;
  }
}

TEST(ChiSquare, QuantilesMatchTablesAndClosedForms) {
  EXPECT_NEAR(ChiSquareUpperQuantile(0.05, 1.0), 3.841, 5e-4);
  EXPECT_NEAR(ChiSquareUpperQuantile(0.01, 10.0), 23.209, 5e-4);
  EXPECT_NEAR(ChiSquareUpperQuantile(0.025, 30.0), 46.979, 5e-4);
  EXPECT_NEAR(ChiSquareQuantile(0.05, 10.0), 3.940, 5e-4);   // lower critical value, same table
  EXPECT_NEAR(ChiSquareQuantile(0.01, 100.0), 70.065, 5e-4);
  // nu = 2: exponential with mean 2, so the upper quantile is -2 ln(alpha) exactly, also far in the tail.
  for (double alpha : {0.5, 1e-3, 1e-6, 1e-12}) {
    EXPECT_NEAR(ChiSquareUpperQuantile(alpha, 2.0), -2.0 * std::log(alpha), 1e-10 * -std::log(alpha) + 1e-12);
    // The lower quantile at p = 1 - alpha: 1 - p is exact in floating point (Sterbenz), so the reference
    // uses it rather than alpha, which 1 - alpha rounds (relative 1e-4 at alpha = 1e-12).
    const double p = 1.0 - alpha, tail = 1.0 - p;
    EXPECT_NEAR(ChiSquareQuantile(p, 2.0), -2.0 * std::log(tail), 1e-10 * -std::log(tail) + 1e-12);
  }
  EXPECT_NEAR(ChiSquareQuantile(0.5, 2.0), 2.0 * std::log(2.0), 1e-12);
}

TEST(ChiSquare, QuantileInvertsTheDistribution) {
  // Non-integer dof (the equivalent degrees of freedom of an Allan variance) and tail probabilities on
  // both sides: the quantile solves its equation to the bisection's 1e-14 relative width.
  for (double nu : {0.7, 3.5, 21.0, 200.0, 5000.0}) {
    for (double p : {1e-9, 1e-4, 0.05, 0.5, 0.95}) {
      const double xu = ChiSquareUpperQuantile(p, nu);
      EXPECT_NEAR(ChiSquareSurvival(xu, nu) / p, 1.0, 1e-9) << "nu " << nu << " alpha " << p;
      const double xl = ChiSquareQuantile(p, nu);
      EXPECT_NEAR(ChiSquareCdf(xl, nu) / p, 1.0, 1e-9) << "nu " << nu << " p " << p;
    }
  }
}

TEST(ChiSquare, LargeDofFollowsTheNormalLimit) {
  // Above nu = 1e6 the quantiles are Wilson-Hilferty: mean nu, sd sqrt(2 nu); the skewness correction at
  // z = 1 is (2/3)(z^2 - 1) = 0, so the 84.13 % quantile is nu + sqrt(2 nu) to O(1).
  EXPECT_NEAR(ChiSquareQuantile(0.8413447460685429, 4e6), 4e6 + std::sqrt(8e6), 3.0);
  EXPECT_NEAR(ChiSquareUpperQuantile(1.0 - 0.8413447460685429, 4e6), 4e6 + std::sqrt(8e6), 3.0);
  // Continuity at the switch: the exact branch just below and the approximation just above.
  EXPECT_NEAR(ChiSquareUpperQuantile(0.01, 1e6) / ChiSquareUpperQuantile(0.01, 1e6 + 1.0), 1.0, 1e-6);
}

TEST(ChiSquare, EdgeCasesAreDefined) {
  EXPECT_EQ(ChiSquareSurvival(0.0, 5.0), 1.0);
  EXPECT_EQ(ChiSquareSurvival(-1.0, 5.0), 1.0);
  EXPECT_EQ(ChiSquareSurvival(INFINITY, 5.0), 0.0);
  EXPECT_EQ(ChiSquareCdf(0.0, 5.0), 0.0);
  EXPECT_TRUE(std::isnan(ChiSquareSurvival(1.0, 0.0)));
  EXPECT_TRUE(std::isnan(ChiSquareSurvival(NAN, 3.0)));
  EXPECT_TRUE(std::isnan(ChiSquareQuantile(0.0, 3.0)));
  EXPECT_TRUE(std::isnan(ChiSquareQuantile(1.0, 3.0)));
  EXPECT_TRUE(std::isnan(ChiSquareUpperQuantile(0.5, -1.0)));
  EXPECT_TRUE(std::isnan(ChiSquareUpperQuantile(0.5, INFINITY)));
}

}  // namespace
}  // namespace vgyro
