#include "vgyro/core/chi_square.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// log(x^a e^-x / Gamma(a)), the common factor of the series and the continued fraction.
double LogPrefactor(double a, double x) { return a * std::log(x) - x - std::lgamma(a); }

// P(a, x) by its power series; converges quickly for x < a + 1.
double GammaPSeries(double a, double x) {
  double term = 1.0 / a, sum = term;
  for (int n = 1; n < 100000; ++n) {
    term *= x / (a + n);
    sum += term;
    if (std::abs(term) < std::abs(sum) * 1e-16) break;
  }
  return sum * std::exp(LogPrefactor(a, x));
}

// Q(a, x) by its continued fraction (modified Lentz); converges quickly for x >= a + 1.
double GammaQContinuedFraction(double a, double x) {
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 100000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-16) break;
  }
  return std::exp(LogPrefactor(a, x)) * h;
}

// Standard normal z with P(Z <= z) = p, by bisection on erfc (used only for nu > 1e6).
double NormalQuantile(double p) {
  double lo = -40.0, hi = 40.0;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p) lo = mid; else hi = mid;
  }
  return 0.5 * (lo + hi);
}

double WilsonHilferty(double p, double nu) {
  const double z = NormalQuantile(p), c = 2.0 / (9.0 * nu);
  return nu * std::pow(std::max(1e-12, 1.0 - c + z * std::sqrt(c)), 3.0);
}

bool ValidDof(double nu) { return nu > 0.0 && std::isfinite(nu); }
bool ValidProbability(double p) { return p > 0.0 && p < 1.0; }

// x with tail(x) = target for a tail that decreases in x (the survival function) when upper, or
// increases (the CDF) when not.
double Bisect(double target, double nu, bool upper) {
  auto below = [&](double x) {  // true when x lies below the quantile
    return upper ? ChiSquareSurvival(x, nu) > target : ChiSquareCdf(x, nu) < target;
  };
  double lo = 0.0, hi = 2.0 * nu + 10.0;
  while (below(hi) && hi < 1e300) hi *= 2.0;
  for (int i = 0; i < 400 && hi - lo > 1e-14 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (below(mid)) lo = mid; else hi = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace

double ChiSquareSurvival(double x, double nu) {
  if (!ValidDof(nu) || std::isnan(x)) return kNaN;
  if (x <= 0.0) return 1.0;
  if (std::isinf(x)) return 0.0;
  const double a = 0.5 * nu, y = 0.5 * x;
  if (y < a + 1.0) return std::clamp(1.0 - GammaPSeries(a, y), 0.0, 1.0);
  return std::clamp(GammaQContinuedFraction(a, y), 0.0, 1.0);
}

double ChiSquareCdf(double x, double nu) {
  if (!ValidDof(nu) || std::isnan(x)) return kNaN;
  if (x <= 0.0) return 0.0;
  if (std::isinf(x)) return 1.0;
  const double a = 0.5 * nu, y = 0.5 * x;
  if (y < a + 1.0) return std::clamp(GammaPSeries(a, y), 0.0, 1.0);
  return std::clamp(1.0 - GammaQContinuedFraction(a, y), 0.0, 1.0);
}

double ChiSquareQuantile(double p, double nu) {
  if (!ValidDof(nu) || !ValidProbability(p)) return kNaN;
  if (nu > 1e6) return WilsonHilferty(p, nu);
  // Bisect the tail that holds the probability: the CDF below the median, the survival above it.
  return p <= 0.5 ? Bisect(p, nu, /*upper=*/false) : Bisect(1.0 - p, nu, /*upper=*/true);
}

double ChiSquareUpperQuantile(double alpha, double nu) {
  if (!ValidDof(nu) || !ValidProbability(alpha)) return kNaN;
  if (nu > 1e6) return WilsonHilferty(1.0 - alpha, nu);
  return alpha <= 0.5 ? Bisect(alpha, nu, /*upper=*/true) : Bisect(1.0 - alpha, nu, /*upper=*/false);
}

}  // namespace vgyro
