#include "vgyro/models/theory.h"

#include <cmath>

namespace vgyro {

double GaussMarkovAllanShape(double x) {
  if (!(x > 0.0)) return 0.0;
  if (x < 0.5) {
    // f(x) = 2x - 3 + 4 e^-x - e^-2x = sum_{n>=3} (-1)^n (4 - 2^n) x^n / n! (the closed form cancels to
    // rounding noise for small x); 16 terms reach double precision for x < 0.5.
    double f = 0.0, xn = x * x, fact = 2.0, p2 = 4.0;
    for (int n = 3; n < 20; ++n) {
      xn *= x;
      fact *= n;
      p2 *= 2.0;
      f += ((n % 2 == 0) ? 1.0 : -1.0) * (4.0 - p2) * xn / fact;
    }
    return f / (x * x);
  }
  return (2.0 * x - 3.0 + 4.0 * std::exp(-x) - std::exp(-2.0 * x)) / (x * x);
}

namespace {

constexpr double kFlickerFloorFactor = 0.44127120030530317;  // 2 ln2 / pi
// Relaxations summed by the shape: 4^40 T is beyond any record, and the remaining ones add below
// 4^-40 m of the floor.
constexpr int kShapeRelaxations = 40;

}  // namespace

double FlickerRelaxationVariance() {
  // Normalized at m = 4^6 over the simulator's kFlickerRelaxations (the simulator's constant).
  const double m_mid = std::pow(4.0, kFlickerRelaxations / 2.0);
  double unit = 0.0;
  for (int j = 0; j < kFlickerRelaxations; ++j) unit += GaussMarkovAllanShape(m_mid / std::pow(4.0, j));
  return 1.0 / unit;
}

double SampledGaussMarkovAllanShape(double m, double tc_samples) {
  if (!(m > 0.0) || !(tc_samples > 0.0)) return 0.0;
  // AR(1) samples, unit variance, phi = e^(-1/Tc), a = 1 - phi, q = phi^m: with S1, S2 the sums of two
  // adjacent clusters, Var S = m (1 + phi) / a - 2 phi (1 - q) / a^2 and Cov(S1, S2) = phi (1 - q)^2 / a^2,
  // so AV = (Var S - Cov) / m^2 = [m a (2 - a) - phi (1 - q) (3 - q)] / (m a)^2 (= a at m = 1).
  const long double a = -std::expm1(-1.0L / tc_samples);
  const long double ma = m * a;
  // Slow relaxations (m a < 1e-3): the bracket cancels; to first order in m a the process is a random
  // walk of increment variance 2 a, point-sampled: AV = a (2 m^2 + 1) / (3 m), relative error O(m a).
  if (ma < 1e-3L) return static_cast<double>(a * (2.0L * m * m + 1.0L) / (3.0L * m));
  const long double one_minus_q = -std::expm1(-static_cast<long double>(m) / tc_samples);
  const long double num = ma * (2.0L - a) - (1.0L - a) * one_minus_q * (2.0L + one_minus_q);  // 3 - q = 2 + (1 - q)
  return static_cast<double>(num / (ma * ma));
}

double BiasInstabilityAllanShape(double m) {
  if (!(m > 0.0)) return 0.0;
  double sum = 0.0, tc = 1.0;
  for (int j = 0; j < kShapeRelaxations; ++j, tc *= 4.0) sum += SampledGaussMarkovAllanShape(m, tc);
  return FlickerRelaxationVariance() * sum;
}

double BiasInstabilityDifferenceAutocovariance(int lag) {
  if (lag < 0) lag = -lag;
  double sum = 0.0, tc = 1.0;
  for (int j = 0; j < kShapeRelaxations; ++j, tc *= 4.0) {
    const double one_minus_phi = -std::expm1(-1.0 / tc);
    if (lag == 0) {
      sum += 2.0 * one_minus_phi;
    } else {
      sum -= std::exp(-(lag - 1) / tc) * one_minus_phi * one_minus_phi;
    }
  }
  return FlickerRelaxationVariance() * sum;
}

double TermsDifferenceAutocovariance(const ExtraNoiseTerms& t, int lag, double T) {
  if (lag < 0) lag = -lag;
  double g = 0.0;
  if (t.bias_instability_rad_s > 0) {
    g += kFlickerFloorFactor * t.bias_instability_rad_s * t.bias_instability_rad_s *
         BiasInstabilityDifferenceAutocovariance(lag);
  }
  if (t.gauss_markov_sigma_rad_s > 0 && t.gauss_markov_tau_s > 0 && T > 0) {
    const double s2 = t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s;
    const double one_minus_phi = -std::expm1(-T / t.gauss_markov_tau_s);
    g += lag == 0 ? 2.0 * s2 * one_minus_phi
                  : -s2 * std::exp(-(lag - 1) * T / t.gauss_markov_tau_s) * one_minus_phi * one_minus_phi;
  }
  if (t.quantization_rad > 0 && T > 0 && lag <= 2) {
    static constexpr double kQuantization[3] = {6.0, -4.0, 1.0};
    g += kQuantization[lag] * t.quantization_rad * t.quantization_rad / (T * T);
  }
  return g;
}

double ExtraTermsAllanVariance(const ExtraNoiseTerms& t, double tau, double sample_period_s) {
  double av = ExtraTermsAllanVariance(t, tau);
  if (t.bias_instability_rad_s > 0 && sample_period_s > 0) {
    const double floor = kFlickerFloorFactor * t.bias_instability_rad_s * t.bias_instability_rad_s;
    // Cluster sizes are integers: m = tau / T rounded when it is one up to rounding (m T / T is not
    // always m exactly).
    double m = tau / sample_period_s;
    if (std::fabs(m - std::round(m)) < 1e-9 * m) m = std::round(m);
    av += floor * (BiasInstabilityAllanShape(m) - 1.0);
  }
  return av;
}

double ExtraTermsAllanVariance(const ExtraNoiseTerms& t, double tau) {
  double av = 0.0;
  if (t.quantization_rad > 0) av += 3.0 * t.quantization_rad * t.quantization_rad / (tau * tau);
  if (t.bias_instability_rad_s > 0) {
    av += kFlickerFloorFactor * t.bias_instability_rad_s * t.bias_instability_rad_s;
  }
  if (t.gauss_markov_sigma_rad_s > 0 && t.gauss_markov_tau_s > 0) {
    // First-order Gauss-Markov, stationary variance s^2, time constant Tc, x = tau / Tc (IEEE Std 952):
    // AV = s^2 / x^2 (2 x - 3 + 4 e^{-x} - e^{-2x}): 2 s^2 x / 3 for small x, 2 s^2 / x for large x.
    const double s2 = t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s;
    av += s2 * GaussMarkovAllanShape(tau / t.gauss_markov_tau_s);
  }
  if (t.rate_ramp_rad_s2 > 0) av += 0.5 * t.rate_ramp_rad_s2 * t.rate_ramp_rad_s2 * tau * tau;
  return av;
}

Eigen::MatrixXd TheoreticalAllanCovariance(const ArrayNoiseModel& model, double m, const TheoryOptions& options) {
  const double T = model.sample_period_s();
  const double tau = m * T;
  Eigen::MatrixXd ac = model.R_rad2_per_s() / tau + model.Q_rad2_per_s3() * (tau / 3.0);
  if (options.point_sampled_random_walk) ac += model.Q_rad2_per_s3() * (T * T / (6.0 * tau));
  if (options.include_extra_terms) {
    const auto& terms = model.extra_terms();
    for (size_t i = 0; i < terms.size() && static_cast<Eigen::Index>(i) < ac.rows(); ++i) {
      ac(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i)) += ExtraTermsAllanVariance(terms[i], tau, T);
    }
  }
  return ac;
}

double TheoreticalVirtualAllanVariance(const ArrayNoiseModel& model, const Eigen::VectorXd& c, double m,
                                       const TheoryOptions& options) {
  return c.dot(TheoreticalAllanCovariance(model, m, options) * c);
}

}  // namespace vgyro
