// The exact predicted Allan curve of the steady-state Kalman virtual gyro (kalman_allan.h) against the
// measured overlapping Allan variance of simulated Kalman outputs, and the old prediction (the ideal blend
// sqrt(R_out/tau + Q_out tau/3) of the filter's ARW and RRW) shown to fail the same test near the minimum.
#include "vgyro/filters/kalman_allan.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/models/simulator.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

std::vector<int> AllGyros(int g) {
  std::vector<int> v(static_cast<size_t>(g));
  for (int i = 0; i < g; ++i) v[static_cast<size_t>(i)] = i;
  return v;
}

TEST(KalmanAllanTest, LimitsAndValidation) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double q_w = DefaultKalmanQw(model);
  auto ss = SolveKalmanSteadyState(model, q_w, AllGyros(6));
  ASSERT_TRUE(ss.ok());
  // Long tau: the output drifts like gamma'Q gamma (-> OLC's drift) with OLC's white level c'Rc.
  const std::int64_t m_long = std::int64_t{1} << 21;
  KalmanAllanOptions point;
  point.sampling = RandomWalkSampling::kPoint;
  auto av = KalmanPredictedAllanVariance(model, q_w, AllGyros(6), {1, m_long}, point);
  ASSERT_TRUE(av.ok()) << av.status().ToString();
  const Eigen::VectorXd c = ss->dc_weights / ss->dc_weights.sum();
  const double tau = static_cast<double>(m_long);  // T = 1 s
  const double expect_long = c.dot(model.R_rad2_per_s() * c) / tau + ss->static_drift_psd_rad2_per_s3 * tau / 3.0 +
                             ss->static_drift_psd_rad2_per_s3 / (6.0 * tau);  // point-sampled RW term
  EXPECT_NEAR((*av)[1], expect_long, 2e-3 * expect_long);
  // m = 1: the one-sample Allan variance of an R^-1-weighted output is about its Nyquist-level white noise.
  EXPECT_NEAR((*av)[0], ss->noise.arw_psd_rad2_per_s, 0.05 * ss->noise.arw_psd_rad2_per_s);
  EXPECT_EQ(KalmanPredictedAllanVariance(model, q_w, AllGyros(6), {0}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(KalmanPredictedAllanVariance(model, -1.0, AllGyros(6), {1}).status().code(), StatusCode::kInvalidArgument);
  // The rate's own random walk adds (1 - 1'gamma)^2 q_w tau/3 at long tau (tiny at the default q_w; visible
  // at a small one).
  const double q_small = q_w * 1e-8;
  KalmanAllanOptions with_rate = point;
  with_rate.true_rate_q_w_rad2_per_s3 = q_small;
  auto a0 = KalmanPredictedAllanVariance(model, q_small, AllGyros(6), {m_long}, point);
  auto a1 = KalmanPredictedAllanVariance(model, q_small, AllGyros(6), {m_long}, with_rate);
  auto ss_small = SolveKalmanSteadyState(model, q_small, AllGyros(6));
  ASSERT_TRUE(a0.ok() && a1.ok() && ss_small.ok());
  const double lost = 1.0 - ss_small->dc_weights.sum();
  EXPECT_NEAR((*a1)[0] - (*a0)[0], lost * lost * q_small * tau / 3.0, 2e-2 * lost * lost * q_small * tau / 3.0);
}

// The general state-space evaluation reproduces the modal one (no extra terms, no Gauss-Markov states):
// two routes to the same finite sums, so agreement to rounding (1e-8 relative at scales where the
// white part cancels over 2m lags).
TEST(KalmanAllanTest, StateSpaceEvaluationEqualsModal) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double q_w = DefaultKalmanQw(model);
  const std::vector<std::int64_t> m = {1, 2, 3, 8, 100, 1024, 16384};
  for (RandomWalkSampling sampling : {RandomWalkSampling::kIntervalAverage, RandomWalkSampling::kPoint}) {
    for (double q_true : {0.0, q_w * 1e-8}) {
      KalmanAllanOptions a;
      a.sampling = sampling;
      a.true_rate_q_w_rad2_per_s3 = q_true;
      KalmanAllanOptions b = a;
      b.state_space = true;
      const double qf = q_true > 0 ? q_true : q_w;
      auto modal = KalmanPredictedAllanVariance(model, qf, AllGyros(6), m, a);
      auto general = KalmanPredictedAllanVariance(model, qf, AllGyros(6), m, b);
      ASSERT_TRUE(modal.ok() && general.ok()) << general.status().ToString();
      double worst = 0.0;
      for (size_t k = 0; k < m.size(); ++k) {
        EXPECT_NEAR((*general)[k], (*modal)[k], 1e-8 * (*modal)[k]) << "m = " << m[k] << " q " << q_true;
        worst = std::max(worst, std::abs((*general)[k] / (*modal)[k] - 1.0));
      }
      std::printf("sampling %d, true-rate q %.3g: max relative difference %.2e\n", static_cast<int>(sampling), q_true,
                  worst);
    }
  }
  // A subset, and the extra terms of a model without them: nothing changes.
  auto modal = KalmanPredictedAllanVariance(model, q_w, {0, 2, 5}, m);
  KalmanAllanOptions b;
  b.state_space = true;
  auto general = KalmanPredictedAllanVariance(model, q_w, {0, 2, 5}, m, b);
  ASSERT_TRUE(modal.ok() && general.ok());
  for (size_t k = 0; k < m.size(); ++k) EXPECT_NEAR((*general)[k], (*modal)[k], 1e-8 * (*modal)[k]);
}

// The extra terms' inputs: a one-gyro array with a huge q_w (gain 1 - 1e-10: the output is the gyro's
// own samples) must reproduce the theory's Allan variance of that gyro (models/theory.h) with
// quantization, bias instability, a Gauss-Markov term and a rate ramp. The flicker bank here is the
// simulator's 12 relaxations, the theory's 40: they agree within 1.5e-3 below m = 4^8 (theory.h).
TEST(KalmanAllanTest, ExtraTermsInputsMatchTheoryInPassThroughLimit) {
  Eigen::MatrixXd R(1, 1), Q(1, 1);
  R << 4e-6;
  Q << 1e-10;
  auto base = ArrayNoiseModel::Create(0.01, R, Q);
  ASSERT_TRUE(base.ok());
  std::vector<ExtraNoiseTerms> t(1);
  t[0].quantization_rad = 2e-5;
  t[0].bias_instability_rad_s = 3e-4;
  t[0].gauss_markov_sigma_rad_s = 1e-3;
  t[0].gauss_markov_tau_s = 0.4;
  t[0].rate_ramp_rad_s2 = 1e-6;
  for (int term = 0; term < 5; ++term) {
    ArrayNoiseModel model = *base;
    std::vector<ExtraNoiseTerms> one(1);
    if (term == 0) one[0].quantization_rad = t[0].quantization_rad;
    if (term == 1) one[0].bias_instability_rad_s = t[0].bias_instability_rad_s;
    if (term == 2) {
      one[0].gauss_markov_sigma_rad_s = t[0].gauss_markov_sigma_rad_s;
      one[0].gauss_markov_tau_s = t[0].gauss_markov_tau_s;
    }
    if (term == 3) one[0].rate_ramp_rad_s2 = t[0].rate_ramp_rad_s2;
    if (term == 4) one = t;
    model.set_extra_terms(one);
    const double q_w = 1e10 * R(0, 0) / (0.01 * 0.01);
    KalmanAllanOptions ao;
    ao.gauss_markov = KalmanGaussMarkov::kOff;   // the plain filter: output = samples in this limit
    const std::vector<std::int64_t> m = {1, 3, 16, 100, 1000, 8000};
    auto av = KalmanPredictedAllanVariance(model, q_w, {0}, m, ao);
    ASSERT_TRUE(av.ok()) << av.status().ToString();
    for (size_t k = 0; k < m.size(); ++k) {
      const double theory = TheoreticalAllanCovariance(model, static_cast<double>(m[k]))(0, 0);
      EXPECT_NEAR((*av)[k], theory, 2e-3 * theory) << "term " << term << " m = " << m[k];
    }
  }
}

// Monte Carlo. n_rec independent records (seeds 500..), each N samples of the reference array
// (interval-averaged random walk, the simulator's default) fused by the steady-state Kalman filter, its
// warm-up and 4 slowest time constants discarded; the overlapping Allan variance at octave scales
// m = 1 .. N/16.
// Tolerance: per scale the records give n_rec independent estimates A_r of E[AV(m)] (different seeds);
// their mean has standard error s/sqrt(n_rec), s the sample standard deviation, and
// t = (mean - predicted) / (s / sqrt(n_rec)) is Student-t with n_rec - 1 dof when the prediction is right
// (the estimates are sums of many squared Gaussian Allan differences, N/m >= 16 of them, close enough
// to normal for the t test; the heavier right tail at the largest scales is covered by the margin).
// K = 15 scales are tested, Bonferroni at an overall 1e-3: per scale two-sided 6.7e-5, t_{23} quantile
// 1 - 3.3e-5 = 4.86, rounded up to 5.0. The predicted curve must be within 5.0 standard errors at every scale, and the old
// blend must be more than 5.0 standard errors off at the scale nearest its minimum, so that this
// test fails if the exact curve were replaced by the blend.
TEST(KalmanAllanTest, MatchesSimulatedKalmanOutput) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double q_w = DefaultKalmanQw(model);
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_steady_state = true;
  const int n_rec = 24;
  const std::int64_t N = std::int64_t{1} << 18;
  std::vector<std::int64_t> m;
  for (std::int64_t mm = 1; mm <= N / 16; mm *= 2) m.push_back(mm);
  const size_t K = m.size();
  ASSERT_EQ(K, 15u);
  auto ss = SolveKalmanSteadyState(model, q_w, AllGyros(6));
  ASSERT_TRUE(ss.ok());
  const std::int64_t skip = ss->convergence_epochs + static_cast<std::int64_t>(4.0 * ss->slowest_time_constant_s);
  std::vector<double> sum(K, 0.0), sum2(K, 0.0);
  Eigen::MatrixXd y(6, skip + N);
  for (int r = 0; r < n_rec; ++r) {
    SimulatorOptions so;
    so.seed = 500 + static_cast<std::uint64_t>(r);
    auto sim = ArraySimulator::Create(model, so);
    ASSERT_TRUE(sim.ok());
    sim->Generate(y);
    auto f = MakeFuser(opt, model);
    ASSERT_TRUE(f.ok());
    FuseBatch out;
    ASSERT_TRUE((*f)->UpdateBatch(0.0, y, &out).ok());
    const Eigen::MatrixXd row = out.rate_rad_s.tail(N).transpose();
    auto set = ComputeAllanCovariance(row, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, m, false);
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    for (size_t k = 0; k < K; ++k) {
      const double a = set->ac[k](0, 0);
      sum[k] += a;
      sum2[k] += a * a;
    }
  }
  auto pred = KalmanPredictedAllanVariance(model, q_w, AllGyros(6), m);
  ASSERT_TRUE(pred.ok());
  const double R_b = ss->noise.arw_psd_rad2_per_s, Q_b = ss->noise.rrw_psd_rad2_per_s3;
  const double tau_min = std::sqrt(3.0 * R_b / Q_b);
  size_t k_min = 0;
  for (size_t k = 0; k < K; ++k) {
    if (std::abs(std::log(static_cast<double>(m[k]) / tau_min)) < std::abs(std::log(static_cast<double>(m[k_min]) / tau_min))) k_min = k;
  }
  const double kT = 5.0;
  for (size_t k = 0; k < K; ++k) {
    const double mean = sum[k] / n_rec;
    const double var = (sum2[k] - n_rec * mean * mean) / (n_rec - 1);
    const double se = std::sqrt(std::max(var, 0.0) / n_rec);
    const double tau = static_cast<double>(m[k]);
    const double blend = R_b / tau + Q_b * tau / 3.0;
    std::printf("m %7lld  measured %.4e +- %.2e  exact %.4e (t %+.2f)  blend %.4e (t %+.2f)\n",
                static_cast<long long>(m[k]), mean, se, (*pred)[k], (mean - (*pred)[k]) / se, blend,
                (mean - blend) / se);
    EXPECT_LT(std::abs(mean - (*pred)[k]), kT * se) << "m = " << m[k];
    if (k == k_min) {
      EXPECT_GT(std::abs(mean - blend), kT * se) << "the blend passes at its minimum m = " << m[k];
    }
  }
}

}  // namespace
}  // namespace vgyro

namespace vgyro {
namespace {

// The reference array with strong first-order Gauss-Markov terms on gyros 1 (tc = 50 s) and 4 (tc = 200 s):
// sigma^2 = 10 (R_ii / tc + Q_ii tc / 3), so each term dominates its gyro's Allan variance near tc.
ArrayNoiseModel GaussMarkovReferenceModel() {
  ArrayNoiseModel model = ReferenceSixGyroModel();
  std::vector<ExtraNoiseTerms> t(6);
  for (int i : {1, 4}) {
    const double tc = i == 1 ? 50.0 : 200.0;
    const double av = model.R_rad2_per_s()(i, i) / tc + model.Q_rad2_per_s3()(i, i) * tc / 3.0;
    t[static_cast<size_t>(i)].gauss_markov_sigma_rad_s = std::sqrt(10.0 * av);
    t[static_cast<size_t>(i)].gauss_markov_tau_s = tc;
  }
  model.set_extra_terms(t);
  return model;
}

struct MeanSe {
  double mean = 0.0, se = 0.0;
};
MeanSe Summarize(const std::vector<double>& x) {
  const double n = static_cast<double>(x.size());
  double s = 0.0, s2 = 0.0;
  for (double v : x) s += v;
  const double mean = s / n;
  for (double v : x) s2 += (v - mean) * (v - mean);
  return {mean, std::sqrt(s2 / (n - 1) / n)};
}

// Monte Carlo as MatchesSimulatedKalmanOutput, on the array with Gauss-Markov terms: the steady-state
// filter with Gauss-Markov states and the plain one (kOff) fuse the same 24 records (seeds 700..); the
// predicted curves include the model's Gauss-Markov terms (exact through each filter's transfer
// function). Same tolerance: 15 scales, t_23 Bonferroni at 1e-3 overall -> 5.0 standard errors, for each
// filter. The prediction without the extra terms must miss the measured curve of the Gauss-Markov
// filter by more than 5.0 standard errors at some scale (so the test sees the terms).
// Then the output error (static record: the output is the error; the true rate is 0) near tc: the
// paired per-record difference of the two filters' Allan variance at m = 32, 64 (gyro 1's tc = 50 s) and
// 256 (gyro 4's tc = 200 s): the Gauss-Markov filter must be lower by more than 5.0 standard errors
// (one-sided, 3 scales).
TEST(KalmanAllanTest, GaussMarkovStatesMatchPredictionAndBeatPlainFilter) {
  const ArrayNoiseModel model = GaussMarkovReferenceModel();
  const double q_w = DefaultKalmanQw(model);
  const int n_rec = 24;
  const std::int64_t N = std::int64_t{1} << 18;
  std::vector<std::int64_t> m;
  for (std::int64_t mm = 1; mm <= N / 16; mm *= 2) m.push_back(mm);
  const size_t K = m.size();
  ASSERT_EQ(K, 15u);
  const KalmanGaussMarkov modes[2] = {KalmanGaussMarkov::kStates, KalmanGaussMarkov::kOff};
  std::int64_t skip = 0;
  for (KalmanGaussMarkov gm : modes) {
    auto ss = SolveKalmanSteadyState(model, q_w, AllGyros(6), gm);
    ASSERT_TRUE(ss.ok()) << ss.status().ToString();
    skip = std::max(skip, ss->convergence_epochs + static_cast<std::int64_t>(4.0 * ss->slowest_time_constant_s));
  }
  std::vector<std::vector<double>> av[2];
  av[0].assign(K, {});
  av[1].assign(K, {});
  Eigen::MatrixXd y(6, skip + N);
  for (int r = 0; r < n_rec; ++r) {
    SimulatorOptions so;
    so.seed = 700 + static_cast<std::uint64_t>(r);
    auto sim = ArraySimulator::Create(model, so);
    ASSERT_TRUE(sim.ok());
    sim->Generate(y);
    for (int f = 0; f < 2; ++f) {
      FuserOptions opt;
      opt.kind = FuserKind::kKalman;
      opt.kalman_steady_state = true;
      opt.kalman_gauss_markov = modes[f];
      auto fu = MakeFuser(opt, model);
      ASSERT_TRUE(fu.ok());
      FuseBatch out;
      ASSERT_TRUE((*fu)->UpdateBatch(0.0, y, &out).ok());
      const Eigen::MatrixXd row = out.rate_rad_s.tail(N).transpose();
      auto set = ComputeAllanCovariance(row, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, m, false);
      ASSERT_TRUE(set.ok()) << set.status().ToString();
      for (size_t k = 0; k < K; ++k) av[f][k].push_back(set->ac[k](0, 0));
    }
  }
  const double kT = 5.0;
  for (int f = 0; f < 2; ++f) {
    KalmanAllanOptions ao;
    ao.gauss_markov = modes[f];
    auto pred = KalmanPredictedAllanVariance(model, q_w, AllGyros(6), m, ao);
    ASSERT_TRUE(pred.ok()) << pred.status().ToString();
    ao.include_extra_terms = false;
    auto bare = KalmanPredictedAllanVariance(model, q_w, AllGyros(6), m, ao);
    ASSERT_TRUE(bare.ok());
    double worst_bare = 0.0;
    std::printf("%s filter\n", f == 0 ? "Gauss-Markov-state" : "plain");
    for (size_t k = 0; k < K; ++k) {
      const MeanSe ms = Summarize(av[f][k]);
      std::printf("m %6lld  measured %.4e +- %.2e  predicted %.4e (t %+.2f)  without extra terms %.4e (t %+.2f)\n",
                  static_cast<long long>(m[k]), ms.mean, ms.se, (*pred)[k], (ms.mean - (*pred)[k]) / ms.se,
                  (*bare)[k], (ms.mean - (*bare)[k]) / ms.se);
      EXPECT_LT(std::abs(ms.mean - (*pred)[k]), kT * ms.se) << (f == 0 ? "gm" : "plain") << " m = " << m[k];
      worst_bare = std::max(worst_bare, std::abs(ms.mean - (*bare)[k]) / ms.se);
    }
    if (f == 0) {
      EXPECT_GT(worst_bare, kT) << "the prediction without the Gauss-Markov terms passes too";
    }
  }
  for (std::int64_t mm : {32, 64, 256}) {
    const size_t k = static_cast<size_t>(std::log2(static_cast<double>(mm)));
    ASSERT_EQ(m[k], mm);
    std::vector<double> diff(static_cast<size_t>(n_rec));
    for (int r = 0; r < n_rec; ++r) diff[static_cast<size_t>(r)] = av[1][k][static_cast<size_t>(r)] - av[0][k][static_cast<size_t>(r)];
    const MeanSe d = Summarize(diff);
    const MeanSe gm = Summarize(av[0][k]), plain = Summarize(av[1][k]);
    std::printf("tau %4lld s: ADEV Gauss-Markov filter %.4e, plain %.4e (ratio %.3f); paired AV difference %.3e +- %.2e (t %.1f)\n",
                static_cast<long long>(mm), std::sqrt(gm.mean), std::sqrt(plain.mean), std::sqrt(gm.mean / plain.mean), d.mean,
                d.se, d.mean / d.se);
    EXPECT_GT(d.mean, kT * d.se) << "tau = " << mm;
  }
}

}  // namespace
}  // namespace vgyro
