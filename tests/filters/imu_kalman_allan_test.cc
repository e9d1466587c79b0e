// The exact 3 x 3 Allan covariance of the steady-state 3-axis Kalman output (imu_kalman_allan.h) against
// a brute-force oracle (the impulse response Gamma K_z (I - K_z)^j by matrix powers, with K_z recovered
// from the filter's gain, convolved with the Allan filter and summed until it has decayed to 1e-20) and
// against its long-tau limit (a static combiner with weights Gamma). The Monte-Carlo check against
// simulated outputs is in imu_fuser_statistics_test.cc (slow).
#include "vgyro/filters/imu_kalman_allan.h"

#include <algorithm>
#include <cmath>
#include <iostream>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "filters/imu_array_util.h"
#include "vgyro/filters/imu_fuser.h"

namespace vgyro {
namespace {

using testing::ImuArrayModel;
using testing::RandomImuArrayH;

// Brute force: A(m) = 1/2 sum_n (f*h)_n R_d (f*h)_n' + 1/2 sum_n (F*h)_n Q_d (F*h)_n' (point sampling;
// interval-averaged: F * [1/2, 1/2] and R_d + Q_d/12),
// h_j = Gamma K_z (I - K_z)^j, K_z = C gain (C = [H I] on the measured rows, C Lambda = I).
Eigen::Matrix3d BruteForce(const ImuKalmanSteadyState& ss, const ArrayNoiseModel& model, const Eigen::MatrixXd& H,
                           std::int64_t m, bool averaged) {
  const int g = model.num_gyros();
  const double T = model.sample_period_s();
  const Eigen::MatrixXd Kz = H * ss.gain.topRows(3) + ss.gain.bottomRows(g);   // all gyros measured
  const Eigen::MatrixXd P = Eigen::MatrixXd::Identity(g, g) - Kz;
  const Eigen::MatrixXd Qd = model.Q_rad2_per_s3() * T;
  std::vector<double> f(static_cast<size_t>(2 * m)), F(static_cast<size_t>(2 * m), 0.0);
  for (std::int64_t n = 0; n < 2 * m; ++n) f[static_cast<size_t>(n)] = (n < m ? -1.0 : 1.0) / static_cast<double>(m);
  double cum = 0.0;
  for (std::int64_t n = 0; n + 1 < 2 * m; ++n) F[static_cast<size_t>(n)] = cum += f[static_cast<size_t>(n)];
  Eigen::MatrixXd Rd = model.R_rad2_per_s() / T;
  if (averaged) {   // samples (b_k + b_{k+1})/2 + N(0, Q_d/12): F * [1/2, 1/2], R_d + Q_d/12
    std::vector<double> G(F.size() + 1, 0.0);
    for (size_t n = 0; n < F.size(); ++n) {
      G[n] += 0.5 * F[n];
      G[n + 1] += 0.5 * F[n];
    }
    F = G;
    Rd += Qd / 12.0;
  }
  const std::int64_t nF = static_cast<std::int64_t>(F.size());
  // Impulse response until negligible.
  std::vector<Eigen::MatrixXd> h;
  Eigen::MatrixXd hj = ss.dc_weights * Kz;
  const double h0 = hj.norm();
  while (hj.norm() > 1e-20 * h0) {
    h.push_back(hj);
    hj = hj * P;
  }
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  const std::int64_t J = static_cast<std::int64_t>(h.size());
  for (std::int64_t n = 0; n < J + nF; ++n) {
    Eigen::MatrixXd cf = Eigen::MatrixXd::Zero(3, g), cF = Eigen::MatrixXd::Zero(3, g);
    for (std::int64_t l = 0; l < nF; ++l) {
      const std::int64_t j = n - l;
      if (j < 0 || j >= J) continue;
      if (l < 2 * m) cf += f[static_cast<size_t>(l)] * h[static_cast<size_t>(j)];
      cF += F[static_cast<size_t>(l)] * h[static_cast<size_t>(j)];
    }
    A += 0.5 * (cf * Rd * cf.transpose() + cF * Qd * cF.transpose());
  }
  return A;
}

class ImuKalmanAllanTest : public ::testing::Test {
 protected:
  void SetUp() override {
    FuserOptions opt;
    opt.kind = FuserKind::kKalman;
    opt.kalman_steady_state = true;
    auto f = KalmanImuFuser::Create(opt, model_, H_);
    ASSERT_TRUE(f.ok()) << f.status().message();
    ss_ = (*f)->full_steady_state();
  }
  Eigen::MatrixXd H_ = RandomImuArrayH(4, 31);
  ArrayNoiseModel model_ = ImuArrayModel(12, 1e-6, 1e-6, 32);
  ImuKalmanSteadyState ss_;
};

TEST_F(ImuKalmanAllanTest, MatchesBruteForceImpulseResponse) {
  ImuKalmanAllanOptions point;
  point.sampling = RandomWalkSampling::kPoint;
  const std::vector<std::int64_t> m = {1, 2, 5, 16};
  for (bool averaged : {false, true}) {
    auto av = ImuKalmanPredictedAllanCovariance(ss_, model_, m, averaged ? ImuKalmanAllanOptions{} : point);
    ASSERT_TRUE(av.ok()) << av.status().message();
    for (size_t k = 0; k < m.size(); ++k) {
      const Eigen::Matrix3d bf = BruteForce(ss_, model_, H_, m[k], averaged);
      EXPECT_LT(((*av)[k] - bf).norm(), 1e-9 * bf.norm())
          << "m = " << m[k] << (averaged ? " (interval average)" : " (point)") << "\n" << (*av)[k] << "\n" << bf;
    }
  }
}

// The state-space evaluation (used for Gauss-Markov states and extra terms; kalman_allan.h
// LinearFilterAllanCovariance with the 3-row output [Gamma 0]) equals the modal one on a plain model.
TEST_F(ImuKalmanAllanTest, StateSpaceEvaluationEqualsModal) {
  const std::vector<std::int64_t> m = {1, 2, 5, 16, 256, 4096};
  for (bool averaged : {false, true}) {
    ImuKalmanAllanOptions modal;
    if (!averaged) modal.sampling = RandomWalkSampling::kPoint;
    ImuKalmanAllanOptions state = modal;
    state.state_space = true;
    auto a = ImuKalmanPredictedAllanCovariance(ss_, model_, m, modal);
    auto b = ImuKalmanPredictedAllanCovariance(ss_, model_, m, state);
    ASSERT_TRUE(a.ok() && b.ok()) << b.status().message();
    double rel = 0.0;
    for (size_t k = 0; k < m.size(); ++k) {
      rel = std::max(rel, ((*a)[k] - (*b)[k]).norm() / (*a)[k].norm());
      EXPECT_LT(((*b)[k] - (*b)[k].transpose()).norm(), 1e-15 * (*b)[k].norm());
    }
    std::cout << (averaged ? "interval average" : "point") << ": state-space vs modal, max relative difference "
              << rel << "\n";
    EXPECT_LT(rel, 1e-9);
  }
}

TEST_F(ImuKalmanAllanTest, LongTauIsTheStaticCombinerGamma) {
  // At long tau G(z) ~ G(1) = Gamma: A -> Gamma R Gamma'/tau + Gamma Q Gamma' (tau/3 + T^2/(6 tau)) (point
  // sampling of the random walk), the stationary part falling like 1/tau^2.
  ImuKalmanAllanOptions point;
  point.sampling = RandomWalkSampling::kPoint;
  const double T = model_.sample_period_s();
  const std::vector<std::int64_t> m = {std::int64_t{1} << 16, std::int64_t{1} << 20};
  auto av = ImuKalmanPredictedAllanCovariance(ss_, model_, m, point);
  ASSERT_TRUE(av.ok());
  const Eigen::MatrixXd& G = ss_.dc_weights;
  double prev = 1.0;
  for (size_t k = 0; k < m.size(); ++k) {
    const double tau = static_cast<double>(m[k]) * T;
    const Eigen::Matrix3d expect = G * model_.R_rad2_per_s() * G.transpose() / tau +
                                   ss_.static_drift_psd * (tau / 3.0 + T * T / (6.0 * tau));
    const double rel = ((*av)[k] - expect).norm() / expect.norm();
    std::cout << "m = " << m[k] << ": relative difference from the Gamma combiner " << rel << "\n";
    EXPECT_LT(rel, prev);   // converges
    prev = rel;
  }
  EXPECT_LT(prev, 1e-3);
}

TEST_F(ImuKalmanAllanTest, SymmetricPositiveDefiniteAndValidation) {
  // Both samplings give symmetric positive definite covariances; bad inputs are rejected.
  ImuKalmanAllanOptions point;
  point.sampling = RandomWalkSampling::kPoint;
  auto ap = ImuKalmanPredictedAllanCovariance(ss_, model_, {1, 64}, point);
  auto aa = ImuKalmanPredictedAllanCovariance(ss_, model_, {1, 64});
  ASSERT_TRUE(ap.ok() && aa.ok());
  for (const auto* v : {&*ap, &*aa}) {
    for (const Eigen::Matrix3d& A : *v) {
      EXPECT_LT((A - A.transpose()).norm(), 1e-15 * A.norm());
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A).eigenvalues().minCoeff(), 0.0);
    }
  }
  EXPECT_EQ(ImuKalmanPredictedAllanCovariance(ss_, model_, {0}).status().code(), StatusCode::kInvalidArgument);
  ImuKalmanSteadyState empty;
  EXPECT_EQ(ImuKalmanPredictedAllanCovariance(empty, model_, {1}).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vgyro
