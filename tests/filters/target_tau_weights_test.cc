// Target-tau static weights (issue 12 item 4): c(tau) = A(tau)^-1 1 / (1'A(tau)^-1 1) minimizes the
// virtual gyro's Allan variance c'A(tau)c at the target averaging time; OLC is its tau -> inf limit and
// the R^-1 weights its tau -> 0 limit (no quantization term).
#include "vgyro/filters/target_tau_weights.h"

#include <cmath>
#include <random>

#include <Eigen/LU>
#include <gtest/gtest.h>

#include "vgyro/filters/static_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

// The 6-gyro reference array with a flicker floor on gyros 1 and 3 and a Gauss-Markov bias on gyro 4,
// sized to matter near the Allan minimum (~ 5000 s, where R/tau ~ 5e-11 (rad/s)^2).
ArrayNoiseModel ModelWithExtras() {
  ArrayNoiseModel m = ReferenceSixGyroModel();
  std::vector<ExtraNoiseTerms> terms(6);
  terms[1].bias_instability_rad_s = 6e-6;
  terms[3].bias_instability_rad_s = 3e-6;
  terms[4].gauss_markov_sigma_rad_s = 2e-5;
  terms[4].gauss_markov_tau_s = 300.0;
  m.set_extra_terms(terms);
  return m;
}

// Independent closed form: the KKT system [2A 1; 1' 0][c; l] = [0; 1], full-pivot LU.
Eigen::VectorXd KktWeights(const Eigen::MatrixXd& A) {
  const Eigen::Index g = A.rows();
  Eigen::MatrixXd K = Eigen::MatrixXd::Zero(g + 1, g + 1);
  K.topLeftCorner(g, g) = 2.0 * A;
  K.topRightCorner(g, 1).setOnes();
  K.bottomLeftCorner(1, g).setOnes();
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(g + 1);
  rhs(g) = 1.0;
  return K.fullPivLu().solve(rhs).head(g);
}

TEST(TargetTauWeightsTest, MinimizesAllanVarianceAtTau) {
  const ArrayNoiseModel model = ModelWithExtras();
  std::mt19937_64 rng(12);
  std::normal_distribution<double> n01;
  for (double tau : {1.0, 37.0, 1000.0, 5000.0, 1e5}) {
    auto w = TargetTauWeights(model, tau);
    ASSERT_TRUE(w.ok()) << w.status().ToString();
    const Eigen::MatrixXd A = TheoreticalAllanCovariance(model, tau / model.sample_period_s());
    const Eigen::VectorXd& c = w->weights;
    EXPECT_NEAR(c.sum(), 1.0, 1e-12);
    // Against the KKT solution.
    const Eigen::VectorXd c_kkt = KktWeights(A);
    EXPECT_LT((c - c_kkt).norm(), 1e-9 * c_kkt.norm()) << "tau " << tau;
    const double av = c.dot(A * c);
    EXPECT_NEAR(av, 1.0 / w->ones_inv_ones, 1e-10 * av);
    // Random feasible perturbations (1'd = 0) of sizes 1e-4 .. 1: never lower, and the increase is
    // exactly d'Ad (the gradient 2Ac is parallel to 1 at the minimum, so the linear term vanishes).
    for (int trial = 0; trial < 300; ++trial) {
      Eigen::VectorXd d(6);
      for (int i = 0; i < 6; ++i) d(i) = n01(rng);
      d.array() -= d.mean();
      d *= std::pow(10.0, -4.0 + 4.0 * (trial % 5) / 4.0) / d.norm();
      const Eigen::VectorXd cp = c + d;
      const double avp = cp.dot(A * cp);
      EXPECT_GE(avp, av) << "tau " << tau << " trial " << trial;
      EXPECT_NEAR(avp - av, d.dot(A * d), 1e-7 * d.dot(A * d) + 1e-12 * av) << "tau " << tau;
    }
  }
}

TEST(TargetTauWeightsTest, TendsToOlcAtLongTau) {
  const ArrayNoiseModel model = ModelWithExtras();
  auto olc = MinimumDriftWeights(model.Q_rad2_per_s3());
  ASSERT_TRUE(olc.ok());
  double previous = INFINITY;
  for (double tau : {1e4, 1e5, 1e6, 1e7, 1e8, 1e9}) {
    auto w = TargetTauWeights(model, tau);
    ASSERT_TRUE(w.ok());
    const double err = (w->weights - olc->weights).norm();
    // A(tau) = (tau/3) (Q + 3 D/tau + 3 R/tau^2): the flicker floor D makes the error O(1/tau) at long tau.
    EXPECT_LT(err, previous * (tau > 1e5 ? 0.2 : 1.0)) << "tau " << tau;
    previous = err;
  }
  EXPECT_LT(previous, 1e-5 * olc->weights.norm());
  // The fuser: olc-tau far out gives OLC's weights and predicted drift.
  FuserOptions opt;
  opt.kind = FuserKind::kOlcTau;
  opt.target_tau_s = 1e12;
  auto f = MakeFuser(opt, model);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_LT(((*f)->weights() - olc->weights).norm(), 1e-8);
  EXPECT_NEAR((*f)->Predicted().rrw_psd_rad2_per_s3, *model.DriftBound(), 1e-6 * *model.DriftBound());
}

TEST(TargetTauWeightsTest, TendsToInverseRWeightsAtShortTau) {
  // Short sample period so that tau can go far below the Allan minimum; no quantization term
  // (3 q^2 / tau^2 would dominate as tau -> 0).
  const ArrayNoiseModel ref = ModelWithExtras();
  auto fast = ArrayNoiseModel::Create(1e-4, ref.R_rad2_per_s(), ref.Q_rad2_per_s3());
  ASSERT_TRUE(fast.ok());
  ArrayNoiseModel model = *fast;
  model.set_extra_terms(ref.extra_terms());
  MinimumDriftOptions o;
  o.what = "R";
  auto cr = MinimumDriftWeights(model.R_rad2_per_s(), o);
  ASSERT_TRUE(cr.ok());
  double previous = INFINITY;
  for (double tau : {10.0, 1.0, 0.1, 0.01, 1e-3, 1e-4}) {
    auto w = TargetTauWeights(model, tau);
    ASSERT_TRUE(w.ok());
    const double err = (w->weights - cr->weights).norm();
    // The leading correction is the flicker floor, O(tau B^2 / R): tenfold per decade.
    EXPECT_LT(err, previous * (tau < 1.0 ? 0.2 : 1.0)) << "tau " << tau;
    previous = err;
  }
  EXPECT_LT(previous, 1e-4 * cr->weights.norm());
}

TEST(TargetTauWeightsTest, FuserMatchesFunctionAndBeatsOlcAtTau) {
  const ArrayNoiseModel model = ModelWithExtras();
  const double tau = 2000.0;
  FuserOptions opt;
  opt.kind = FuserKind::kOlcTau;
  opt.target_tau_s = tau;
  auto f = MakeFuser(opt, model);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ((*f)->name(), "olc-tau");
  auto w = TargetTauWeights(model, tau);
  ASSERT_TRUE(w.ok());
  EXPECT_LT(((*f)->weights() - w->weights).norm(), 1e-14);
  const Eigen::VectorXd& c = (*f)->weights();
  EXPECT_NEAR((*f)->Predicted().arw_psd_rad2_per_s, c.dot(model.R_rad2_per_s() * c), 1e-20);
  EXPECT_NEAR((*f)->Predicted().rrw_psd_rad2_per_s3, c.dot(model.Q_rad2_per_s3() * c), 1e-28);
  // At its tau it beats OLC and the average (strictly: the model has extra terms and white noise).
  const double m = tau / model.sample_period_s();
  const double av_tau = TheoreticalVirtualAllanVariance(model, c, m);
  opt.kind = FuserKind::kOlc;
  auto olc = MakeFuser(opt, model);
  ASSERT_TRUE(olc.ok());
  EXPECT_LT(av_tau, 0.99 * TheoreticalVirtualAllanVariance(model, (*olc)->weights(), m));
  EXPECT_LT(av_tau, TheoreticalVirtualAllanVariance(model, Eigen::VectorXd::Constant(6, 1.0 / 6.0), m));
  // Subsets: the rule on the sub-model (A's extra terms are diagonal, so A_SS is the sub-model's A).
  auto* sf = dynamic_cast<StaticFuser*>(f->get());
  ASSERT_NE(sf, nullptr);
  auto cs = sf->SubsetWeights(0b101101u);
  ASSERT_TRUE(cs.ok()) << cs.status().ToString();
  auto sub = model.Subset({0, 2, 3, 5});
  ASSERT_TRUE(sub.ok());
  auto ws = TargetTauWeights(*sub, tau);
  ASSERT_TRUE(ws.ok());
  const Eigen::VectorXd expect = (Eigen::VectorXd(6) << ws->weights(0), 0.0, ws->weights(1), ws->weights(2), 0.0,
                                  ws->weights(3)).finished();
  EXPECT_LT((*cs - expect).norm(), 1e-12);
}

TEST(TargetTauWeightsTest, RefusesBadTau) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  EXPECT_EQ(TargetTauWeights(model, 0.5).status().code(), StatusCode::kInvalidArgument);  // < T = 1 s
  EXPECT_EQ(TargetTauWeights(model, NAN).status().code(), StatusCode::kInvalidArgument);
  FuserOptions opt;
  opt.kind = FuserKind::kOlcTau;  // target_tau_s unset
  EXPECT_EQ(MakeFuser(opt, model).status().code(), StatusCode::kInvalidArgument);
  opt.target_tau_s = -1.0;
  EXPECT_EQ(MakeFuser(opt, model).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseFuserKind("olc-tau").value(), FuserKind::kOlcTau);
  // A singular A(tau): two identical gyros without white noise difference... R and Q both rank-deficient.
  Eigen::MatrixXd R = Eigen::MatrixXd::Constant(2, 2, 1e-6), Q = Eigen::MatrixXd::Constant(2, 2, 1e-12);
  auto sing = ArrayNoiseModel::Create(1.0, R, Q);
  ASSERT_TRUE(sing.ok()) << sing.status().ToString();
  EXPECT_EQ(TargetTauWeights(*sing, 10.0).status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace vgyro
