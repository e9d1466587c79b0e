// olc-tau in 3 axes (StaticImuFuser with kOlcTau): W = (H'A^-1 H)^-1 H'A^-1 with A = A(target_tau_s), the
// model's Allan covariance at the design tau. Its limits (the 3-axis OLC at long tau, the R-weighted least
// squares at tau = T), its minimality in the matrix order against the other unbiased combiners, the rank-one
// case (the single-axis target_tau_weights), input checks, and on simulated records its measured Allan
// covariance at the target tau against W A W' and against OLC's.
#include <cmath>
#include <iostream>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "filters/imu_array_util.h"
#include "vgyro/filters/imu_fuser.h"
#include "vgyro/filters/target_tau_weights.h"

namespace vgyro {
namespace {

using testing::ImuArrayModel;
using testing::RandomImuArrayH;

std::unique_ptr<StaticImuFuser> Make(FuserKind kind, double tau_s, const ArrayNoiseModel& model,
                                     const Eigen::MatrixXd& H) {
  FuserOptions opt;
  opt.kind = kind;
  opt.target_tau_s = tau_s;
  auto f = StaticImuFuser::Create(opt, model, H);
  EXPECT_TRUE(f.ok()) << f.status().message();
  return f.ok() ? std::move(*f) : nullptr;
}

double RelDist(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B) { return (A - B).norm() / B.norm(); }

class ImuTargetTauTest : public ::testing::Test {
 protected:
  Eigen::MatrixXd H_ = RandomImuArrayH(8, 2024);
  ArrayNoiseModel model_ = ImuArrayModel(24, 1e-6, 1e-6, 2025);   // T = 0.01 s, crossover ~1.7 s
};

TEST_F(ImuTargetTauTest, LongTauIsOlcAndShortTauIsRWeightedLeastSquares) {
  const Eigen::MatrixXd W_olc = *MinimumVarianceUnbiasedWeights(model_.Q_rad2_per_s3(), H_);
  const Eigen::MatrixXd W_r = *MinimumVarianceUnbiasedWeights(model_.R_rad2_per_s(), H_);
  ASSERT_GT(RelDist(W_olc, W_r), 0.1);   // the two limits differ on this array
  double prev = 1.0;
  for (double tau : {1e2, 1e4, 1e6}) {
    auto f = Make(FuserKind::kOlcTau, tau, model_, H_);
    ASSERT_NE(f, nullptr);
    const double d = RelDist(f->weights(), W_olc);
    std::cout << "tau = " << tau << " s: |W - W_olc|/|W_olc| = " << d << "\n";
    EXPECT_LT(d, prev);
    prev = d;
  }
  EXPECT_LT(prev, 1e-4);
  prev = 1.0;
  for (double tau : {0.1, 0.01}) {   // 10 T, T
    auto f = Make(FuserKind::kOlcTau, tau, model_, H_);
    ASSERT_NE(f, nullptr);
    const double d = RelDist(f->weights(), W_r);
    std::cout << "tau = " << tau << " s: |W - W_R|/|W_R| = " << d << "\n";
    EXPECT_LT(d, prev);
    prev = d;
  }
  EXPECT_LT(prev, 1e-3);   // A(T) T = R + Q T^2/3: a relative perturbation ~3e-5 here
}

TEST_F(ImuTargetTauTest, MinimalAllanCovarianceAtTheTargetTau) {
  const double tau = 1.0;
  auto f = Make(FuserKind::kOlcTau, tau, model_, H_);
  ASSERT_NE(f, nullptr);
  auto A = TargetTauAllanCovariance(model_, tau);
  ASSERT_TRUE(A.ok());
  const Eigen::MatrixXd& W = f->weights();
  EXPECT_LT((W * H_ - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-10);
  const Eigen::Matrix3d best = W * *A * W.transpose();
  EXPECT_LT((f->PredictedAllanCovarianceAtTarget() - best).norm(), 1e-12 * best.norm());
  // (H'A^-1 H)^-1
  const Eigen::Matrix3d bound = (H_.transpose() * A->ldlt().solve(H_)).llt().solve(Eigen::Matrix3d::Identity());
  EXPECT_LT((best - bound).norm(), 1e-9 * bound.norm());
  // Every other unbiased combiner has V A V' - W A W' positive semidefinite (so each axis and the trace).
  const Eigen::MatrixXd W_r = *MinimumVarianceUnbiasedWeights(model_.R_rad2_per_s(), H_);
  std::vector<std::pair<std::string, Eigen::MatrixXd>> others = {{"r-weighted", W_r}};
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc}) {
    auto g = Make(k, 0.0, model_, H_);
    ASSERT_NE(g, nullptr);
    others.emplace_back(FuserKindName(k), g->weights());
  }
  for (const auto& [name, V] : others) {
    const Eigen::Matrix3d diff = V * *A * V.transpose() - best;
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(diff).eigenvalues().minCoeff(), -1e-10 * best.norm()) << name;
    std::cout << name << ": trace Allan variance at " << tau << " s / olc-tau's = "
              << (V * *A * V.transpose()).trace() / best.trace() << "\n";
  }
}

TEST_F(ImuTargetTauTest, RankOneIsTheSingleAxisTargetTauWeights) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  auto A = TargetTauAllanCovariance(model, 300.0);
  auto W = MinimumVarianceUnbiasedWeights(*A, Eigen::MatrixXd::Ones(6, 1));
  auto c = TargetTauWeights(model, 300.0);
  ASSERT_TRUE(A.ok() && W.ok() && c.ok());
  EXPECT_LT((W->transpose() - c->weights).cwiseAbs().maxCoeff(), 1e-12);
}

TEST_F(ImuTargetTauTest, InputChecksAndSubsets) {
  FuserOptions opt;
  opt.kind = FuserKind::kOlcTau;
  EXPECT_EQ(MakeImuFuser(opt, model_, H_).status().code(), StatusCode::kInvalidArgument);   // no target tau
  opt.target_tau_s = 0.001;   // below T
  EXPECT_EQ(MakeImuFuser(opt, model_, H_).status().code(), StatusCode::kInvalidArgument);
  opt.target_tau_s = 1.0;
  auto f = MakeImuFuser(opt, model_, H_);
  ASSERT_TRUE(f.ok());
  EXPECT_NE((*f)->Describe().find("tau = 1 s"), std::string::npos) << (*f)->Describe();
  // A missing gyro: the weights of the rule on the rest (A on the subset), still unbiased.
  auto* st = dynamic_cast<StaticImuFuser*>(f->get());
  const std::uint64_t mask = FullGyroMask(24) & ~std::uint64_t{0x5};
  auto Ws = st->SubsetWeights(mask);
  ASSERT_TRUE(Ws.ok());
  EXPECT_LT((*Ws * H_ - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-10);
  EXPECT_EQ(Ws->col(0).norm() + Ws->col(2).norm(), 0.0);
  const Eigen::Vector3d w(0.2, -0.1, 0.4);
  Eigen::VectorXd y = H_ * w;
  y(0) = NAN;
  y(2) = NAN;
  auto r = (*f)->Update(0.0, y);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, ImuFuseStatus::kSubset);
  EXPECT_LT((r->rate_rad_s - w).norm(), 1e-10);
}

// Overlapping Allan covariance (3 x 3) of a 3 x n output at cluster size m.
Eigen::Matrix3d AllanCov3(const Eigen::MatrixXd& x, Eigen::Index m) {
  const Eigen::Index n = x.cols();
  Eigen::MatrixXd cs(3, n + 1);
  cs.col(0).setZero();
  for (Eigen::Index k = 0; k < n; ++k) cs.col(k + 1) = cs.col(k) + (x.col(k) - x.col(0));
  Eigen::Matrix3d acc = Eigen::Matrix3d::Zero();
  const Eigen::Index nd = n - 2 * m + 1;
  for (Eigen::Index k = 0; k < nd; ++k) {
    const Eigen::Vector3d d = (cs.col(k + 2 * m) - 2.0 * cs.col(k + m) + cs.col(k)) / static_cast<double>(m);
    acc.noalias() += d * d.transpose();
  }
  return 0.5 * acc / static_cast<double>(nd);
}

// n_rec independent records (seeds 700..), N samples each (the simulator's default interval-averaged random
// walk, as A(tau) assumes), fused by olc-tau (tau = 1 s, m = 100) and by OLC on the same samples. Per record
// the trace of the measured Allan covariance at tau; over records: the mean and its SE from their spread
// (Student-t, n_rec - 1 = 15 dof). Checks: olc-tau's measured trace is W A W' within 4.5 SE (two-sided 4e-4),
// and the paired difference olc-tau - OLC is not above 0 by more than 4.5 SE (it is predicted negative).
TEST_F(ImuTargetTauTest, MeasuredAllanVarianceAtTargetTauIsNotAboveOlc) {
  const double tau = 1.0;
  const double T = model_.sample_period_s();
  const Eigen::Index m = static_cast<Eigen::Index>(std::lround(tau / T));
  const int n_rec = 16;
  const Eigen::Index N = Eigen::Index{1} << 16;
  auto ft = Make(FuserKind::kOlcTau, tau, model_, H_);
  FuserOptions olc_opt;
  olc_opt.target_tau_s = tau;   // only for PredictedAllanCovarianceAtTarget
  auto fo_or = StaticImuFuser::Create(olc_opt, model_, H_);
  ASSERT_TRUE(ft != nullptr && fo_or.ok());
  auto& fo = *fo_or;
  const double pred_tau = ft->PredictedAllanCovarianceAtTarget().trace();
  const double pred_olc = fo->PredictedAllanCovarianceAtTarget().trace();
  Eigen::VectorXd av_tau(n_rec), diff(n_rec);
  Eigen::MatrixXd y(24, N);
  for (int r = 0; r < n_rec; ++r) {
    SimulatorOptions so;
    so.seed = 700 + static_cast<std::uint64_t>(r);
    auto sim = ArraySimulator::Create(model_, so);
    sim->Generate(y);
    const double a_t = AllanCov3(ft->weights() * y, m).trace();
    const double a_o = AllanCov3(fo->weights() * y, m).trace();
    av_tau(r) = a_t;
    diff(r) = a_t - a_o;
  }
  auto mean_se = [&](const Eigen::VectorXd& v, double* se) {
    const double mu = v.mean();
    *se = std::sqrt((v.array() - mu).square().sum() / (n_rec - 1) / n_rec);
    return mu;
  };
  double se_t = 0.0, se_d = 0.0;
  const double mu_t = mean_se(av_tau, &se_t), mu_d = mean_se(diff, &se_d);
  std::cout << "olc-tau at tau = 1 s: trace AV measured " << mu_t << " +- " << se_t << ", predicted " << pred_tau
            << "; olc predicted " << pred_olc << "; measured olc-tau - olc " << mu_d << " +- " << se_d
            << " (predicted " << pred_tau - pred_olc << ")\n";
  EXPECT_LT(std::abs(mu_t - pred_tau), 4.5 * se_t);
  EXPECT_LT(mu_d, 4.5 * se_d);
}

}  // namespace
}  // namespace vgyro
