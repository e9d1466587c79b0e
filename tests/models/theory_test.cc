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
    const double extra = c(1) * c(1) * 3e-10 / (tau * tau) + c(4) * c(4) * 2 * std::log(2.0) / 3.14159265358979323846 * 4e-12;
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
}  // namespace vgyro
