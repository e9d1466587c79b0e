// theory.h and the simulator's extra noise terms (MATH.md §9), each against a computation of its own.
//
// Theory: ExtraTermsAllanVariance
//   quantization 3 q^2 / tau^2 and bias instability 2 ln2 / pi B^2 (the 0.664 B floor) written out;
//   Gauss-Markov (sigma, Tc): the closed form against a numerical integral of its definition,
//     AV(tau) = 1/tau^2 int_0^{2 tau} K(u) sigma^2 e^{-u/Tc} du, K(u) = 2 tau - 3u (u <= tau), u - 2 tau
//     (tau <= u <= 2 tau) the autocorrelation of the Allan weight (-1 on one cluster, +1 on the next),
//     by composite Simpson on each smooth piece (relative error < 1e-10 with 2 x 4000 intervals), and
//     against its physical limits: a random walk of PSD 2 sigma^2/Tc (AV = 2 sigma^2 tau / (3 Tc),
//     relative error O(tau/Tc)) for tau << Tc, white noise of PSD 2 sigma^2 Tc (AV = 2 sigma^2 Tc / tau,
//     relative error O(Tc/tau)) for tau >> Tc.
//   TheoreticalVirtualAllanVariance: c'(R/tau + Q tau/3 [+ Q T^2/(6 tau)])c + sum c_i^2 extra_i(tau).
//   SampledGaussMarkovAllanShape (AR(1) samples) against the Allan variance written as sums of the
//     autocovariance phi^|k| (Var of a cluster sum minus the covariance of two adjacent ones, summed
//     term by term), to 1e-12 relative, and 1e-3 on its slow-relaxation branch (m a < 1e-3: error O(m a)).
//   BiasInstabilityAllanShape: the bank of relaxations summed from those brute-force sums (m <= 8), its
//     floor (1 within 2e-3 at m = 4^6), and BiasInstabilityDifferenceAutocovariance(0) = 2 shape(1).
//   TermsDifferenceAutocovariance: gamma_d(l) = 2 gamma(l) - gamma(l-1) - gamma(l+1) of each term's rate
//     autocovariance gamma (Gauss-Markov sigma^2 phi^|l|, quantization (2, -1) q^2 / T^2 at lags 0, 1).
//   The simulator's flicker against the shape: 8 records of 2^16 samples, AV at m = 1, 2, 4 and the
//     differences' lag-1, 2 autocovariances, mean over records within 4 standard errors of the mean
//     (the records' own spread), and the shape-free floor (the old flat kernel) more than 8 SE away at m = 1.
// Simulator (no Allan code needed):
//   quantization: the rate is (q_k - q_{k-1})/T with q_k ~ N(0, q^2) white, so T y_k is an MA(1) with
//     variance 2 q^2 and lag-1 correlation -1/2, and the angle over any window telescopes to
//     q_end - q_start (variance 2 q^2 whatever the window's length). Bartlett's formulas give the SEs:
//     sample variance of an MA(1) with rho_1 = -1/2: relative sqrt((2/n)(1 + 2 rho_1^2)) = sqrt(3/n);
//     lag-1 correlation: sqrt((1 - 3 rho_1^2 + 4 rho_1^4)/n) = sqrt(0.5/n). Checked at 4 SE.
//   Gauss-Markov: a stationary AR(1), x_k = phi x_{k-1} + sigma sqrt(1 - phi^2) e_k, phi = e^{-T/Tc}:
//     variance sigma^2 (relative SE sqrt((2/n)(1 + phi^2)/(1 - phi^2))) and lag-l correlation phi^l
//     (SE sqrt([(1 + phi^2)(1 - phi^{2l})/(1 - phi^2) - 2 l phi^{2l}] / n), Bartlett). Checked at 4 SE.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

double GaussMarkovAvByQuadrature(double sigma, double tc, double tau) {
  const auto f = [&](double u) {
    const double k = u <= tau ? 2.0 * tau - 3.0 * u : u - 2.0 * tau;
    return k * sigma * sigma * std::exp(-u / tc);
  };
  const auto simpson = [&](double a, double b, int n) {
    const double h = (b - a) / n;
    double s = f(a) + f(b);
    for (int i = 1; i < n; ++i) s += (i % 2 ? 4.0 : 2.0) * f(a + i * h);
    return s * h / 3.0;
  };
  return (simpson(0.0, tau, 4000) + simpson(tau, 2.0 * tau, 4000)) / (tau * tau);
}

TEST(Theory, ExtraTermsAllanVarianceEachTerm) {
  ExtraNoiseTerms none;
  EXPECT_EQ(ExtraTermsAllanVariance(none, 1.0), 0.0);
  ExtraNoiseTerms q;
  q.quantization_rad = 2e-6;
  for (double tau : {0.01, 1.0, 300.0}) EXPECT_NEAR(ExtraTermsAllanVariance(q, tau), 3 * 4e-12 / (tau * tau), 1e-15 * 3 * 4e-12 / (tau * tau));
  ExtraNoiseTerms b;
  b.bias_instability_rad_s = 1e-5;
  const double floor = 2.0 * std::log(2.0) / 3.14159265358979323846 * 1e-10;
  for (double tau : {0.01, 1.0, 300.0}) EXPECT_NEAR(ExtraTermsAllanVariance(b, tau), floor, 1e-15 * floor);
  EXPECT_NEAR(std::sqrt(floor) / 1e-5, 0.6643, 5e-5);   // the familiar 0.664 B ADEV floor
  // A Gauss-Markov term without its correlation time contributes nothing (the simulator refuses it).
  ExtraNoiseTerms gm0;
  gm0.gauss_markov_sigma_rad_s = 1.0;
  EXPECT_EQ(ExtraTermsAllanVariance(gm0, 1.0), 0.0);
  // Terms add.
  ExtraNoiseTerms all = q;
  all.bias_instability_rad_s = 1e-5;
  all.gauss_markov_sigma_rad_s = 3e-4;
  all.gauss_markov_tau_s = 50.0;
  ExtraNoiseTerms gm = none;
  gm.gauss_markov_sigma_rad_s = 3e-4;
  gm.gauss_markov_tau_s = 50.0;
  EXPECT_NEAR(ExtraTermsAllanVariance(all, 7.0),
              ExtraTermsAllanVariance(q, 7.0) + floor + ExtraTermsAllanVariance(gm, 7.0), 1e-14 * ExtraTermsAllanVariance(all, 7.0));
}

TEST(Theory, GaussMarkovClosedFormAgainstItsIntegralAndLimits) {
  const double sigma = 3e-4, tc = 50.0;
  ExtraNoiseTerms gm;
  gm.gauss_markov_sigma_rad_s = sigma;
  gm.gauss_markov_tau_s = tc;
  for (double x : {0.05, 0.3, 1.0, 2.5, 10.0, 40.0}) {
    const double tau = x * tc;
    const double quad = GaussMarkovAvByQuadrature(sigma, tc, tau);
    EXPECT_NEAR(ExtraTermsAllanVariance(gm, tau), quad, 1e-9 * quad) << "tau/Tc = " << x;
  }
  // Limits, with relative errors of the stated orders (x and 1/x, times a factor below 2).
  const double x_small = 1e-3, x_large = 1e3;
  const double rw = 2.0 * sigma * sigma / tc * (x_small * tc) / 3.0;
  EXPECT_NEAR(ExtraTermsAllanVariance(gm, x_small * tc), rw, 2 * x_small * rw);
  const double white = 2.0 * sigma * sigma * tc / (x_large * tc);
  EXPECT_NEAR(ExtraTermsAllanVariance(gm, x_large * tc), white, 2 / x_large * white);
}

TEST(Theory, VirtualAllanVarianceIsTheQuadraticForm) {
  const ArrayNoiseModel base = ReferenceSixGyroModel();
  ArrayNoiseModel model = base;
  std::vector<ExtraNoiseTerms> terms(6);
  terms[1].quantization_rad = 1e-5;
  terms[4].bias_instability_rad_s = 2e-6;
  model.set_extra_terms(terms);
  Eigen::VectorXd c(6);
  c << 0.5, 0.2, -0.1, 0.1, 0.25, 0.05;
  const double T = model.sample_period_s();
  for (double m : {1.0, 16.0, 4096.0}) {
    const double tau = m * T;
    const double base_av = c.dot((model.R_rad2_per_s() / tau + model.Q_rad2_per_s3() * tau / 3.0) * c);
    // The flicker floor with its sampled shape (BiasInstabilityAllanShape, checked below).
    const double extra = c(1) * c(1) * 3e-10 / (tau * tau) +
                         c(4) * c(4) * 2 * std::log(2.0) / 3.14159265358979323846 * 4e-12 * BiasInstabilityAllanShape(m);
    EXPECT_NEAR(TheoreticalVirtualAllanVariance(model, c, m), base_av + extra, 1e-12 * (base_av + extra)) << m;
    TheoryOptions no_extra;
    no_extra.include_extra_terms = false;
    EXPECT_NEAR(TheoreticalVirtualAllanVariance(model, c, m, no_extra), base_av, 1e-12 * base_av) << m;
    TheoryOptions point;
    point.include_extra_terms = false;
    point.point_sampled_random_walk = true;
    const double pt = base_av + c.dot(model.Q_rad2_per_s3() * c) * T * T / (6.0 * tau);
    EXPECT_NEAR(TheoreticalVirtualAllanVariance(model, c, m, point), pt, 1e-12 * pt) << m;
    // A unit vector picks one gyro's diagonal of TheoreticalAllanCovariance.
    const Eigen::MatrixXd ac = TheoreticalAllanCovariance(model, m);
    EXPECT_NEAR(TheoreticalVirtualAllanVariance(model, Eigen::VectorXd::Unit(6, 1), m), ac(1, 1), 1e-14 * ac(1, 1));
  }
}

// One gyro with only an extra term (R = Q = 0): the simulator's output is that term alone.
Eigen::VectorXd SimulateTermOnly(const ExtraNoiseTerms& t, double T, Eigen::Index n, std::uint64_t seed) {
  auto model = ArrayNoiseModel::Create(T, Eigen::MatrixXd::Zero(1, 1), Eigen::MatrixXd::Zero(1, 1));
  EXPECT_TRUE(model.ok()) << model.status().ToString();
  SimulatorOptions so;
  so.seed = seed;
  so.extra_terms = {t};
  auto sim = ArraySimulator::Create(*model, so);
  EXPECT_TRUE(sim.ok()) << sim.status().ToString();
  Eigen::MatrixXd y(1, n);
  sim->Generate(y);
  return y.row(0).transpose();
}

double AutoCorrelation(const Eigen::VectorXd& x, Eigen::Index lag) {
  const Eigen::Index n = x.size();
  return x.head(n - lag).dot(x.tail(n - lag)) / x.squaredNorm();
}

TEST(SimulatorExtraTerms, QuantizationIsADifferencedWhiteAngle) {
  const double q = 3e-6, T = 0.01;
  const Eigen::Index n = Eigen::Index{1} << 18;
  ExtraNoiseTerms t;
  t.quantization_rad = q;
  const Eigen::VectorXd y = SimulateTermOnly(t, T, n, 21);
  const Eigen::VectorXd a = y * T;   // angle increments
  const double nd = static_cast<double>(n);
  const double var = a.squaredNorm() / nd;   // mean 0 by construction
  EXPECT_NEAR(var, 2 * q * q, 4 * std::sqrt(3.0 / nd) * 2 * q * q);
  EXPECT_NEAR(AutoCorrelation(a, 1), -0.5, 4 * std::sqrt(0.5 / nd));
  EXPECT_NEAR(AutoCorrelation(a, 2), 0.0, 4 * std::sqrt(1.5 / nd));   // Bartlett: (1 + 2 rho_1^2)/n
  // Telescoping: the angle over windows of w samples has variance 2 q^2 for any w (white rate noise
  // would grow like w). Consecutive windows share an endpoint: again an MA(1) with rho_1 = -1/2.
  for (Eigen::Index w : {16, 1024}) {
    const Eigen::Index k = n / w;
    double s2 = 0;
    for (Eigen::Index j = 0; j < k; ++j) s2 += std::pow(a.segment(j * w, w).sum(), 2);
    s2 /= static_cast<double>(k);
    EXPECT_NEAR(s2, 2 * q * q, 4 * std::sqrt(3.0 / static_cast<double>(k)) * 2 * q * q) << "window " << w;
  }
}

TEST(SimulatorExtraTerms, GaussMarkovIsAStationaryAr1) {
  const double sigma = 2e-4, T = 0.1, tc = 2.0;   // phi = e^{-0.05}
  const Eigen::Index n = Eigen::Index{1} << 18;
  ExtraNoiseTerms t;
  t.gauss_markov_sigma_rad_s = sigma;
  t.gauss_markov_tau_s = tc;
  const double phi = std::exp(-T / tc);
  const double nd = static_cast<double>(n);
  const double r = (1 + phi * phi) / (1 - phi * phi);
  const Eigen::VectorXd x = SimulateTermOnly(t, T, n, 22);
  EXPECT_NEAR(x.squaredNorm() / nd, sigma * sigma, 4 * std::sqrt(2.0 / nd * r) * sigma * sigma);
  for (Eigen::Index l : {1, 5, 20, 60}) {
    const double p2l = std::pow(phi, 2.0 * static_cast<double>(l));
    const double se = std::sqrt((r * (1 - p2l) - 2.0 * static_cast<double>(l) * p2l) / nd);
    EXPECT_NEAR(AutoCorrelation(x, l), std::pow(phi, static_cast<double>(l)), 4 * se) << "lag " << l;
  }
  // Invalid: a sigma without a correlation time.
  auto model = ArrayNoiseModel::Create(T, Eigen::MatrixXd::Zero(1, 1), Eigen::MatrixXd::Zero(1, 1));
  ASSERT_TRUE(model.ok());
  SimulatorOptions so;
  ExtraNoiseTerms bad;
  bad.gauss_markov_sigma_rad_s = 1.0;
  so.extra_terms = {bad};
  EXPECT_EQ(ArraySimulator::Create(*model, so).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace

namespace {

// Allan variance of a unit-variance AR(1) (lag autocovariance phi^|k|) at cluster size m, by sums.
double Ar1AllanVarianceBySums(int m, double tc) {
  const double phi = std::exp(-1.0 / tc);
  double var_sum = 0.0, cov_adjacent = 0.0;
  for (int k = -(m - 1); k <= m - 1; ++k) var_sum += (m - std::abs(k)) * std::pow(phi, std::abs(k));
  for (int k = 1; k <= 2 * m - 1; ++k) cov_adjacent += (m - std::abs(k - m)) * std::pow(phi, k);
  return (var_sum - cov_adjacent) / (static_cast<double>(m) * m);
}

}  // namespace

TEST(Theory, SampledGaussMarkovAllanShapeIsTheAllanVarianceOfItsSamples) {
  for (double tc : {1.0, 4.0, 16.0, 100.0}) {
    for (int m : {1, 2, 3, 7, 64, 200}) {
      const double want = Ar1AllanVarianceBySums(m, tc);
      EXPECT_NEAR(SampledGaussMarkovAllanShape(m, tc), want, 1e-12 * want) << "m " << m << " tc " << tc;
    }
  }
  // Slow relaxations (m (1 - phi) < 1e-3): the random-walk branch.
  for (int m : {1, 5, 20}) {
    const double want = Ar1AllanVarianceBySums(m, 1e5);
    EXPECT_NEAR(SampledGaussMarkovAllanShape(m, 1e5), want, 1e-3 * want) << m;
  }
  // Sampled vs averaged: the same for Tc >> m (x = m / Tc small, both tend to 2 x / 3 ... for m >> 1).
  EXPECT_NEAR(SampledGaussMarkovAllanShape(4096.0, 64.0), GaussMarkovAllanShape(64.0), 0.02 * GaussMarkovAllanShape(64.0));
}

TEST(Theory, BiasInstabilityShapeIsItsBankOfRelaxations) {
  const double v = FlickerRelaxationVariance();
  for (int m : {1, 2, 4, 8}) {
    double want = 0.0;
    for (int j = 0; j < 12; ++j) want += v * Ar1AllanVarianceBySums(m, std::pow(4.0, j));
    // Relaxations 12..39 add below 4^-12 m of the floor.
    EXPECT_NEAR(BiasInstabilityAllanShape(m), want, 1e-6) << m;
  }
  EXPECT_NEAR(BiasInstabilityAllanShape(4096.0), 1.0, 2e-3);
  EXPECT_LT(BiasInstabilityAllanShape(2.0), 0.95);  // the roll-off the flat floor misses
  EXPECT_NEAR(BiasInstabilityDifferenceAutocovariance(0), 2.0 * BiasInstabilityAllanShape(1.0), 1e-12);
  // The sampled extra-terms Allan variance carries the shape; the continuous-time one the floor.
  ExtraNoiseTerms b;
  b.bias_instability_rad_s = 1e-3;
  const double floor = 2 * std::log(2.0) / 3.14159265358979323846 * 1e-6;
  EXPECT_NEAR(ExtraTermsAllanVariance(b, 0.02, 0.01), floor * BiasInstabilityAllanShape(2.0), 1e-12 * floor);
  EXPECT_NEAR(ExtraTermsAllanVariance(b, 0.02), floor, 1e-12 * floor);
}

TEST(Theory, TermsDifferenceAutocovarianceIsTheSecondDifferenceOfTheRateAutocovariance) {
  const double T = 0.01;
  ExtraNoiseTerms gm;
  gm.gauss_markov_sigma_rad_s = 2e-3;
  gm.gauss_markov_tau_s = 0.05;
  const double phi = std::exp(-T / gm.gauss_markov_tau_s), s2 = 4e-6;
  auto gam = [&](int l) { return s2 * std::pow(phi, std::abs(l)); };
  for (int l = 0; l <= 6; ++l) {
    const double want = 2 * gam(l) - gam(l - 1) - gam(l + 1);
    EXPECT_NEAR(TermsDifferenceAutocovariance(gm, l, T), want, 1e-12 * s2) << l;
  }
  ExtraNoiseTerms q;
  q.quantization_rad = 3e-6;
  const double q2 = 9e-12 / (T * T);
  auto gq = [&](int l) { return std::abs(l) == 0 ? 2 * q2 : std::abs(l) == 1 ? -q2 : 0.0; };
  for (int l = 0; l <= 4; ++l) {
    EXPECT_NEAR(TermsDifferenceAutocovariance(q, l, T), 2 * gq(l) - gq(l - 1) - gq(l + 1), 1e-12 * q2) << l;
  }
  ExtraNoiseTerms ramp;
  ramp.rate_ramp_rad_s2 = 1e-4;
  EXPECT_EQ(TermsDifferenceAutocovariance(ramp, 0, T), 0.0);
}

TEST(Simulator, FlickerFollowsTheSampledBiasInstabilityShape) {
  ExtraNoiseTerms b;
  b.bias_instability_rad_s = 1.0;
  const double floor = 2 * std::log(2.0) / 3.14159265358979323846;
  const int records = 8;
  const Eigen::Index n = 1 << 16;
  const int ms[3] = {1, 2, 4};
  Eigen::MatrixXd av(records, 3), gd(records, 2);
  for (int r = 0; r < records; ++r) {
    const Eigen::VectorXd y = SimulateTermOnly(b, 1.0, n, 700 + static_cast<std::uint64_t>(r));
    for (int a = 0; a < 3; ++a) {
      const int m = ms[a];
      // Overlapping Allan variance from cumulative sums.
      Eigen::VectorXd c(n + 1);
      c(0) = 0.0;
      for (Eigen::Index k = 0; k < n; ++k) c(k + 1) = c(k) + y(k);
      double acc = 0.0;
      const Eigen::Index terms = n - 2 * m + 1;
      for (Eigen::Index k = 0; k < terms; ++k) {
        const double d = (c(k + 2 * m) - 2 * c(k + m) + c(k)) / m;
        acc += d * d;
      }
      av(r, a) = acc / (2.0 * terms);
    }
    const Eigen::VectorXd d = y.tail(n - 1) - y.head(n - 1);
    const double mean = d.mean();
    for (int l = 1; l <= 2; ++l) {
      gd(r, l - 1) = (d.head(n - 1 - l).array() - mean).matrix().dot((d.tail(n - 1 - l).array() - mean).matrix()) /
                     static_cast<double>(n - 1);
    }
  }
  auto mean_se = [&](const Eigen::MatrixXd& x, int col, double* se) {
    const double mu = x.col(col).mean();
    *se = std::sqrt((x.col(col).array() - mu).square().sum() / (records - 1) / records);
    return mu;
  };
  for (int a = 0; a < 3; ++a) {
    double se = 0.0;
    const double mu = mean_se(av, a, &se);
    EXPECT_NEAR(mu, floor * BiasInstabilityAllanShape(ms[a]), 4 * se) << "m = " << ms[a];
    if (a == 0) {
      EXPECT_GT(std::fabs(mu - floor), 8 * se) << "the flat floor would pass: the test cannot fail";
    }
  }
  for (int l = 1; l <= 2; ++l) {
    double se = 0.0;
    const double mu = mean_se(gd, l - 1, &se);
    EXPECT_NEAR(mu, floor * BiasInstabilityDifferenceAutocovariance(l), 4 * se) << "lag " << l;
  }
}

}  // namespace vgyro
