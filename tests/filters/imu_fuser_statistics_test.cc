// Monte-Carlo check of the virtual IMU's predicted 3 x 3 noise (slow label): on a simulated 8 x 3 array with
// random mountings (and the 6-gyro dodecahedron), the measured drift and white noise of every static 3-axis
// fuser match W Q W' and W R W', and the Kalman filter's drift matches Gamma Q Gamma'; the Kalman filter's
// white level and drift together, as its 3 x 3 Allan covariance at five scales, match the exact prediction
// of imu_kalman_allan.h (KalmanAllanCovarianceMatchesExactPrediction, its own tolerance below).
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
#include "vgyro/filters/imu_kalman_allan.h"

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

// The Kalman filter's 3 x 3 Allan covariance (its white level and its drift at every scale) against the
// exact prediction of imu_kalman_allan.h: its output is not white + random walk, so the ARW-and-RRW blend
// N R N'/tau + rrw tau/3 is not its Allan covariance (printed for comparison, and shown to fail the same
// test at some scale, so that this test fails if the exact covariance were replaced by the blend).
// n_rec independent records (seeds 900..), N samples each, point-sampled random walk, the steady-state
// filter after 10 convergence times; the overlapping Allan covariance at m = 1, 8, 64, 512, 4096 (tau =
// 0.01 .. 41 s; the OLC crossover sqrt(3R/Q) is ~1.7 s).
// Tolerance: per scale and entry the records give n_rec independent estimates; their mean's standard error
// is s/sqrt(n_rec) (s the sample standard deviation), so t = (mean - predicted)/SE is Student-t with
// n_rec - 1 = 23 dof; |t| < 4.5 (two-sided 1.6e-4; 5 scales x 6 entries = 30 comparisons, family-wise
// ~0.5 % with the seeds fixed). N/m >= 64 Allan differences per record at the largest scale.
TEST(ImuFuserStatistics, KalmanAllanCovarianceMatchesExactPrediction) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 2024);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-6, 2025);
  const int m = model.num_gyros();
  const double T = model.sample_period_s();
  const int n_rec = 24;
  const Eigen::Index N = Eigen::Index{1} << 18;
  const std::vector<std::int64_t> scales = {1, 8, 64, 512, 4096};
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_steady_state = true;
  auto f = MakeImuFuser(opt, model, H);
  ASSERT_TRUE(f.ok()) << f.status().message();
  const auto* kf = dynamic_cast<const KalmanImuFuser*>(f->get());
  const ImuKalmanSteadyState& ss = kf->full_steady_state();
  ImuKalmanAllanOptions point;
  point.sampling = RandomWalkSampling::kPoint;
  auto pred = ImuKalmanPredictedAllanCovariance(ss, model, scales, point);
  ASSERT_TRUE(pred.ok()) << pred.status().message();
  const Eigen::Index skip = 10 * ss.convergence_epochs;
  ASSERT_LT(skip, N / 4);
  std::vector<std::vector<Eigen::Matrix3d>> est(scales.size());
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(N, 0.0, static_cast<double>(N - 1) * T);
  Eigen::MatrixXd y(m, N);
  for (int r = 0; r < n_rec; ++r) {
    SimulatorOptions so;
    so.seed = 900 + static_cast<std::uint64_t>(r);
    so.sampling = RandomWalkSampling::kPoint;
    auto sim = ArraySimulator::Create(model, so);
    sim->Generate(y);
    (*f)->Reset();
    ImuFuseBatch out;
    ASSERT_TRUE((*f)->UpdateBatch(t, y, &out).ok());
    ASSERT_TRUE(kf->using_steady_gain());
    const std::vector<Eigen::Matrix3d> e = testing::OverlappingAllan3(out.rate_rad_s, skip, scales);
    for (size_t j = 0; j < scales.size(); ++j) est[j].push_back(e[j]);
  }
  double blend_tmax = 0.0;
  for (size_t j = 0; j < scales.size(); ++j) {
    Eigen::Matrix3d mean = Eigen::Matrix3d::Zero(), sq = Eigen::Matrix3d::Zero();
    for (const Eigen::Matrix3d& e : est[j]) mean += e / n_rec;
    for (const Eigen::Matrix3d& e : est[j]) sq += (e - mean).cwiseAbs2() / (n_rec - 1);
    const Eigen::Matrix3d se = (sq / n_rec).cwiseSqrt();
    const Eigen::Matrix3d& P = (*pred)[j];
    const double tau = static_cast<double>(scales[j]) * T;
    const Eigen::Matrix3d blend = ss.noise.arw_psd_rad2_per_s / tau + ss.noise.rrw_psd_rad2_per_s3 * tau / 3.0;
    double tmax = 0.0;
    for (int a = 0; a < 3; ++a) {
      for (int b = a; b < 3; ++b) {
        const double tt = (mean(a, b) - P(a, b)) / se(a, b);
        tmax = std::max(tmax, std::abs(tt));
        blend_tmax = std::max(blend_tmax, std::abs(mean(a, b) - blend(a, b)) / se(a, b));
        EXPECT_LT(std::abs(tt), 4.5) << "m = " << scales[j] << " (" << a << "," << b << "): measured " << mean(a, b)
                                     << " +- " << se(a, b) << ", predicted " << P(a, b);
      }
    }
    std::cout << "kalman 8x3 tau = " << tau << " s: trace measured " << mean.trace() << " predicted " << P.trace()
              << " (ratio " << mean.trace() / P.trace() << ", max |t| " << tmax << "); ARW/RRW blend "
              << blend.trace() << " (ratio measured/blend " << mean.trace() / blend.trace() << ")\n";
  }
  // The test can tell the exact covariance from the blend (which is 15-20 % low near the Allan minimum).
  EXPECT_GT(blend_tmax, 4.5);
}

}  // namespace
}  // namespace vgyro
