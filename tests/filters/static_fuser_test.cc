// Static combiners (MATH.md §6): weights and predicted noise against the §8 reference table, the
// subset/dropout behaviour and input validation.
#include "vgyro/filters/static_fuser.h"

#include <cmath>
#include <limits>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::unique_ptr<Fuser> Make(FuserKind kind, const ArrayNoiseModel& model) {
  FuserOptions opt;
  opt.kind = kind;
  auto f = MakeFuser(opt, model);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? std::move(*f) : nullptr;
}

// MATH.md §8 table (T = 1 s, so per-sample and PSD values coincide): c'Q_d c and c'R_d c, 7 digits.
TEST(StaticFuserTest, ReproducesSixGyroTable) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  struct Row { FuserKind kind; double q, r; };
  const Row rows[] = {{FuserKind::kAverage, 2.465444e-14, 3.004630e-08},
                      {FuserKind::kDiagonal, 8.238758e-15, 6.933611e-08},
                      {FuserKind::kOlc, 5.793185e-15, 1.038312e-07}};
  for (const Row& row : rows) {
    auto f = Make(row.kind, model);
    ASSERT_NE(f, nullptr);
    EXPECT_NEAR(f->Predicted().rrw_psd_rad2_per_s3, row.q, 1e-6 * row.q) << f->name();
    EXPECT_NEAR(f->Predicted().arw_psd_rad2_per_s, row.r, 1e-6 * row.r) << f->name();
    EXPECT_NEAR(f->weights().sum(), 1.0, 1e-12);
  }
  auto olc = Make(FuserKind::kOlc, model);
  const Eigen::VectorXd c_ref = (Eigen::VectorXd(6) << 0.5600, 0.1196, -0.0145, -0.0039, 0.3480, -0.0092).finished();
  EXPECT_EIGEN_NEAR(olc->weights(), c_ref, 0.0, 5e-5);
  EXPECT_NEAR(olc->Predicted().rrw_psd_rad2_per_s3, *model.DriftBound(), 1e-12 * *model.DriftBound());
  auto avg = Make(FuserKind::kAverage, model);
  EXPECT_NEAR(avg->Predicted().rrw_psd_rad2_per_s3 / olc->Predicted().rrw_psd_rad2_per_s3, 4.26, 0.005);
}

TEST(StaticFuserTest, DropoutUsesSubsetOptimalWeights) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  auto f = Make(FuserKind::kOlc, model);
  Eigen::VectorXd y = Eigen::VectorXd::LinSpaced(6, 1.0, 6.0);
  y(0) = kNaN;
  auto r = f->Update(0.0, y);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, FuseStatus::kSubset);
  EXPECT_EQ(r->gyros_used_mask, 0b111110u);
  EXPECT_EQ(r->gyros_used, 5);
  // Independent expectation: the minimum of c'Q_SS c on 1'c = 1 by its KKT system
  // [2 Q_SS 1; 1' 0] [c; mu] = [0; 1], solved with a full-pivot LU (no LDLT, no library weights).
  const Eigen::MatrixXd Qs = model.Q_rad2_per_s3().bottomRightCorner(5, 5);
  Eigen::MatrixXd kkt = Eigen::MatrixXd::Zero(6, 6);
  kkt.topLeftCorner(5, 5) = 2.0 * Qs / Qs.norm();
  kkt.topRightCorner(5, 1).setOnes();
  kkt.bottomLeftCorner(1, 5).setOnes();
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(6);
  rhs(5) = 1.0;
  const Eigen::VectorXd c = kkt.fullPivLu().solve(rhs).head(5);
  EXPECT_NEAR(r->rate_rad_s, c.dot(y.tail(5)), 1e-12);
  auto sf = StaticFuser::Create(FuserOptions{}, model);
  ASSERT_TRUE(sf.ok());
  auto sw = (*sf)->SubsetWeights(0b111110u);
  ASSERT_TRUE(sw.ok());
  EXPECT_EQ((*sw)(0), 0.0);
  EXPECT_EIGEN_NEAR(sw->tail(5), c, 0.0, 1e-12);
  // The subset's predicted noise is c'R_SS c and c'Q_SS c with these weights.
  auto p = f->PredictedForSubset(0b111110u);
  ASSERT_TRUE(p.ok());
  EXPECT_NEAR(p->rrw_psd_rad2_per_s3, c.dot(Qs * c), 1e-10 * c.dot(Qs * c));
  const Eigen::MatrixXd Rs = model.R_rad2_per_s().bottomRightCorner(5, 5);
  EXPECT_NEAR(p->arw_psd_rad2_per_s, c.dot(Rs * c), 1e-10 * c.dot(Rs * c));
  y.setConstant(kNaN);
  r = f->Update(1.0, y);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, FuseStatus::kNoGyros);
  EXPECT_TRUE(std::isnan(r->rate_rad_s));
  EXPECT_EQ(f->epochs_without_gyros(), 1);
}

TEST(StaticFuserTest, RejectsBadInput) {
  auto f = Make(FuserKind::kAverage, ReferenceSixGyroModel());
  EXPECT_FALSE(f->Update(0.0, Eigen::VectorXd::Zero(5)).ok());
  Eigen::VectorXd y = Eigen::VectorXd::Zero(6);
  y(2) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(f->Update(0.0, y).ok());
  y(2) = 0;
  EXPECT_TRUE(f->Update(0.0, y).ok());
  EXPECT_FALSE(f->Update(0.0, y).ok());   // time must increase
  EXPECT_EQ(f->epochs(), 1);
}

// An indefinite Q with 1'Q^-1 1 > 0: Eq. 43 still has a solution, but it is a stationary point of c'Qc
// on 1'c = 1, not a minimum (c'Qc is unbounded below there). The OLC rule must refuse it and name the
// ways out (the regularized rule, the truncated pseudo-inverse).
TEST(StaticFuserTest, OlcRefusesAnIndefiniteQ) {
  Eigen::MatrixXd q(2, 2);
  q << 2.0, 0.0, 0.0, -1.0;  // 1'Q^-1 1 = 0.5 - 1 < 0: refused by the sign test as well
  Eigen::MatrixXd q2(3, 3);
  q2 << 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -4.0;  // 1'Q^-1 1 = 1 + 1 - 0.25 = 1.75 > 0, indefinite
  FuserOptions opt;
  opt.kind = FuserKind::kOlc;
  auto c = StaticCombinerWeights(FuserKind::kOlc, q2, opt);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(c.status().message().find("indefinite"), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("olc-reg"), std::string::npos) << c.status().message();
  EXPECT_FALSE(StaticCombinerWeights(FuserKind::kOlc, q, opt).ok());
  // A positive definite Q of the same shape works and gives the textbook weights.
  q2(2, 2) = 4.0;
  auto ok = StaticCombinerWeights(FuserKind::kOlc, q2, opt);
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_NEAR((*ok)(0), 1.0 / 2.25, 1e-15);
  EXPECT_NEAR((*ok)(2), 0.25 / 2.25, 1e-15);
}

// Eq. 54 computed independently: the truncated pseudo-inverse from a Jacobi SVD of Q (singular values
// of a symmetric matrix are |eigenvalues|; V_k S_k^-1 U_k' keeps the g - pinv_drop largest), and
// c = Q^+ 1 / (1'Q^+ 1). Both routes are backward stable on a matrix of condition ~1e3 after the drop:
// agreement to 1e-9 (relative to max |c|). The fuser's output is c'y with these weights.
Eigen::VectorXd Eq54Weights(const Eigen::MatrixXd& Q, int drop) {
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(Q, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Index keep = Q.rows() - drop;   // singular values come sorted, largest first
  const Eigen::MatrixXd pinv = svd.matrixV().leftCols(keep) *
                               svd.singularValues().head(keep).cwiseInverse().asDiagonal() *
                               svd.matrixU().leftCols(keep).transpose();
  const Eigen::VectorXd x = pinv * Eigen::VectorXd::Ones(Q.rows());
  return x / x.sum();
}

TEST(StaticFuserTest, OlcPinvEqualsEq54FromAnSvd) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const Eigen::MatrixXd& Q = model.Q_rad2_per_s3();
  Eigen::VectorXd y(6);
  y << 0.3, -0.1, 0.25, 0.05, -0.2, 0.4;
  for (int drop : {0, 1, 2, 4}) {
    FuserOptions opt;
    opt.kind = FuserKind::kOlcPinv;
    opt.pinv_drop = drop;
    auto f = MakeFuser(opt, model);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    const Eigen::VectorXd c = Eq54Weights(Q, drop);
    EXPECT_EIGEN_NEAR((*f)->weights(), c, 0.0, 1e-9 * c.cwiseAbs().maxCoeff()) << "drop " << drop;
    EXPECT_NEAR((*f)->Predicted().rrw_psd_rad2_per_s3, c.dot(Q * c), 1e-9 * c.dot(Q * c)) << drop;
    auto r = (*f)->Update(0.0, y);
    ASSERT_TRUE(r.ok());
    EXPECT_NEAR(r->rate_rad_s, c.dot(y), 1e-9 * y.cwiseAbs().maxCoeff()) << drop;
    // Subset of gyros {1, 3, 4}: the rule on Q_SS with min(drop, s - 1) values dropped.
    Eigen::VectorXd ys = y;
    ys(0) = ys(2) = ys(5) = kNaN;
    const std::vector<int> idx = {1, 3, 4};
    Eigen::MatrixXd Qs(3, 3);
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) Qs(a, b) = Q(idx[a], idx[b]);
    const Eigen::VectorXd cs = Eq54Weights(Qs, std::min(drop, 2));
    auto rs = (*f)->Update(1.0, ys);
    ASSERT_TRUE(rs.ok());
    EXPECT_EQ(rs->status, FuseStatus::kSubset);
    EXPECT_NEAR(rs->rate_rad_s, cs(0) * y(1) + cs(1) * y(3) + cs(2) * y(4), 1e-9 * y.cwiseAbs().maxCoeff()) << drop;
  }
  // drop = 0 is plain OLC (Eq. 43).
  EXPECT_EIGEN_NEAR(Eq54Weights(Q, 0), *StaticCombinerWeights(FuserKind::kOlc, Q, {}), 0.0, 1e-9);
}

// Ridge rule computed independently: c minimizes c'(Q + lambda tr(Q)/g I)c on 1'c = 1, whose KKT system
// is solved here with a full-pivot LU; then the limits lambda -> 0 (OLC, the §8 weights) and lambda ->
// inf (the average, |c - 1/g| = O(1/lambda)).
TEST(StaticFuserTest, OlcRegEqualsTheRidgeFormula) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const Eigen::MatrixXd& Q = model.Q_rad2_per_s3();
  const Eigen::Index g = 6;
  for (double lambda : {0.0, 1e-3, 0.3, 10.0, 1e8}) {
    FuserOptions opt;
    opt.kind = FuserKind::kOlcRegularized;
    opt.regularization = lambda;
    auto f = MakeFuser(opt, model);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    const Eigen::MatrixXd Ql = (Q + lambda * Q.trace() / g * Eigen::MatrixXd::Identity(g, g)) / Q.norm();
    Eigen::MatrixXd kkt = Eigen::MatrixXd::Zero(g + 1, g + 1);
    kkt.topLeftCorner(g, g) = 2.0 * Ql;
    kkt.topRightCorner(g, 1).setOnes();
    kkt.bottomLeftCorner(1, g).setOnes();
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(g + 1);
    rhs(g) = 1.0;
    const Eigen::VectorXd c = kkt.fullPivLu().solve(rhs).head(g);
    EXPECT_EIGEN_NEAR((*f)->weights(), c, 0.0, 1e-9) << "lambda " << lambda;
    EXPECT_NEAR((*f)->Predicted().rrw_psd_rad2_per_s3, c.dot(Q * c), 1e-9 * c.dot(Q * c)) << lambda;
    EXPECT_NEAR((*f)->Predicted().arw_psd_rad2_per_s, c.dot(model.R_rad2_per_s() * c),
                1e-9 * c.dot(model.R_rad2_per_s() * c)) << lambda;
    if (lambda == 0.0) {
      const Eigen::VectorXd c_ref =
          (Eigen::VectorXd(6) << 0.5600, 0.1196, -0.0145, -0.0039, 0.3480, -0.0092).finished();
      EXPECT_EIGEN_NEAR(c, c_ref, 0.0, 5e-5);
    }
    if (lambda == 1e8) {
      EXPECT_EIGEN_NEAR(c, Eigen::VectorXd::Constant(g, 1.0 / g), 0.0, 1e-7);
    }
  }
}

// FuseStatus::kFallback: a PSD but singular Q = diag(1, 0, 1). olc-pinv works on the full set (the zero
// eigenvalue is dropped) and on {0, 1}, but a subset holding only gyro 1 has Q_SS = 0 and nothing left to
// drop: the fuser falls back to the plain mean of the subset, says so, and SubsetWeights and
// PredictedForSubset refuse that subset.
TEST(StaticFuserTest, FallbackWhenTheSubsetRuleIsUndefined) {
  Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(3, 3);
  Q(0, 0) = 1e-12;
  Q(2, 2) = 1e-12;
  auto model = ArrayNoiseModel::Create(1.0, 1e-6 * Eigen::MatrixXd::Identity(3, 3), Q);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  for (FuserKind kind : {FuserKind::kOlcPinv, FuserKind::kOlcRegularized}) {
    FuserOptions opt;
    opt.kind = kind;
    auto f = StaticFuser::Create(opt, *model);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    // Expected weights: Eq. 54 drops the zero eigenvalue, c = (1/2, 0, 1/2); the ridge rule keeps the
    // drift-free gyro 1 and weights c_i ~ 1/(Q_ii + lambda tr(Q)/g) on this diagonal Q.
    const double lam = opt.regularization;
    const Eigen::Vector3d d_full = Q.diagonal().array() + lam * Q.trace() / 3.0;
    const Eigen::Vector3d c_full =
        kind == FuserKind::kOlcPinv ? Eigen::Vector3d(0.5, 0.0, 0.5) : Eigen::Vector3d(d_full.cwiseInverse() / d_full.cwiseInverse().sum());
    EXPECT_EIGEN_NEAR((*f)->weights(), c_full, 0.0, 1e-12);
    Eigen::Vector3d y(0.2, 0.7, kNaN);
    auto r = (*f)->Update(0.0, y);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->status, FuseStatus::kSubset) << FuserKindName(kind);
    y << kNaN, 0.7, kNaN;
    r = (*f)->Update(1.0, y);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->status, FuseStatus::kFallback) << FuserKindName(kind);
    EXPECT_STREQ(FuseStatusName(r->status), FuseStatusName(FuseStatus::kFallback));
    EXPECT_EQ(r->rate_rad_s, 0.7);
    EXPECT_EQ(r->gyros_used_mask, 0b010u);
    // White part of the predicted variance: the fallback's weights (1 on gyro 1) with R_11 / T.
    EXPECT_NEAR(r->variance_rad2_per_s2, 1e-6, 1e-18);
    auto w = (*f)->SubsetWeights(0b010u);
    EXPECT_EQ(w.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_EQ((*f)->PredictedForSubset(0b010u).status().code(), StatusCode::kFailedPrecondition);
    auto ok = (*f)->SubsetWeights(0b011u);
    ASSERT_TRUE(ok.ok()) << ok.status().ToString();
    const Eigen::Array2d d01 = Q.diagonal().head(2).array() + lam * 1e-12 / 2.0;
    EXPECT_NEAR((*ok)(0), kind == FuserKind::kOlcPinv ? 1.0 : (1.0 / d01(0)) / d01.inverse().sum(), 1e-12);
    EXPECT_EQ((*f)->SubsetWeights(0).status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ((*f)->SubsetWeights(0b1000u).status().code(), StatusCode::kInvalidArgument);
  }
}

}  // namespace
}  // namespace vgyro
