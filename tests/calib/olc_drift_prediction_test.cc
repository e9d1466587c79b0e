// The drift the fitted OLC weights will have (PredictOlcDrift, docs/calibration.md §10): the second-order
// expansion against exact sampling of Gaussian errors of Q, and the calibration of the prediction's standard
// error on joint fits of the 8-gyro factor array (fixed seeds; tolerances from the SE of the mean z^2).
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "factor_allan_set.h"
#include "factor_array.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// Mean and SE of the mean of v.
void MeanSe(const std::vector<double>& v, double* mean, double* se) {
  double m = 0.0, ss = 0.0;
  for (double x : v) m += x / static_cast<double>(v.size());
  for (double x : v) ss += (x - m) * (x - m);
  *mean = m;
  *se = std::sqrt(ss / static_cast<double>(v.size() - 1) / static_cast<double>(v.size()));
}

// Exact sampling: Q_hat = Q + dQ with vech(dQ) ~ N(0, S) (S small, so the expansion holds), the drift
// 1/(1'Q_hat^-1 1) and the drift c_hat' Q c_hat of Q_hat's weights, computed exactly. The expansion says
// E[in-sample] = d - tr(MC), E[realized] = d + tr(MC), and sd(predicted - realized) = predicted_stderr
// (PredictOlcDrift at the truth: its inputs are fixed, the comparison is of the formulas). 20000 draws;
// each check within 4 Monte-Carlo SEs.
TEST(OlcDriftPrediction, SecondOrderExpansionMatchesExactSampling) {
  const int g = 5;
  Eigen::MatrixXd a(g, g);
  a << 1.0, 0.3, 0.0, 0.2, 0.1,  //
      0.0, 1.2, 0.4, 0.0, 0.2,   //
      0.1, 0.0, 0.9, 0.3, 0.0,   //
      0.0, 0.2, 0.0, 1.1, 0.5,   //
      0.3, 0.0, 0.1, 0.0, 0.8;
  const Eigen::MatrixXd q = a * a.transpose();
  const int p = g * (g + 1) / 2;
  // vech covariance: independent entries with sd 0.02 sqrt(Q_ii Q_jj), plus a common mode in the diagonal.
  Eigen::MatrixXd s = Eigen::MatrixXd::Zero(p, p);
  for (int j = 0; j < g; ++j) {
    for (int i = j; i < g; ++i) {
      const int v = VechIndex(i, j, g);
      s(v, v) = std::pow(0.02, 2) * q(i, i) * q(j, j);
    }
  }
  for (int i = 0; i < g; ++i) {
    for (int k = 0; k < g; ++k) s(VechIndex(i, i, g), VechIndex(k, k, g)) += 0.5 * 0.0004 * q(i, i) * q(k, k);
  }
  auto pred = PredictOlcDrift(q, s);
  ASSERT_TRUE(pred.ok()) << pred.status().message();
  auto eff = PredictedDriftEfficiency(q, s);
  ASSERT_TRUE(eff.ok());
  const double d = 1.0 / q.ldlt().solve(Eigen::VectorXd::Ones(g)).sum();
  EXPECT_NEAR(pred->in_sample, d, 1e-12 * d);
  // tr(MC) = d E[x], eff = 1/(1+x) (PredictedDriftEfficiency = E[1/(1+x)]): from 1 - x <= 1/(1+x) <= 1 - x + x^2
  // and E[x^2] = (sum l)^2 + 2 sum l^2 <= 3 E[x]^2 (x = sum l_k z_k^2, l_k >= 0),
  // 0 <= tr(MC) - d (1 - E[eff]) <= 3 tr(MC)^2 / d (rounding of the integral: 1e-9 d).
  EXPECT_GE(pred->excess - d * (1.0 - *eff), -1e-9 * d);
  EXPECT_LE(pred->excess - d * (1.0 - *eff), 3.0 * pred->excess * pred->excess / d + 1e-9 * d);
  ASSERT_GT(pred->excess, 0.0);

  const Eigen::MatrixXd ls = s.llt().matrixL();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n01;
  std::vector<double> in_minus_d, real_minus_d, err;
  for (int k = 0; k < 20000; ++k) {
    Eigen::VectorXd u(p);
    for (int i = 0; i < p; ++i) u(i) = n01(rng);
    const Eigen::VectorXd e = ls * u;
    Eigen::MatrixXd dq(g, g);
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) dq(i, j) = dq(j, i) = e(VechIndex(i, j, g));
    }
    const Eigen::MatrixXd qh = q + dq;
    auto c = OlcWeights(qh);
    ASSERT_TRUE(c.ok());
    const double in_sample = c->dot(qh * *c), realized = c->dot(q * *c);
    in_minus_d.push_back(in_sample - d);
    real_minus_d.push_back(realized - d);
    err.push_back(in_sample + 2.0 * pred->excess - realized);  // the prediction from Q_hat, at the truth's tr(MC)
  }
  double m, se;
  MeanSe(in_minus_d, &m, &se);
  EXPECT_NEAR(m, -pred->excess, 4.0 * se) << "in-sample bias";
  MeanSe(real_minus_d, &m, &se);
  EXPECT_NEAR(m, pred->excess, 4.0 * se) << "realized excess";
  double m_err, se_err;
  MeanSe(err, &m_err, &se_err);
  EXPECT_NEAR(m_err, 0.0, 4.0 * se_err) << "prediction bias";
  // sd of the error: its estimate from 20000 normal-ish draws has a relative SE of ~1/sqrt(2 * 20000) = 0.5 %.
  const double sd = se_err * std::sqrt(static_cast<double>(err.size()));
  EXPECT_NEAR(sd / pred->predicted_stderr, 1.0, 4.0 * 0.005 * 1.5) << "sd " << sd << " SE " << pred->predicted_stderr;
  // And the in-sample SE (the first-order one reported before) misses the quadratic term.
  EXPECT_LT(pred->in_sample_stderr, pred->predicted_stderr);
}

TEST(OlcDriftPrediction, RefusesAWrongCovarianceShape) {
  const Eigen::MatrixXd q = Eigen::MatrixXd::Identity(3, 3);
  EXPECT_FALSE(PredictOlcDrift(q, Eigen::MatrixXd::Identity(5, 5)).ok());
  Eigen::MatrixXd bad = Eigen::MatrixXd::Identity(6, 6);
  bad(0, 0) = std::nan("");
  EXPECT_FALSE(PredictOlcDrift(q, bad).ok());
}

AllanCovarianceSet FactorSet(int g, std::int64_t n, std::uint64_t seed) { return testing::FactorAllanSet(g, n, seed); }

// Issues 12 and 16: the reported OLC drift says how sure it is. The joint fit (full Q, the default) on the
// 8-gyro factor array, N = 2^18, fixed seeds 301..330: z = (predicted - c_hat' Q c_hat) / SE, c_hat the
// fitted weights. The statistic is the mean z^2 over the seeds; the bounds are 1 -+ 4 SE of that mean, the
// SE from sd(z^2) = 0.41 measured on other seeds (calib_montecarlo --joint-factor-mc factor 8 262144 40,
// seeds 100..139: mean z^2 0.896, se 0.065; docs/calibration.md §11). Measured on these seeds: 1.010; the
// in-sample value with its first-order SE (what was reported before) gives 4.16 here, and this test fails
// with it (checked by making PredictOlcDrift return in_sample and in_sample_stderr).
TEST(OlcDriftPrediction, JointFitPredictionIsCalibratedOnTheFactorArray) {
  const int g = 8;
  const Eigen::MatrixXd q_true = TwoFactorArray(g).Model().Q_per_sample();
  constexpr int kSeeds = 30;
  constexpr double kSdZ2 = 0.41;  // measured sd of z^2 (above); smaller than a normal z's sqrt(2)
  std::vector<double> z2_pred, z2_in;
  for (int s = 0; s < kSeeds; ++s) {
    const AllanCovarianceSet set = FactorSet(g, std::int64_t{1} << 18, 301 + static_cast<std::uint64_t>(s));
    auto fit = FitJoint(set, {});
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ASSERT_GT(fit->olc_drift_predicted_d_stderr, 0.0) << s;
    auto c = OlcWeights(fit->q_d);
    ASSERT_TRUE(c.ok());
    const double truth = c->dot(q_true * *c);
    const double zp = (fit->olc_drift_predicted_d - truth) / fit->olc_drift_predicted_d_stderr;
    const double zi = (fit->olc_drift_d - truth) / fit->olc_drift_d_stderr;
    z2_pred.push_back(zp * zp);
    z2_in.push_back(zi * zi);
  }
  double m_pred, se_pred, m_in, se_in;
  MeanSe(z2_pred, &m_pred, &se_pred);
  MeanSe(z2_in, &m_in, &se_in);
  const double tol = 4.0 * kSdZ2 / std::sqrt(static_cast<double>(kSeeds));
  std::printf("mean z^2 over %d seeds: predicted %.3f (se %.3f), in-sample %.3f (se %.3f); bound 1 +- %.3f\n", kSeeds,
              m_pred, se_pred, m_in, se_in, tol);
  EXPECT_LT(m_pred, 1.0 + tol);
  EXPECT_GT(m_pred, 1.0 - tol);
}

}  // namespace
}  // namespace vgyro
