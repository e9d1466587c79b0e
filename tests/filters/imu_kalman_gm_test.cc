// Gauss-Markov states in the 3-axis Kalman filter (issue 12 item 4; imu_fuser.h): state layout and option,
// the plain filter bit for bit without them, the time-varying gain against the numerical steady state,
// the closed form as a term vanishes, steady-state mode against time-varying (and a subset without a
// Gauss-Markov gyro), the Nyquist weights against the filter's response to an alternating input, the Allan
// prediction with them (a brute-force oracle, its vanishing-term limit, a Monte Carlo of the output's Allan
// covariance for both modes), and a fixed-seed Monte Carlo on a 6-gyro skewed array: the bounded output
// error of the filter with the states beats the kOff filter's and matches its predicted Gamma P_z Gamma'.
//
// Monte Carlo estimator. On static data (w = 0) y = b + c + v, and both filters keep w_hat = Gamma z_hat +
// const once steady (the state moves by Lambda times the z update, Lambda's rate rows Gamma do not depend
// on the Gauss-Markov states), so e_k = w_hat_k - Gamma b_k = Gamma (z_hat_k - z_k) + const: the bounded
// part of the output error, the only part in which the two filters differ. Its covariance about its mean is
// predicted as stationary_covariance for the filter whose model is the data's. The record is simulated
// here (b, c, v known; point-sampled b), cut into nb batches far longer than the filter's slowest time
// constant; the standard error of each statistic is the spread of its batch values / sqrt(nb), and every
// comparison is at 4 standard errors (fixed seed).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <limits>
#include <memory>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "filters/imu_array_util.h"
#include "test_util.h"
#include "vgyro/filters/imu_fuser.h"
#include "vgyro/filters/imu_kalman_allan.h"
#include "vgyro/filters/kalman_fuser.h"

namespace vgyro {
namespace {

using testing::DodecahedronH;
using testing::ImuArrayModel;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// 6 skewed gyros, T = 0.01 s, R_d ~ 1e-2, Q_d ~ 1e-5 (R_d/Q_d ~ 1e3: the filter settles in ~1e3 epochs),
// Gauss-Markov terms on gyros 1, 4 (sigma^2 = R_d, tc = 50 and 20 samples) and, weaker, 5.
ArrayNoiseModel GmModel(double scale = 1.0) {
  ArrayNoiseModel m = ImuArrayModel(6, 1e-4, 1e-3, 21);
  std::vector<ExtraNoiseTerms> t(6);
  const Eigen::MatrixXd Rd = m.R_per_sample();
  t[1].gauss_markov_sigma_rad_s = scale * std::sqrt(Rd(1, 1));
  t[1].gauss_markov_tau_s = 0.5;
  t[4].gauss_markov_sigma_rad_s = scale * std::sqrt(Rd(4, 4));
  t[4].gauss_markov_tau_s = 0.2;
  t[5].gauss_markov_sigma_rad_s = scale * 0.5 * std::sqrt(Rd(5, 5));
  t[5].gauss_markov_tau_s = 1.0;
  m.set_extra_terms(t);
  return m;
}

std::unique_ptr<KalmanImuFuser> MakeKf(const ArrayNoiseModel& model, double q_w, bool steady, KalmanGaussMarkov gm) {
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_q_w_rad2_per_s3 = q_w;
  opt.kalman_steady_state = steady;
  opt.kalman_gauss_markov = gm;
  auto f = KalmanImuFuser::Create(opt, model, DodecahedronH());
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? std::move(*f) : nullptr;
}

TEST(ImuKalmanGaussMarkov, StateLayoutAndDescribe) {
  const ArrayNoiseModel model = GmModel();
  ASSERT_EQ(KalmanGaussMarkovGyros(model, KalmanGaussMarkov::kStates), (std::vector<int>{1, 4, 5}));
  auto kf = MakeKf(model, 1.0, false, KalmanGaussMarkov::kStates);
  ASSERT_NE(kf, nullptr);
  EXPECT_EQ(kf->state().size(), 3 + 6 + 3);
  EXPECT_EQ(kf->full_steady_state().gain.rows(), 3 + 6 + 3);
  EXPECT_NE(kf->Describe().find("Gauss-Markov states for"), std::string::npos) << kf->Describe();
  auto off = MakeKf(model, 1.0, false, KalmanGaussMarkov::kOff);
  ASSERT_NE(off, nullptr);
  EXPECT_EQ(off->state().size(), 3 + 6);
  EXPECT_EQ(off->full_steady_state().gain.rows(), 3 + 6);
  EXPECT_NE(off->Describe().find("Gauss-Markov terms ignored"), std::string::npos) << off->Describe();
}

// kOff on a model with Gauss-Markov terms, and kStates on a model without, are the plain filter exactly
// (time-varying and steady-state, with a missing gyro and a rank-deficient epoch).
TEST(ImuKalmanGaussMarkov, PlainFilterBitForBitWithoutStates) {
  const ArrayNoiseModel gm = GmModel();
  const ArrayNoiseModel plain = ImuArrayModel(6, 1e-4, 1e-3, 21);
  SimulatorOptions so;
  so.seed = 31;
  auto sim = ArraySimulator::Create(gm, so);
  ASSERT_TRUE(sim.ok());
  const Eigen::Index n = 6000;
  Eigen::MatrixXd y(6, n);
  sim->Generate(y);
  y(2, 100) = kNaN;
  y(0, 5000) = kNaN;
  for (int i = 0; i < 4; ++i) y(i, 5001) = kNaN;   // 2 gyros left: rank-deficient
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(n, 0.0, static_cast<double>(n - 1) * 0.01);
  for (bool steady : {false, true}) {
    auto a = MakeKf(gm, 0.0, steady, KalmanGaussMarkov::kOff);
    auto b = MakeKf(plain, 0.0, steady, KalmanGaussMarkov::kStates);
    ImuFuseBatch oa, ob;
    ASSERT_TRUE(a->UpdateBatch(t, y, &oa).ok());
    ASSERT_TRUE(b->UpdateBatch(t, y, &ob).ok());
    double checksum = 0.0;
    for (Eigen::Index k = 0; k < n; ++k) {
      for (int r = 0; r < 3; ++r) {
        const double ra = oa.rate_rad_s(r, k), rb = ob.rate_rad_s(r, k);
        ASSERT_TRUE(ra == rb || (std::isnan(ra) && std::isnan(rb))) << k;
        const double va = oa.variance_rad2_per_s2(r, k), vb = ob.variance_rad2_per_s2(r, k);
        ASSERT_TRUE(va == vb || (std::isnan(va) && std::isnan(vb))) << k;
        if (std::isfinite(ra)) checksum += ra * static_cast<double>(k % 97 + 1);
      }
    }
    EXPECT_EQ(a->using_steady_gain(), steady);
    std::cout.precision(17);
    std::cout << (steady ? "steady" : "time-varying") << " output checksum " << checksum << "\n";
  }
}

// The time-varying filter with Gauss-Markov states (Joseph form) converges to the numerical steady state.
TEST(ImuKalmanGaussMarkov, TimeVaryingGainConvergesToNumericalSteadyState) {
  const ArrayNoiseModel model = GmModel();
  for (double q_w : {0.1, 0.0}) {   // 0: the default q_w (1e4 min R_ii / T^2, the hard case)
    auto kf = MakeKf(model, q_w, false, KalmanGaussMarkov::kStates);
    ASSERT_NE(kf, nullptr);
    const ImuKalmanSteadyState& ss = kf->full_steady_state();
    ASSERT_TRUE(ss.gauss_markov);
    EXPECT_EQ(ss.gm_gyros, (std::vector<int>{1, 4, 5}));
    EXPECT_GT(ss.doubling_iterations, 0);
    ASSERT_EQ(ss.gain.rows(), 12);
    ASSERT_LT(ss.convergence_epochs, 200000);
    const std::int64_t n = std::max<std::int64_t>(5000, 2 * ss.convergence_epochs);
    for (std::int64_t k = 0; k < n; ++k) ASSERT_TRUE(kf->Update(k * 0.01, Eigen::VectorXd::Zero(6)).ok());
    const double scale = ss.gain.cwiseAbs().maxCoeff();
    std::cout << "q_w " << kf->q_w_rad2_per_s3() << ": doubling steps " << ss.doubling_iterations
              << ", convergence epochs " << ss.convergence_epochs << ", max |K_tv - K_ss| / max |K| = "
              << (kf->last_gain() - ss.gain).cwiseAbs().maxCoeff() / scale << "\n";
    EXPECT_EIGEN_NEAR(kf->last_gain(), ss.gain, 0.0, 1e-6 * scale) << "q_w = " << q_w;
    Eigen::MatrixXd Cz = Eigen::MatrixXd::Zero(6, 12);
    Cz.leftCols(3) = DodecahedronH();
    Cz.middleCols(3, 6).setIdentity();
    EXPECT_EIGEN_NEAR(Cz * kf->covariance() * Cz.transpose(), ss.z_covariance, 1e-6, 1e-14);
    // The drift of the output does not depend on the Gauss-Markov states.
    auto plain = MakeKf(model, q_w, false, KalmanGaussMarkov::kOff);
    EXPECT_EIGEN_NEAR(ss.noise.rrw_psd_rad2_per_s3, plain->full_steady_state().noise.rrw_psd_rad2_per_s3, 1e-9, 0.0);
  }
}

// A vanishing Gauss-Markov term: the numerical steady state tends to the closed form of the plain filter.
TEST(ImuKalmanGaussMarkov, VanishingTermGivesClosedForm) {
  const ArrayNoiseModel model = GmModel(1e-7);
  for (double q_w : {0.1, 0.0}) {
    auto gm = MakeKf(model, q_w, false, KalmanGaussMarkov::kStates);
    auto plain = MakeKf(model, q_w, false, KalmanGaussMarkov::kOff);
    const ImuKalmanSteadyState& a = gm->full_steady_state();
    const ImuKalmanSteadyState& b = plain->full_steady_state();
    ASSERT_TRUE(a.gauss_markov);
    ASSERT_FALSE(b.gauss_markov);
    EXPECT_EIGEN_NEAR(a.gain.topRows(9), b.gain, 1e-6, 1e-10);
    EXPECT_EIGEN_NEAR(a.z_covariance, b.z_covariance, 1e-6, 1e-16);
    EXPECT_EIGEN_NEAR(a.stationary_covariance, b.stationary_covariance, 1e-6, 1e-16);
    EXPECT_EIGEN_NEAR(a.noise.arw_psd_rad2_per_s, b.noise.arw_psd_rad2_per_s, 1e-6, 1e-18);
    EXPECT_EIGEN_NEAR(a.nyquist_weights, b.nyquist_weights, 1e-6, 1e-10);
  }
}

// Steady-state mode follows the time-varying filter after the warm-up; a missing Gauss-Markov gyro uses that
// subset's steady state (its c row of the gain is 0).
TEST(ImuKalmanGaussMarkov, SteadyStateModeMatchesTimeVarying) {
  const ArrayNoiseModel model = GmModel();
  auto tv = MakeKf(model, 1.0, false, KalmanGaussMarkov::kStates);
  auto ss = MakeKf(model, 1.0, true, KalmanGaussMarkov::kStates);
  SimulatorOptions so;
  so.seed = 32;
  auto sim = ArraySimulator::Create(model, so);
  ASSERT_TRUE(sim.ok());
  const Eigen::Index n = 3 * tv->full_steady_state().convergence_epochs + 2000;
  Eigen::MatrixXd y(6, n);
  sim->Generate(y);
  double max_diff = 0.0, scale = 0.0;
  for (Eigen::Index k = 0; k < n; ++k) {
    auto a = tv->Update(k * 0.01, y.col(k));
    auto b = ss->Update(k * 0.01, y.col(k));
    ASSERT_TRUE(a.ok() && b.ok());
    if (k > n - 2000) {
      max_diff = std::max(max_diff, (a->rate_rad_s - b->rate_rad_s).cwiseAbs().maxCoeff());
      scale = std::max(scale, a->rate_rad_s.cwiseAbs().maxCoeff());
    }
  }
  EXPECT_TRUE(ss->using_steady_gain());
  std::cout << "max |tv - ss| " << max_diff << " (max |rate| " << scale << ")\n";
  EXPECT_LT(max_diff, 1e-6 * scale);
  // Gyro 4 (Gauss-Markov) missing.
  auto sub = SolveImuKalmanSteadyState(model, DodecahedronH(), 1.0, {0, 1, 2, 3, 5});
  ASSERT_TRUE(sub.ok()) << sub.status().ToString();
  EXPECT_EQ(sub->gm_gyros, (std::vector<int>{1, 5}));
  ASSERT_EQ(sub->gain.rows(), 12);
  EXPECT_EQ(sub->gain.row(9 + 1).cwiseAbs().maxCoeff(), 0.0);   // gyro 4's c: not measured
  EXPECT_GT(sub->gain.row(9 + 0).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_GT(sub->gain.row(9 + 2).cwiseAbs().maxCoeff(), 0.0);
  // The same epoch through the fuser: a missing gyro 4 after the switch gives a finite subset output.
  Eigen::VectorXd yk = y.col(n - 1);
  yk(4) = kNaN;
  auto r = ss->Update(n * 0.01, yk);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, ImuFuseStatus::kSubset);
  EXPECT_TRUE(r->rate_rad_s.allFinite());
}

// The white level uses N = G(-1) = Gamma S_z (I + A_o)^-1 K_o: the steady-state filter's response to an
// alternating input on gyro j, after its transient, is (-1)^k N e_j (checked for every gyro).
TEST(ImuKalmanGaussMarkov, NyquistWeightsAreTheResponseToAnAlternatingInput) {
  const ArrayNoiseModel model = GmModel();
  for (int j = 0; j < 6; ++j) {
    auto kf = MakeKf(model, 1.0, true, KalmanGaussMarkov::kStates);
    const ImuKalmanSteadyState& ss = kf->full_steady_state();
    const std::int64_t warm = ss.convergence_epochs + 1, n = warm + 20 * ss.convergence_epochs;
    Eigen::VectorXd y = Eigen::VectorXd::Zero(6);
    Eigen::Vector3d prev = Eigen::Vector3d::Zero(), resp = Eigen::Vector3d::Zero();
    for (std::int64_t k = 0; k < n; ++k) {
      y(j) = k < warm ? 0.0 : (k % 2 == 0 ? 1.0 : -1.0);
      auto r = kf->Update(0.01 * static_cast<double>(k), y);
      ASSERT_TRUE(r.ok());
      resp = 0.5 * (r->rate_rad_s - prev) * (k % 2 == 0 ? 1.0 : -1.0);
      prev = r->rate_rad_s;
    }
    ASSERT_TRUE(kf->using_steady_gain());
    const Eigen::Vector3d N = ss.nyquist_weights.col(j);
    EXPECT_EIGEN_NEAR(resp, N, 1e-8, 1e-12) << "gyro " << j;
    auto off = MakeKf(model, 1.0, true, KalmanGaussMarkov::kOff);
    if (j == 1) {
      std::cout << "N e_1: states " << N.transpose() << ", off " << off->full_steady_state().nyquist_weights.col(j).transpose()
                << "\n";
    }
  }
}

// The exact Allan prediction with the Gauss-Markov states (imu_kalman_allan.h, state-space form): as a term
// vanishes it tends to the plain filter's modal prediction on the model without the terms, with a
// deviation that shrinks with the term (so the agreement is the limit, not a floor of the tolerance).
TEST(ImuKalmanGaussMarkov, AllanPredictionVanishingTermGivesPlainPrediction) {
  const ArrayNoiseModel plain_model = ImuArrayModel(6, 1e-4, 1e-3, 21);
  const std::vector<std::int64_t> m = {1, 4, 16, 64, 256, 1024, 16384};
  auto plain = MakeKf(plain_model, 0.0, true, KalmanGaussMarkov::kStates);
  ASSERT_FALSE(plain->full_steady_state().gauss_markov);
  auto ref = ImuKalmanPredictedAllanCovariance(plain->full_steady_state(), plain_model, m);
  ASSERT_TRUE(ref.ok()) << ref.status().message();
  double prev = 1.0;
  std::cout.precision(3);
  for (double scale : {1e-3, 1e-5, 1e-7}) {
    const ArrayNoiseModel model = GmModel(scale);
    auto kf = MakeKf(model, 0.0, true, KalmanGaussMarkov::kStates);
    ASSERT_TRUE(kf->full_steady_state().gauss_markov);
    auto av = ImuKalmanPredictedAllanCovariance(kf->full_steady_state(), model, m);
    ASSERT_TRUE(av.ok()) << av.status().message();
    double rel = 0.0;
    for (size_t k = 0; k < m.size(); ++k) rel = std::max(rel, ((*av)[k] - (*ref)[k]).norm() / (*ref)[k].norm());
    std::cout << "Gauss-Markov sigma x " << scale << ": max relative difference from the plain prediction " << rel
              << "\n";
    EXPECT_LT(rel, prev) << "scale " << scale;
    prev = rel;
  }
  EXPECT_LT(prev, 1e-9);
}

// Brute-force oracle for the state-space prediction with the Gauss-Markov states: the system X = [o; c]
// (o_k = A_o o_{k-1} + K_o y_k, y = c + v (+ the random walk), c_k = phi c_{k-1} + eta_k) driven on all its
// white inputs (eta, v) at once by the Allan filter f_m, run until it has decayed to 1e-20 of its peak:
// A(m) = 1/2 sum_n Z_n W Z_n' with Z_n the 3 x (inputs) output; the random walk's increments the same with
// F_m * [1/2, 1/2] into y and R_d + Q_d/12 (interval average). Independent of the lag sums it checks.
Eigen::Matrix3d BruteForceGm(const ImuKalmanSteadyState& ss, const ArrayNoiseModel& model, std::int64_t m) {
  const Eigen::Index s = static_cast<Eigen::Index>(ss.gyros.size());
  const Eigen::Index no = ss.observable_closed_loop.rows();
  const double T = model.sample_period_s();
  std::vector<Eigen::Index> rows;
  std::vector<double> phis, etas;
  for (Eigen::Index a = 0; a < s; ++a) {
    const auto& t = model.extra_terms()[static_cast<size_t>(ss.gyros[static_cast<size_t>(a)])];
    if (t.gauss_markov_sigma_rad_s > 0) {
      const double phi = std::exp(-T / t.gauss_markov_tau_s);
      rows.push_back(a);
      phis.push_back(phi);
      etas.push_back(t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s * (1.0 - phi * phi));
    }
  }
  const Eigen::Index nc = static_cast<Eigen::Index>(rows.size()), n = no + nc, ni = nc + s;
  Eigen::MatrixXd Ec = Eigen::MatrixXd::Zero(s, nc);
  for (Eigen::Index j = 0; j < nc; ++j) Ec(rows[static_cast<size_t>(j)], j) = 1.0;
  const Eigen::VectorXd phi = Eigen::Map<const Eigen::VectorXd>(phis.data(), nc);
  const Eigen::MatrixXd& K = ss.observable_gain;
  Eigen::MatrixXd Ta = Eigen::MatrixXd::Zero(n, n), Ga = Eigen::MatrixXd::Zero(n, ni);
  Ta.topLeftCorner(no, no) = ss.observable_closed_loop;
  Ta.topRightCorner(no, nc) = K * Ec * phi.asDiagonal();
  Ta.bottomRightCorner(nc, nc) = phi.asDiagonal();
  Ga.topLeftCorner(no, nc) = K * Ec;
  Ga.topRightCorner(no, s) = K;
  Ga.bottomLeftCorner(nc, nc).setIdentity();
  Eigen::MatrixXd Cx = Eigen::MatrixXd::Zero(3, n);
  Cx.leftCols(s) = ss.dc_weights;
  Eigen::MatrixXd R_d(s, s), Q_d(s, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      R_d(a, b) = model.R_rad2_per_s()(ss.gyros[a], ss.gyros[b]) / T;
      Q_d(a, b) = model.Q_rad2_per_s3()(ss.gyros[a], ss.gyros[b]) * T;
    }
  }
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(ni, ni);
  for (Eigen::Index j = 0; j < nc; ++j) W(j, j) = etas[static_cast<size_t>(j)];
  W.bottomRightCorner(s, s) = R_d + Q_d / 12.0;
  std::vector<double> f(static_cast<size_t>(2 * m)), F(static_cast<size_t>(2 * m + 1), 0.0);
  for (std::int64_t k = 0; k < 2 * m; ++k) f[static_cast<size_t>(k)] = (k < m ? -1.0 : 1.0) / static_cast<double>(m);
  double cum = 0.0;
  for (std::int64_t k = 0; k + 1 < 2 * m; ++k) {   // F * [1/2, 1/2]
    cum += f[static_cast<size_t>(k)];
    F[static_cast<size_t>(k)] += 0.5 * cum;
    F[static_cast<size_t>(k + 1)] += 0.5 * cum;
  }
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  auto run = [&](const Eigen::MatrixXd& G, const std::vector<double>& in, const Eigen::MatrixXd& Wi) {
    Eigen::MatrixXd X = Eigen::MatrixXd::Zero(n, G.cols());
    double peak = 0.0;
    for (size_t k = 0;; ++k) {
      X = (Ta * X).eval();
      if (k < in.size()) X += G * in[k];
      const Eigen::MatrixXd Z = Cx * X;
      A += 0.5 * Z * Wi * Z.transpose();
      peak = std::max(peak, X.norm());
      if (k >= in.size() && X.norm() < 1e-20 * peak) break;
    }
  };
  run(Ga, f, W);
  Eigen::MatrixXd Gr = Eigen::MatrixXd::Zero(n, s);
  Gr.topRows(no) = K;
  run(Gr, F, Q_d);
  return A;
}

TEST(ImuKalmanGaussMarkov, AllanPredictionMatchesBruteForce) {
  const ArrayNoiseModel model = GmModel();
  for (double q_w : {0.1, 0.0}) {
    auto kf = MakeKf(model, q_w, true, KalmanGaussMarkov::kStates);
    const ImuKalmanSteadyState& ss = kf->full_steady_state();
    ASSERT_TRUE(ss.gauss_markov);
    const std::vector<std::int64_t> m = {1, 3, 16, 64};
    auto av = ImuKalmanPredictedAllanCovariance(ss, model, m);
    ASSERT_TRUE(av.ok()) << av.status().message();
    double rel = 0.0;
    for (size_t k = 0; k < m.size(); ++k) {
      const Eigen::Matrix3d bf = BruteForceGm(ss, model, m[k]);
      rel = std::max(rel, ((*av)[k] - bf).norm() / bf.norm());
      EXPECT_LT(((*av)[k] - bf).norm(), 1e-9 * bf.norm()) << "q_w " << q_w << ", m = " << m[k] << "\n"
                                                         << (*av)[k] << "\n" << bf;
    }
    std::cout << "q_w " << kf->q_w_rad2_per_s3() << ": max relative difference from the brute force " << rel << "\n";
  }
}

// Monte Carlo of the output's 3 x 3 overlapping Allan covariance on simulated records (ArraySimulator: the
// model's Gauss-Markov terms, interval-averaged random walk) against the exact prediction, for the filter
// with the states and for kOff (the true Allan covariance of a filter that ignores the terms in its data).
// n_rec independent records (seeds 1600..), the steady-state filter after 10 convergence times; per scale
// and entry the records give n_rec independent estimates, t = (mean - predicted) / (s / sqrt(n_rec)) is
// Student-t with n_rec - 1 = 23 dof, |t| < 4.5 (two-sided 1.6e-4; 2 x 6 scales x 6 entries = 72 comparisons,
// family-wise ~1 % with the seeds fixed). N/m >= 128 Allan differences per record at the largest scale.
// The predictions without the Gauss-Markov contribution (include_extra_terms = false: what the previous
// code gave for kOff) must fail the same test at some scale, so that the test can tell them apart.
TEST(ImuKalmanGaussMarkov, AllanPredictionMatchesSimulatedOutputs) {
  const ArrayNoiseModel model = GmModel();
  const int g = model.num_gyros();
  const double T = model.sample_period_s();
  const int n_rec = 24;
  const Eigen::Index N = Eigen::Index{1} << 17;
  const std::vector<std::int64_t> scales = {1, 4, 16, 64, 256, 1024};
  const KalmanGaussMarkov modes[2] = {KalmanGaussMarkov::kStates, KalmanGaussMarkov::kOff};
  const char* names[2] = {"states", "off"};
  std::unique_ptr<KalmanImuFuser> kf[2];
  std::vector<Eigen::Matrix3d> pred[2], pred_plain[2];
  Eigen::Index skip = 0;
  for (int f = 0; f < 2; ++f) {
    kf[f] = MakeKf(model, 0.0, true, modes[f]);
    ASSERT_NE(kf[f], nullptr);
    const ImuKalmanSteadyState& ss = kf[f]->full_steady_state();
    auto p = ImuKalmanPredictedAllanCovariance(ss, model, scales);
    ASSERT_TRUE(p.ok()) << p.status().message();
    pred[f] = *p;
    ImuKalmanAllanOptions no_extra;
    no_extra.include_extra_terms = false;
    auto q = ImuKalmanPredictedAllanCovariance(ss, model, scales, no_extra);
    ASSERT_TRUE(q.ok()) << q.status().message();
    pred_plain[f] = *q;
    skip = std::max<Eigen::Index>(skip, 10 * ss.convergence_epochs);
  }
  ASSERT_LT(skip, N / 4);
  std::vector<std::vector<Eigen::Matrix3d>> est[2];
  for (auto& e : est) e.resize(scales.size());
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(N, 0.0, static_cast<double>(N - 1) * T);
  Eigen::MatrixXd y(g, N);
  for (int r = 0; r < n_rec; ++r) {
    SimulatorOptions so;
    so.seed = 1600 + static_cast<std::uint64_t>(r);
    auto sim = ArraySimulator::Create(model, so);
    ASSERT_TRUE(sim.ok());
    sim->Generate(y);
    for (int f = 0; f < 2; ++f) {
      kf[f]->Reset();
      ImuFuseBatch out;
      ASSERT_TRUE(kf[f]->UpdateBatch(t, y, &out).ok());
      ASSERT_TRUE(kf[f]->using_steady_gain());
      const std::vector<Eigen::Matrix3d> e = testing::OverlappingAllan3(out.rate_rad_s, skip, scales);
      for (size_t j = 0; j < scales.size(); ++j) est[f][j].push_back(e[j]);
    }
  }
  std::cout.precision(4);
  for (int f = 0; f < 2; ++f) {
    double plain_tmax = 0.0;
    for (size_t j = 0; j < scales.size(); ++j) {
      Eigen::Matrix3d mean = Eigen::Matrix3d::Zero(), sq = Eigen::Matrix3d::Zero();
      for (const Eigen::Matrix3d& e : est[f][j]) mean += e / n_rec;
      for (const Eigen::Matrix3d& e : est[f][j]) sq += (e - mean).cwiseAbs2() / (n_rec - 1);
      const Eigen::Matrix3d se = (sq / n_rec).cwiseSqrt();
      const Eigen::Matrix3d& P = pred[f][j];
      const Eigen::Matrix3d& P0 = pred_plain[f][j];
      double tmax = 0.0, t0max = 0.0;
      for (int a = 0; a < 3; ++a) {
        for (int b = a; b < 3; ++b) {
          const double tt = (mean(a, b) - P(a, b)) / se(a, b);
          tmax = std::max(tmax, std::abs(tt));
          t0max = std::max(t0max, std::abs(mean(a, b) - P0(a, b)) / se(a, b));
          EXPECT_LT(std::abs(tt), 4.5) << names[f] << ", m = " << scales[j] << " (" << a << "," << b << "): measured "
                                       << mean(a, b) << " +- " << se(a, b) << ", predicted " << P(a, b);
        }
      }
      plain_tmax = std::max(plain_tmax, t0max);
      // Standard error of the trace from the records' traces.
      double tr_sq = 0.0;
      for (const Eigen::Matrix3d& e : est[f][j]) tr_sq += std::pow(e.trace() - mean.trace(), 2) / (n_rec - 1);
      std::cout << names[f] << " tau = " << static_cast<double>(scales[j]) * T << " s: trace measured " << mean.trace()
                << " +- " << std::sqrt(tr_sq / n_rec) << ", predicted " << P.trace() << " (ratio "
                << mean.trace() / P.trace() << ", max |t| " << tmax << "); without the Gauss-Markov terms "
                << P0.trace() << " (ratio " << mean.trace() / P0.trace() << ", max |t| " << t0max << ")\n";
    }
    EXPECT_GT(plain_tmax, 4.5) << names[f] << ": the test cannot tell the prediction without the terms";
  }
}

// Monte Carlo (header comment): bounded output error Gamma (z_hat - z) with and without the states.
TEST(ImuKalmanGaussMarkov, MonteCarloBeatsPlainFilterAndMatchesPrediction) {
  const ArrayNoiseModel model = GmModel();
  const int m = 6;
  const Eigen::Index warm = 20000, nb = 50, lb = 20000, n = warm + nb * lb;
  // Simulate y = b + c + v (w = 0), b point-sampled random walk, c first-order Gauss-Markov.
  NormalRng rng(20261225);
  const Eigen::MatrixXd Lr = model.R_per_sample().llt().matrixL();
  const Eigen::MatrixXd Lq = model.Q_per_sample().llt().matrixL();
  const auto& terms = model.extra_terms();
  Eigen::MatrixXd y(m, n), b(m, n);
  Eigen::VectorXd bk = Eigen::VectorXd::Zero(m), ck(m), z(m);
  for (int i = 0; i < m; ++i) ck(i) = terms[static_cast<size_t>(i)].gauss_markov_sigma_rad_s * rng.Normal();
  for (Eigen::Index k = 0; k < n; ++k) {
    for (int i = 0; i < m; ++i) z(i) = rng.Normal();
    if (k > 0) bk += Lq * z;
    for (int i = 0; i < m; ++i) {
      const auto& t = terms[static_cast<size_t>(i)];
      if (k > 0 && t.gauss_markov_sigma_rad_s > 0) {
        const double phi = std::exp(-0.01 / t.gauss_markov_tau_s);
        ck(i) = phi * ck(i) + t.gauss_markov_sigma_rad_s * std::sqrt(1.0 - phi * phi) * rng.Normal();
      }
    }
    for (int i = 0; i < m; ++i) z(i) = rng.Normal();
    y.col(k) = bk + ck + Lr * z;
    b.col(k) = bk;
  }
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(n, 0.0, static_cast<double>(n - 1) * 0.01);
  Eigen::MatrixXd tr(2, nb);                    // per batch: trace of the covariance of e, per filter
  Eigen::Matrix3d cov[2], pred[2];
  const KalmanGaussMarkov modes[2] = {KalmanGaussMarkov::kStates, KalmanGaussMarkov::kOff};
  Eigen::MatrixXd diag(6, nb);                  // per batch: diagonal of the covariance (states, off)
  for (int f = 0; f < 2; ++f) {
    auto kf = MakeKf(model, 0.0, true, modes[f]);
    ASSERT_NE(kf, nullptr);
    ASSERT_LT(kf->full_steady_state().convergence_epochs, warm / 2);
    ImuFuseBatch out;
    ASSERT_TRUE(kf->UpdateBatch(t, y, &out).ok());
    ASSERT_TRUE(kf->using_steady_gain());
    const Eigen::MatrixXd& G = kf->full_steady_state().dc_weights;
    const Eigen::MatrixXd e = out.rate_rad_s.rightCols(n - warm) - G * b.rightCols(n - warm);
    const Eigen::Vector3d mean = e.rowwise().mean();
    const Eigen::MatrixXd ec = e.colwise() - mean;
    cov[f] = ec * ec.transpose() / static_cast<double>(ec.cols());
    pred[f] = kf->full_steady_state().stationary_covariance;
    for (Eigen::Index i = 0; i < nb; ++i) {
      const Eigen::MatrixXd blk = ec.middleCols(i * lb, lb);
      const Eigen::Matrix3d c = blk * blk.transpose() / static_cast<double>(lb);
      tr(f, i) = c.trace();
      diag.block(3 * f, i, 3, 1) = c.diagonal();
    }
  }
  auto se_of = [&](const Eigen::RowVectorXd& v) {
    const double mu = v.mean();
    return std::sqrt((v.array() - mu).square().sum() / static_cast<double>(nb - 1) / static_cast<double>(nb));
  };
  const double se_gm = se_of(tr.row(0)), se_off = se_of(tr.row(1));
  const double se_diff = se_of(tr.row(1) - tr.row(0));
  std::cout.precision(4);
  std::cout << "trace Cov(Gamma (z_hat - z)), rad^2/s^2: states " << cov[0].trace() << " +- " << se_gm
            << " (predicted " << pred[0].trace() << "); off " << cov[1].trace() << " +- " << se_off
            << " (its own prediction, which ignores the terms, " << pred[1].trace() << "); off / states "
            << cov[1].trace() / cov[0].trace() << "\n";
  // The filter with the states matches its prediction, per axis and in the trace.
  EXPECT_LT(std::abs(cov[0].trace() - pred[0].trace()), 4.0 * se_gm);
  for (int a = 0; a < 3; ++a) {
    const double se = se_of(diag.row(a));
    EXPECT_LT(std::abs(cov[0](a, a) - pred[0](a, a)), 4.0 * se) << "axis " << a << ": " << cov[0](a, a) << " vs "
                                                                 << pred[0](a, a) << " (se " << se << ")";
  }
  // ... and beats the kOff filter (paired batches).
  EXPECT_GT(cov[1].trace() - cov[0].trace(), 4.0 * se_diff) << "difference " << cov[1].trace() - cov[0].trace()
                                                            << " se " << se_diff;
  // The predicted white level (Nyquist) of the states' filter is below the kOff filter's true one: report both.
  auto kf = MakeKf(model, 0.0, true, KalmanGaussMarkov::kStates);
  auto off = MakeKf(model, 0.0, true, KalmanGaussMarkov::kOff);
  std::cout << "predicted arw trace (rad^2/s): states " << kf->Predicted().arw_psd_rad2_per_s.trace() << ", off "
            << off->Predicted().arw_psd_rad2_per_s.trace() << "\n";
}

}  // namespace
}  // namespace vgyro
