// The virtual IMU (3-axis fusers): algebra, unbiasedness, missing gyros, rank checks, Kalman steady state.
#include "vgyro/filters/imu_fuser.h"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "filters/imu_array_util.h"
#include "vgyro/filters/static_fuser.h"

namespace vgyro {
namespace {

using testing::DodecahedronH;
using testing::ImuArrayModel;
using testing::RandomImuArrayH;

Eigen::Matrix3d DriftBound3(const Eigen::MatrixXd& Q, const Eigen::MatrixXd& H) {
  Eigen::LDLT<Eigen::MatrixXd> ldlt(Q);
  const Eigen::Matrix3d A = H.transpose() * ldlt.solve(H);
  return A.llt().solve(Eigen::Matrix3d::Identity());
}

TEST(ImuFuser, OlcWeightsAreUnbiasedAndReachTheDriftBound) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 3);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-8, 4);
  FuserOptions opt;
  auto f = MakeImuFuser(opt, model, H);
  ASSERT_TRUE(f.ok()) << f.status().message();
  const Eigen::MatrixXd& W = (*f)->weights();
  EXPECT_LT((W * H - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-10);
  const Eigen::Matrix3d bound = DriftBound3(model.Q_rad2_per_s3(), H);
  EXPECT_LT(((*f)->Predicted().rrw_psd_rad2_per_s3 - bound).norm(), 1e-8 * bound.norm());
  EXPECT_LT(((*f)->Predicted().arw_psd_rad2_per_s - W * model.R_rad2_per_s() * W.transpose()).norm(),
            1e-12 * model.R_rad2_per_s().norm());
  // Minimum drift: every other unbiased combiner has W Q W' - bound PSD.
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlcRegularized}) {
    opt.kind = k;
    auto g = MakeImuFuser(opt, model, H);
    ASSERT_TRUE(g.ok()) << FuserKindName(k);
    EXPECT_LT(((*g)->weights() * H - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-10) << FuserKindName(k);
    const Eigen::Matrix3d diff = (*g)->Predicted().rrw_psd_rad2_per_s3 - bound;
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(diff).eigenvalues().minCoeff(), -1e-10 * bound.norm())
        << FuserKindName(k);
  }
}

TEST(ImuFuser, RankOneFormEqualsTheSingleAxisOlc) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  auto W = MinimumVarianceUnbiasedWeights(model.Q_rad2_per_s3(), Eigen::MatrixXd::Ones(6, 1));
  ASSERT_TRUE(W.ok());
  auto c = StaticCombinerWeights(FuserKind::kOlc, model.Q_rad2_per_s3(), {});
  ASSERT_TRUE(c.ok());
  EXPECT_LT((W->transpose() - *c).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(ImuFuser, NoiseFreeRatesAreRecoveredByEveryFuser) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 7);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-8, 8);
  const Eigen::Vector3d w(0.3, -1.2, 0.05);
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kOlcRegularized,
                      FuserKind::kKalman}) {
    FuserOptions opt;
    opt.kind = k;
    auto f = MakeImuFuser(opt, model, H);
    ASSERT_TRUE(f.ok()) << FuserKindName(k) << ": " << f.status().message();
    ImuFuseResult r;
    for (int e = 0; e < 50; ++e) {
      auto rr = (*f)->Update(0.01 * e, H * w);
      ASSERT_TRUE(rr.ok());
      r = *rr;
    }
    EXPECT_EQ(r.status, ImuFuseStatus::kAllGyros);
    EXPECT_LT((r.rate_rad_s - w).norm(), 1e-9) << FuserKindName(k);
  }
}

TEST(ImuFuser, DodecahedronSkewedSetHasIsotropicDrift) {
  // Six identical independent gyros on the dodecahedron axes: H'H = 2 I, so OLC = least squares and the
  // drift covariance is q/2 I on every axis (the best any 6-gyro set can do).
  const Eigen::MatrixXd H = DodecahedronH();
  EXPECT_LT((H.transpose() * H - 2.0 * Eigen::Matrix3d::Identity()).norm(), 1e-12);
  const double q = 1e-8, r = 1e-6;
  auto model = ArrayNoiseModel::Create(0.01, r * Eigen::MatrixXd::Identity(6, 6), q * Eigen::MatrixXd::Identity(6, 6));
  ASSERT_TRUE(model.ok());
  FuserOptions opt;
  auto f = MakeImuFuser(opt, *model, H);
  ASSERT_TRUE(f.ok());
  EXPECT_LT(((*f)->Predicted().rrw_psd_rad2_per_s3 - 0.5 * q * Eigen::Matrix3d::Identity()).norm(), 1e-20);
  EXPECT_LT(((*f)->Predicted().arw_psd_rad2_per_s - 0.5 * r * Eigen::Matrix3d::Identity()).norm(), 1e-18);
  // Any 3 of the 6 axes that are independent still give a rate; drop 4 -> rank 2 at most -> no rate.
  Eigen::VectorXd y = H * Eigen::Vector3d(0.1, 0.2, 0.3);
  Eigen::VectorXd y3 = y;
  y3(0) = y3(1) = y3(2) = NAN;
  auto r3 = (*f)->Update(0.0, y3);
  ASSERT_TRUE(r3.ok());
  EXPECT_EQ(r3->status, ImuFuseStatus::kSubset);
  EXPECT_LT((r3->rate_rad_s - Eigen::Vector3d(0.1, 0.2, 0.3)).norm(), 1e-12);
  Eigen::VectorXd y2 = y;
  y2.head(4).setConstant(NAN);
  auto r2 = (*f)->Update(0.01, y2);
  ASSERT_TRUE(r2.ok());
  EXPECT_EQ(r2->status, ImuFuseStatus::kRankDeficient);
  EXPECT_TRUE(r2->rate_rad_s.array().isNaN().all());
  EXPECT_FALSE((*f)->PredictedForSubset(0x3).ok());
}

TEST(ImuFuser, CoplanarSubsetIsRankDeficientForEveryFuser) {
  // Four gyros: three in the x-y plane and one along z. Losing the z gyro leaves rank 2.
  Eigen::MatrixXd H(4, 3);
  H << 1, 0, 0, 0, 1, 0, std::sqrt(0.5), std::sqrt(0.5), 0, 0, 0, 1;
  auto model = ArrayNoiseModel::Create(0.01, 1e-6 * Eigen::MatrixXd::Identity(4, 4), 1e-8 * Eigen::MatrixXd::Identity(4, 4));
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kOlc, FuserKind::kKalman}) {
    FuserOptions opt;
    opt.kind = k;
    auto f = MakeImuFuser(opt, *model, H);
    ASSERT_TRUE(f.ok());
    Eigen::VectorXd y = H * Eigen::Vector3d(1, 2, 3);
    y(3) = NAN;
    auto r = (*f)->Update(0.0, y);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->status, ImuFuseStatus::kRankDeficient) << FuserKindName(k);
    EXPECT_TRUE(r->rate_rad_s.array().isNaN().all()) << FuserKindName(k);
    // Excluding a gyro on purpose behaves the same.
    (*f)->SetExcluded(0x8);
    auto r2 = (*f)->Update(0.01, H * Eigen::Vector3d(1, 2, 3));
    ASSERT_TRUE(r2.ok());
    EXPECT_EQ(r2->status, ImuFuseStatus::kRankDeficient) << FuserKindName(k);
  }
  // A geometry of rank 2 is refused at construction.
  Eigen::MatrixXd H2 = H.topRows(3);
  auto m3 = model->Subset({0, 1, 2});
  FuserOptions opt;
  EXPECT_FALSE(MakeImuFuser(opt, *m3, H2).ok());
}

TEST(ImuFuser, BatchEqualsEpochByEpochWithMissingGyros) {
  const Eigen::MatrixXd H = RandomImuArrayH(4, 11);
  const ArrayNoiseModel model = ImuArrayModel(12, 1e-6, 1e-8, 12);
  auto sim = ArraySimulator::Create(model, {});
  Eigen::MatrixXd y(12, 200);
  sim->Generate(y);
  y(3, 10) = NAN;
  y(7, 50) = NAN;
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(200, 0.0, 1.99);
  FuserOptions opt;
  auto a = MakeImuFuser(opt, model, H);
  auto b = MakeImuFuser(opt, model, H);
  ImuFuseBatch out;
  ASSERT_TRUE((*a)->UpdateBatch(t, y, &out).ok());
  for (Eigen::Index k = 0; k < 200; ++k) {
    auto r = (*b)->Update(t(k), y.col(k));
    ASSERT_TRUE(r.ok());
    EXPECT_LT((out.rate_rad_s.col(k) - r->rate_rad_s).norm(), 1e-14);
    EXPECT_EQ(out.status[static_cast<size_t>(k)], r->status);
  }
  EXPECT_EQ(out.status[10], ImuFuseStatus::kSubset);
  Eigen::MatrixXd bad = y;
  bad(0, 5) = INFINITY;
  EXPECT_FALSE((*a)->UpdateBatch(t.array() + 10.0, bad, &out).ok());
}

TEST(ImuKalman, SteadyStateGainMatchesTheConvergedTimeVaryingFilter) {
  const Eigen::MatrixXd H = RandomImuArrayH(3, 21);
  const ArrayNoiseModel model = ImuArrayModel(9, 1e-6, 1e-6, 22);
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  auto f = KalmanImuFuser::Create(opt, model, H);
  ASSERT_TRUE(f.ok()) << f.status().message();
  const std::int64_t n = (*f)->full_steady_state().convergence_epochs + 10;
  ASSERT_LT(n, 200000);
  Eigen::VectorXd y = Eigen::VectorXd::Zero(9);
  for (std::int64_t k = 0; k < n; ++k) ASSERT_TRUE((*f)->Update(0.01 * static_cast<double>(k), y).ok());
  const Eigen::MatrixXd& Ktv = (*f)->last_gain();
  const Eigen::MatrixXd& Kss = (*f)->full_steady_state().gain;
  EXPECT_LT((Ktv - Kss).norm(), 1e-6 * Kss.norm());
}

TEST(ImuKalman, LargeQwReachesTheBounds) {
  // q_w T^2 >> R_d: the filter weights the array like R^-1 at Nyquist ((H'R^-1 H)^-1) and its drift tends
  // to (H'Q^-1 H)^-1 (as 1/q_w).
  const Eigen::MatrixXd H = RandomImuArrayH(8, 31);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-8, 32);
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_q_w_rad2_per_s3 = 1e8 * model.R_rad2_per_s().diagonal().minCoeff() / 1e-4;
  auto f = KalmanImuFuser::Create(opt, model, H);
  ASSERT_TRUE(f.ok());
  const Eigen::Matrix3d arw_bound = DriftBound3(model.R_rad2_per_s(), H);
  const Eigen::Matrix3d rrw_bound = DriftBound3(model.Q_rad2_per_s3(), H);
  EXPECT_LT(((*f)->Predicted().arw_psd_rad2_per_s - arw_bound).norm(), 1e-3 * arw_bound.norm());
  EXPECT_LT(((*f)->Predicted().rrw_psd_rad2_per_s3 - rrw_bound).norm(), 1e-3 * rrw_bound.norm());
  // Steady-state mode on static data: output follows the model (no NaN, status all).
  opt.kalman_steady_state = true;
  opt.kalman_q_w_rad2_per_s3 = 0;
  auto g = KalmanImuFuser::Create(opt, model, H);
  ASSERT_TRUE(g.ok());
  const std::int64_t conv = (*g)->full_steady_state().convergence_epochs;
  ASSERT_LT(conv, 100000);
  auto sim = ArraySimulator::Create(model, {});
  Eigen::MatrixXd y(24, conv + 100);
  sim->Generate(y);
  for (Eigen::Index k = 0; k < y.cols(); ++k) {
    auto r = (*g)->Update(0.01 * static_cast<double>(k), y.col(k));
    ASSERT_TRUE(r.ok());
    ASSERT_TRUE(r->rate_rad_s.allFinite());
  }
  EXPECT_TRUE((*g)->using_steady_gain());
}

TEST(ImuFuser, BadInputIsAnError) {
  const ArrayNoiseModel model = ImuArrayModel(6, 1e-6, 1e-8, 41);
  FuserOptions opt;
  EXPECT_FALSE(MakeImuFuser(opt, model, Eigen::MatrixXd::Ones(5, 3)).ok());
  opt.kind = FuserKind::kOlcPinv;
  EXPECT_FALSE(MakeImuFuser(opt, model, DodecahedronH()).ok());
  opt.kind = FuserKind::kOlc;
  auto f = MakeImuFuser(opt, model, DodecahedronH());
  ASSERT_TRUE(f.ok());
  EXPECT_FALSE((*f)->Update(0.0, Eigen::VectorXd::Zero(5)).ok());
  ASSERT_TRUE((*f)->Update(1.0, Eigen::VectorXd::Zero(6)).ok());
  EXPECT_FALSE((*f)->Update(1.0, Eigen::VectorXd::Zero(6)).ok());   // time does not increase
}

}  // namespace
}  // namespace vgyro
