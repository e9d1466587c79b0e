// vgyro/core/chi_square.h: the chi-square distribution, one implementation for every layer that tests
// a statistic against it: calib (model adequacy p-values, the scale screen's line threshold, the Whittle
// likelihood-ratio critical values), allan (confidence bounds of the Allan deviation, non-integer
// equivalent degrees of freedom) and filters (the fault detector's threshold).
//
// All functions take the argument first and the degrees of freedom nu > 0 (non-integer allowed) second.
// They return NaN for nu <= 0, NaN arguments or probabilities outside (0, 1); they never throw.
// Method: the regularized incomplete gamma functions P(a, x) and Q(a, x) with a = nu / 2 at x / 2, by the
// power series below a + 1 and the continued fraction (modified Lentz) above it, each to a relative
// accuracy of ~1e-15; quantiles by bisection of the tail that holds the probability (so an upper quantile
// at alpha = 1e-9 is as accurate as one at 0.05). For nu > 1e6 the quantiles use the Wilson-Hilferty
// cube-root approximation, whose relative error there is below 1e-9.
#ifndef VGYRO_CORE_CHI_SQUARE_H_
#define VGYRO_CORE_CHI_SQUARE_H_

namespace vgyro {

// P(X > x) for X ~ chi^2(nu): 1 for x <= 0, 0 for x = +inf.
double ChiSquareSurvival(double x, double nu);
// P(X <= x) for X ~ chi^2(nu).
double ChiSquareCdf(double x, double nu);
// The lower quantile: x with P(X <= x) = p, 0 < p < 1.
double ChiSquareQuantile(double p, double nu);
// The upper quantile: x with P(X > x) = alpha, 0 < alpha < 1 (a test's critical value at level alpha).
double ChiSquareUpperQuantile(double alpha, double nu);

}  // namespace vgyro

#endif  // VGYRO_CORE_CHI_SQUARE_H_
