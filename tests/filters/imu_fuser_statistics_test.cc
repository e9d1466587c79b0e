// Monte-Carlo check of the virtual IMU's predicted 3 x 3 noise (slow label): on a simulated 8 x 3 array with
// random mountings (and the 6-gyro dodecahedron), the measured drift and white noise of every static 3-axis
// fuser match W Q W' and W R W', and the Kalman filter's drift matches Gamma Q Gamma'.
//
// Estimators (point-sampled record y_k = H w_k + b_k + v_k, error e_k = w_hat_k - w_k):
//   lag 1:   d_k = e_{k+1} - e_k,                Cov(d) = W (2 R_d + Q_d) W'       (R_d = R/T, Q_d = Q T)
//   lag L:   D_i = e_{(i+1)L} - e_{iL} (disjoint), Cov(D) = W (L Q_d + 2 R_d) W'
// Standard error of a sample covariance entry from n zero-mean Gaussian vectors with covariance S:
//   Var(C_ab) = (S_aa S_bb + S_ab^2) / n, inflated by (1 + 2 rho^2) for a lag-one correlation rho between
//   consecutive vectors (the only non-zero one here): lag 1 has rho = -W R_d W'/(2 W R_d W' + ...) >= -1/2,
//   so the factor is at most 1.5; lag L has |rho| <= 2 R_d/(L Q_d + 2 R_d) per direction (used as computed).
// Each entry must lie within 4 SE (two-sided p = 6e-5; 4 fusers x 2 lags x 6 entries x 2 arrays = 96
// comparisons, family-wise ~0.6 % with the seed fixed).
#include <cmath>
#include <iostream>

#include <gtest/gtest.h>

#include "filters/imu_array_util.h"
#include "vgyro/filters/imu_fuser.h"

namespace vgyro {
namespace {

using testing::DodecahedronH;
using testing::ImuArrayModel;
using testing::RandomImuArrayH;

Eigen::Matrix3d SampleCov(const Eigen::MatrixXd& X) {   // zero-mean rows: 3 x n
  return X * X.transpose() / static_cast<double>(X.cols());
}

void ExpectCovWithin(const Eigen::Matrix3d& measured, const Eigen::Matrix3d& predicted, double n, double inflation,
                     const std::string& what) {
  for (int a = 0; a < 3; ++a) {
    for (int b = a; b < 3; ++b) {
      const double se = std::sqrt(inflation * (predicted(a, a) * predicted(b, b) + predicted(a, b) * predicted(a, b)) / n);
      EXPECT_LT(std::abs(measured(a, b) - predicted(a, b)), 4.0 * se)
          << what << " (" << a << "," << b << "): measured " << measured(a, b) << " predicted " << predicted(a, b);
    }
  }
}

void CheckArray(const Eigen::MatrixXd& H, const ArrayNoiseModel& model, const char* label) {
  const int m = model.num_gyros();
  const double T = model.sample_period_s();
  const Eigen::Index N = 1000000, L = 2000;
  SimulatorOptions so;
  so.seed = 77;
  so.sampling = RandomWalkSampling::kPoint;
  auto sim = ArraySimulator::Create(model, so);
  Eigen::MatrixXd y(m, N);
  sim->Generate(y);   // rate 0: the fused output is its own error (W H = I makes any rate cancel exactly)
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(N, 0.0, static_cast<double>(N - 1) * T);
  const Eigen::MatrixXd Rd = model.R_per_sample(), Qd = model.Q_per_sample();
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kKalman}) {
    FuserOptions opt;
    opt.kind = k;
    opt.kalman_steady_state = true;
    auto f = MakeImuFuser(opt, model, H);
    ASSERT_TRUE(f.ok()) << f.status().message();
    ImuFuseBatch out;
    ASSERT_TRUE((*f)->UpdateBatch(t, y, &out).ok());
    const std::string what = std::string(label) + " " + FuserKindName(k);
    // Lag L on disjoint blocks (skip the Kalman filter's warm-up).
    const Eigen::Index start = k == FuserKind::kKalman ? 100000 : 0;
    const Eigen::Index nb = (N - 1 - start) / L;
    Eigen::MatrixXd D(3, nb);
    for (Eigen::Index i = 0; i < nb; ++i) D.col(i) = out.rate_rad_s.col(start + (i + 1) * L) - out.rate_rad_s.col(start + i * L);
    if (k == FuserKind::kKalman) {
      // Drift only: Gamma Q_d Gamma' L dominates (the bounded part is ~1 % of it for these settings).
      const auto* kf = dynamic_cast<const KalmanImuFuser*>(f->get());
      const Eigen::Matrix3d G = kf->full_steady_state().static_drift_psd * T * static_cast<double>(L) +
                                2.0 * kf->full_steady_state().stationary_covariance;
      ExpectCovWithin(SampleCov(D), G, static_cast<double>(nb), 1.1, what + " lag L");
      std::cout << what << ": drift measured/predicted (trace) " << SampleCov(D).trace() / G.trace() << "\n";
      continue;
    }
    const Eigen::MatrixXd& W = (*f)->weights();
    const Eigen::Matrix3d WRW = W * Rd * W.transpose(), WQW = W * Qd * W.transpose();
    const Eigen::Matrix3d predL = static_cast<double>(L) * WQW + 2.0 * WRW;
    double rho = 0.0;
    for (int a = 0; a < 3; ++a) rho = std::max(rho, WRW(a, a) / predL(a, a));
    ExpectCovWithin(SampleCov(D), predL, static_cast<double>(nb), 1.0 + 2.0 * rho * rho, what + " lag L");
    const Eigen::MatrixXd d = out.rate_rad_s.rightCols(N - 1) - out.rate_rad_s.leftCols(N - 1);
    const Eigen::Matrix3d pred1 = 2.0 * WRW + WQW;
    ExpectCovWithin(SampleCov(d), pred1, static_cast<double>(N - 1), 1.5, what + " lag 1");
    // The fuser's Predicted() is the same W R W' / W Q W' (PSDs).
    EXPECT_LT(((*f)->Predicted().arw_psd_rad2_per_s * (1.0 / T) - WRW).norm(), 1e-12 * WRW.norm());
    EXPECT_LT(((*f)->Predicted().rrw_psd_rad2_per_s3 * T - WQW).norm(), 1e-12 * WQW.norm());
    std::cout << what << ": drift measured/predicted (trace) " << SampleCov(D).trace() / predL.trace()
              << ", white " << SampleCov(d).trace() / pred1.trace() << "\n";
  }
}

TEST(ImuFuserStatistics, RandomlyMounted8x3ArrayMatchesPredictedCovariances) {
  CheckArray(RandomImuArrayH(8, 2024), ImuArrayModel(24, 1e-6, 1e-6, 2025), "8x3");
}

TEST(ImuFuserStatistics, DodecahedronMatchesPredictedCovariances) {
  CheckArray(DodecahedronH(), ImuArrayModel(6, 1e-6, 1e-6, 2026), "dodecahedron");
}

}  // namespace
}  // namespace vgyro
