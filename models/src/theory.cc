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

double ExtraTermsAllanVariance(const ExtraNoiseTerms& t, double tau) {
  double av = 0.0;
  if (t.quantization_rad > 0) av += 3.0 * t.quantization_rad * t.quantization_rad / (tau * tau);
  if (t.bias_instability_rad_s > 0) {
    av += 2.0 * std::log(2.0) / 3.14159265358979323846 * t.bias_instability_rad_s * t.bias_instability_rad_s;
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
      ac(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(i)) += ExtraTermsAllanVariance(terms[i], tau);
    }
  }
  return ac;
}

double TheoreticalVirtualAllanVariance(const ArrayNoiseModel& model, const Eigen::VectorXd& c, double m,
                                       const TheoryOptions& options) {
  return c.dot(TheoreticalAllanCovariance(model, m, options) * c);
}

}  // namespace vgyro
