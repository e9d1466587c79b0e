// Kalman-filter virtual gyro (MATH.md §7): the closed-form steady state against the time-varying
// filter's own Riccati recursion, the predicted drift against the derived (1/q_w + 1'Q^-1 1)^-1,
// missing measurement rows, and validation.
#include "vgyro/filters/kalman_fuser.h"

#include <cmath>
#include <iostream>
#include <limits>

#include <Eigen/LU>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A small array whose filter converges in a few hundred epochs (Q_d / R_d ~ 1e-2), with full R and Q.
ArrayNoiseModel FastModel() {
  Eigen::MatrixXd R_d(3, 3), Q_d(3, 3);
  R_d << 1.0, 0.2, 0.0,
         0.2, 2.0, 0.3,
         0.0, 0.3, 0.5;
  Q_d << 0.02, 0.005, -0.004,
         0.005, 0.01, 0.002,
         -0.004, 0.002, 0.03;
  auto m = ArrayNoiseModel::FromPerSample(0.01, R_d, Q_d);
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  return *m;
}

std::unique_ptr<KalmanFuser> MakeKf(const ArrayNoiseModel& model, double q_w, bool steady) {
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_q_w_rad2_per_s3 = q_w;
  opt.kalman_steady_state = steady;
  auto f = KalmanFuser::Create(opt, model);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? std::move(*f) : nullptr;
}

// The gain of the time-varying filter (Joseph form, data independent) converges to the closed form.
TEST(KalmanFuserTest, TimeVaryingGainConvergesToClosedForm) {
  const ArrayNoiseModel model = FastModel();
  for (double q_w : {0.1, 10.0, 1e4}) {
    auto kf = MakeKf(model, q_w, false);
    ASSERT_NE(kf, nullptr);
    const double T = model.sample_period_s();
    for (int k = 0; k < 5000; ++k) ASSERT_TRUE(kf->Update(k * T, Eigen::VectorXd::Zero(3)).ok());
    EXPECT_EIGEN_NEAR(kf->LastGain(), kf->full_steady_state().gain, 1e-6, 1e-9) << "q_w = " << q_w;
    // Posterior covariance of z = H x against the closed form.
    Eigen::MatrixXd H(3, 4);
    H << Eigen::VectorXd::Ones(3), Eigen::MatrixXd::Identity(3, 3);
    EXPECT_EIGEN_NEAR(H * kf->covariance() * H.transpose(), kf->full_steady_state().z_covariance, 1e-6, 1e-12);
  }
}

// MATH.md §7 (derived): the error of w is a random walk of PSD (1/q_w + 1'Q^-1 1)^-1 -> OLC's drift.
TEST(KalmanFuserTest, PredictedDriftMatchesDerivedFormula) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double olc = *model.DriftBound();
  for (double q_w : {1e-15, 1e-13, 1e-10, 1e-3}) {
    auto kf = MakeKf(model, q_w, false);
    ASSERT_NE(kf, nullptr);
    const double expect = 1.0 / (1.0 / q_w + 1.0 / olc);
    EXPECT_NEAR(kf->Predicted().rrw_psd_rad2_per_s3, expect, 1e-8 * expect) << q_w;
    // dc weights are proportional to OLC's (sum q_w s / (1 + q_w s)).
    const double sum = q_w / olc / (1.0 + q_w / olc);
    EXPECT_NEAR(kf->full_steady_state().dc_weights.sum(), sum, 1e-9);
  }
  // Large q_w: the Nyquist-level ARW tends to the bound 1/(1'R^-1 1).
  auto kf = MakeKf(model, 0.0, false);
  const double bound = *model.ArwBound();
  EXPECT_NEAR(kf->Predicted().arw_psd_rad2_per_s, bound, 1e-3 * bound);
  EXPECT_NEAR(kf->q_w_rad2_per_s3(), DefaultKalmanQw(model), 0.0);
}

// Dropping rows: with gyro 1 missing the update equals a filter built on the remaining rows.
// Oracle 1 (one epoch): the textbook Kalman step on the filter's own prior, computed here with dense
// matrices: P- = P + blkdiag(q_w dt, Q dt), K = P- H_S' (H_S P- H_S' + R_SS/T)^-1, x+ = x + K (y_S - H_S x).
// Oracle 2 (a whole stream): gyro 1 missing from the first epoch on. The prediction and the update of
// the marginal of (w, b_0, b_2) involve only that marginal (the random walk of b_1 and its row are
// absent), so the full filter must give the outputs of a KalmanFuser built on Subset({0, 2}) with the
// same q_w and priors. Both are floating-point reorderings of one computation: 1e-9 relative.
TEST(KalmanFuserTest, MissingGyroDropsRow) {
  const ArrayNoiseModel model = FastModel();
  const double T = model.sample_period_s();
  const double q_w = 1.0;
  for (bool steady : {false, true}) {
    auto kf = MakeKf(model, q_w, steady);
    Eigen::VectorXd y(3);
    y << 0.1, kNaN, -0.05;
    auto r0 = kf->Update(0.0, y);
    ASSERT_TRUE(r0.ok());
    EXPECT_EQ(r0->gyros_used_mask, 0b101u);
    EXPECT_EQ(r0->status, FuseStatus::kSubset);
    EXPECT_TRUE(std::isfinite(r0->rate_rad_s));
    // A few full epochs, then the dense one-epoch oracle with gyro 1 missing.
    for (int k = 1; k <= 5; ++k) {
      y << 0.1 * k, -0.02 * k, 0.03;
      ASSERT_TRUE(kf->Update(k * T, y).ok());
    }
    if (!steady) {
      const Eigen::VectorXd x = kf->state();
      Eigen::MatrixXd P = kf->covariance();
      P(0, 0) += q_w * T;
      P.bottomRightCorner(3, 3) += model.Q_rad2_per_s3() * T;
      Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, 4);
      H << 1, 1, 0, 0,
           1, 0, 0, 1;
      Eigen::MatrixXd Rs(2, 2);
      const Eigen::MatrixXd Rd = model.R_per_sample();
      Rs << Rd(0, 0), Rd(0, 2), Rd(2, 0), Rd(2, 2);
      Eigen::Vector2d ys(0.4, -0.1);
      const Eigen::MatrixXd S = H * P * H.transpose() + Rs;
      const Eigen::MatrixXd K = P * H.transpose() * S.inverse();  // explicit inverse: an independent route
      const Eigen::VectorXd x_expect = x + K * (ys - H * x);
      const Eigen::MatrixXd I_KH = Eigen::MatrixXd::Identity(4, 4) - K * H;
      const Eigen::MatrixXd P_expect = I_KH * P;
      y << ys(0), kNaN, ys(1);
      auto r = kf->Update(6 * T, y);
      ASSERT_TRUE(r.ok());
      EXPECT_EIGEN_NEAR(kf->state(), x_expect, 1e-9, 1e-15);
      EXPECT_EIGEN_NEAR(kf->covariance(), P_expect, 1e-8, 1e-15 * P_expect.cwiseAbs().maxCoeff());
      EXPECT_NEAR(r->rate_rad_s, x_expect(0), 1e-9 * std::abs(x_expect(0)) + 1e-15);
      EXPECT_NEAR(r->variance_rad2_per_s2, P_expect(0, 0), 1e-8 * P_expect(0, 0));
    }
    y.setConstant(kNaN);
    auto r1 = kf->Update(0.1, y);
    ASSERT_TRUE(r1.ok());
    EXPECT_EQ(r1->status, FuseStatus::kNoGyros);
    EXPECT_TRUE(std::isnan(r1->rate_rad_s));
    y << 0.1, 0.2, 0.3;
    auto r2 = kf->Update(0.11, y);
    ASSERT_TRUE(r2.ok());
    EXPECT_EQ(r2->status, FuseStatus::kAllGyros);
    EXPECT_EQ(kf->epochs_without_gyros(), 1);
  }
}

TEST(KalmanFuserTest, PersistentDropoutEqualsFilterOnSubsetModel) {
  const ArrayNoiseModel model = FastModel();
  auto sub = model.Subset({0, 2});
  ASSERT_TRUE(sub.ok());
  const double T = model.sample_period_s();
  for (bool steady : {false, true}) {
    FuserOptions opt;
    opt.kind = FuserKind::kKalman;
    opt.kalman_q_w_rad2_per_s3 = 1.0;
    opt.kalman_steady_state = steady;
    opt.initial_rate_std_rad_s = 3.0;    // explicit: the defaults depend on the gyros in the model
    opt.initial_bias_std_rad_s = 0.05;
    auto full = KalmanFuser::Create(opt, model);
    auto part = KalmanFuser::Create(opt, *sub);
    ASSERT_TRUE(full.ok() && part.ok());
    SimulatorOptions so;
    so.seed = 5;
    auto sim = ArraySimulator::Create(model, so);
    ASSERT_TRUE(sim.ok());
    const Eigen::Index n = 20000;
    Eigen::MatrixXd y(3, n);
    sim->Generate(y);
    Eigen::MatrixXd y_sub(2, n);
    y_sub.row(0) = y.row(0);
    y_sub.row(1) = y.row(2);
    y.row(1).setConstant(kNaN);
    FuseBatch a, b;
    ASSERT_TRUE((*full)->UpdateBatch(0.0, y, &a).ok());
    ASSERT_TRUE((*part)->UpdateBatch(0.0, y_sub, &b).ok());
    double max_rate = 0.0, max_var = 0.0;
    for (Eigen::Index k = 0; k < n; ++k) {
      ASSERT_EQ(a.status[k], FuseStatus::kSubset) << k;
      ASSERT_EQ(a.gyros_used_mask[k], 0b101u);
      max_rate = std::max(max_rate, std::abs(a.rate_rad_s(k) - b.rate_rad_s(k)));
      max_var = std::max(max_var, std::abs(a.variance_rad2_per_s2(k) / b.variance_rad2_per_s2(k) - 1.0));
    }
    const double scale = b.rate_rad_s.cwiseAbs().maxCoeff();
    std::cout << (steady ? "steady" : "time-varying") << ": max |rate diff| / max |rate| = " << max_rate / scale
              << ", max relative variance diff " << max_var << "\n";
    EXPECT_LE(max_rate, 1e-9 * scale) << (steady ? "steady" : "time-varying");
    EXPECT_LE(max_var, 1e-9) << (steady ? "steady" : "time-varying");
    if (steady) {
      // The subset's steady state the full filter uses is the subset filter's own.
      EXPECT_EIGEN_NEAR((*full)->PredictedForSubset(0b101u)->arw_psd_rad2_per_s * Eigen::MatrixXd::Ones(1, 1),
                        (*part)->Predicted().arw_psd_rad2_per_s * Eigen::MatrixXd::Ones(1, 1), 1e-9, 0.0);
    }
  }
  (void)T;
}

TEST(KalmanFuserTest, SteadyStateModeMatchesTimeVaryingAfterConvergence) {
  const ArrayNoiseModel model = FastModel();
  auto tv = MakeKf(model, 1.0, false);
  auto ss = MakeKf(model, 1.0, true);
  Eigen::VectorXd y(3);
  double max_diff = 0.0;
  for (int k = 0; k < 20000; ++k) {
    y << std::sin(0.001 * k), std::cos(0.002 * k), 0.01 * std::sin(0.3 * k);
    auto a = tv->Update(k * 0.01, y);
    auto b = ss->Update(k * 0.01, y);
    ASSERT_TRUE(a.ok() && b.ok());
    if (k > 15000) max_diff = std::max(max_diff, std::abs(a->rate_rad_s - b->rate_rad_s));
  }
  // Same input, same converged gain: the outputs differ only by the (decaying) transient.
  EXPECT_LT(max_diff, 1e-6);
}

TEST(KalmanFuserTest, RejectsUnsuitableModels) {
  Eigen::MatrixXd R = Eigen::MatrixXd::Identity(2, 2), Q(2, 2);
  R(1, 1) = 0.0;
  Q << 1.0, 0.0, 0.0, 1.0;
  auto m = ArrayNoiseModel::Create(1.0, R, Q);
  ASSERT_TRUE(m.ok());
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_q_w_rad2_per_s3 = 1.0;
  auto f = MakeFuser(opt, *m);
  EXPECT_EQ(f.status().code(), StatusCode::kFailedPrecondition);
  Q << 1.0, 2.0, 2.0, 1.0;   // indefinite
  auto bad = ArrayNoiseModel::CreateUnchecked(1.0, Eigen::MatrixXd::Identity(2, 2), Q);
  ASSERT_TRUE(bad.ok());
  EXPECT_EQ(MakeFuser(opt, *bad).status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace vgyro

namespace vgyro {
namespace {

// The reference array at the default (large) q_w: the rank-one rate term dominates the process noise
// by ~1e11, the hard case for the closed form. Its gain must still agree with the Riccati recursion.
TEST(KalmanFuserTest, ClosedFormAccurateOnReferenceArray) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  auto kf = MakeKf(model, 0.0, false);
  ASSERT_NE(kf, nullptr);
  const KalmanSteadyState& ss = kf->full_steady_state();
  ASSERT_GT(ss.convergence_epochs, 1000);
  ASSERT_LT(ss.convergence_epochs, kMaxKalmanWarmupEpochs);
  for (std::int64_t k = 0; k < ss.convergence_epochs; ++k) {
    ASSERT_TRUE(kf->Update(static_cast<double>(k), Eigen::VectorXd::Zero(6)).ok());
  }
  const Eigen::MatrixXd K = kf->LastGain();
  const double scale = ss.gain.cwiseAbs().maxCoeff();
  std::cout << "convergence epochs " << ss.convergence_epochs << ", max |K_tv - K_ss| / max|K| = "
            << (K - ss.gain).cwiseAbs().maxCoeff() / scale << "\n";
  EXPECT_EIGEN_NEAR(K, ss.gain, 0.0, 1e-6 * scale);
}

}  // namespace
}  // namespace vgyro

// ---- Gauss-Markov states (issue 12 item 4) ----
namespace vgyro {
namespace {

// FastModel with first-order Gauss-Markov terms on gyros 0 and 2 (tc = 50 and 20 samples).
ArrayNoiseModel FastGaussMarkovModel() {
  ArrayNoiseModel m = FastModel();
  std::vector<ExtraNoiseTerms> t(3);
  t[0].gauss_markov_sigma_rad_s = 0.8;
  t[0].gauss_markov_tau_s = 0.5;
  t[2].gauss_markov_sigma_rad_s = 0.4;
  t[2].gauss_markov_tau_s = 0.2;
  m.set_extra_terms(t);
  return m;
}

std::unique_ptr<KalmanFuser> MakeKfGm(const ArrayNoiseModel& model, double q_w, bool steady, KalmanGaussMarkov gm) {
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_q_w_rad2_per_s3 = q_w;
  opt.kalman_steady_state = steady;
  opt.kalman_gauss_markov = gm;
  auto f = KalmanFuser::Create(opt, model);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? std::move(*f) : nullptr;
}

TEST(KalmanGaussMarkovTest, OptionsAndStateLayout) {
  EXPECT_STREQ(KalmanGaussMarkovName(KalmanGaussMarkov::kStates), "states");
  EXPECT_EQ(*ParseKalmanGaussMarkov("off"), KalmanGaussMarkov::kOff);
  EXPECT_EQ(ParseKalmanGaussMarkov("on").status().code(), StatusCode::kInvalidArgument);
  const ArrayNoiseModel model = FastGaussMarkovModel();
  EXPECT_EQ(KalmanGaussMarkovGyros(model, KalmanGaussMarkov::kStates), (std::vector<int>{0, 2}));
  EXPECT_TRUE(KalmanGaussMarkovGyros(model, KalmanGaussMarkov::kOff).empty());
  EXPECT_TRUE(KalmanGaussMarkovGyros(FastModel(), KalmanGaussMarkov::kStates).empty());
  auto kf = MakeKfGm(model, 1.0, false, KalmanGaussMarkov::kStates);
  ASSERT_NE(kf, nullptr);
  EXPECT_EQ(kf->state().size(), 6);
  EXPECT_EQ(kf->full_steady_state().gain.rows(), 6);
  EXPECT_NE(kf->Describe().find("Gauss-Markov states for g0, g2"), std::string::npos) << kf->Describe();
  auto off = MakeKfGm(model, 1.0, false, KalmanGaussMarkov::kOff);
  EXPECT_EQ(off->state().size(), 4);
  EXPECT_NE(off->Describe().find("Gauss-Markov terms ignored"), std::string::npos) << off->Describe();
}

// kOff on a model with Gauss-Markov terms, and kStates on a model without, are the plain filter exactly.
TEST(KalmanGaussMarkovTest, PlainFilterBitForBitWithoutStates) {
  const ArrayNoiseModel gm = FastGaussMarkovModel();
  const ArrayNoiseModel plain = FastModel();
  SimulatorOptions so;
  so.seed = 11;
  auto sim = ArraySimulator::Create(gm, so);
  ASSERT_TRUE(sim.ok());
  Eigen::MatrixXd y(3, 3000);
  sim->Generate(y);
  y(1, 100) = kNaN;
  for (bool steady : {false, true}) {
    auto a = MakeKfGm(gm, 1.0, steady, KalmanGaussMarkov::kOff);
    auto b = MakeKfGm(plain, 1.0, steady, KalmanGaussMarkov::kStates);
    FuseBatch oa, ob;
    ASSERT_TRUE(a->UpdateBatch(0.0, y, &oa).ok());
    ASSERT_TRUE(b->UpdateBatch(0.0, y, &ob).ok());
    for (Eigen::Index k = 0; k < y.cols(); ++k) {
      ASSERT_EQ(oa.rate_rad_s(k), ob.rate_rad_s(k)) << k;
      ASSERT_EQ(oa.variance_rad2_per_s2(k), ob.variance_rad2_per_s2(k)) << k;
    }
  }
}

// The time-varying filter with Gauss-Markov states (Joseph form) converges to the numerical steady state.
TEST(KalmanGaussMarkovTest, TimeVaryingGainConvergesToNumericalSteadyState) {
  const ArrayNoiseModel model = FastGaussMarkovModel();
  for (double q_w : {0.1, 10.0, 1e4}) {
    auto kf = MakeKfGm(model, q_w, false, KalmanGaussMarkov::kStates);
    ASSERT_NE(kf, nullptr);
    const KalmanSteadyState& ss = kf->full_steady_state();
    EXPECT_GT(ss.doubling_iterations, 0);
    ASSERT_LT(ss.convergence_epochs, 100000);
    const double T = model.sample_period_s();
    const std::int64_t n = std::max<std::int64_t>(5000, 2 * ss.convergence_epochs);
    for (std::int64_t k = 0; k < n; ++k) ASSERT_TRUE(kf->Update(k * T, Eigen::VectorXd::Zero(3)).ok());
    const double scale = ss.gain.cwiseAbs().maxCoeff();
    std::cout << "q_w " << q_w << ": doubling steps " << ss.doubling_iterations << ", convergence epochs "
              << ss.convergence_epochs << ", max |K_tv - K_ss| / max |K| = "
              << (kf->LastGain() - ss.gain).cwiseAbs().maxCoeff() / scale << "\n";
    EXPECT_EIGEN_NEAR(kf->LastGain(), ss.gain, 0.0, 1e-7 * scale) << "q_w = " << q_w;
    Eigen::MatrixXd H(3, 6);
    H << Eigen::VectorXd::Ones(3), Eigen::MatrixXd::Identity(3, 3), Eigen::MatrixXd::Zero(3, 2);
    EXPECT_EIGEN_NEAR(H * kf->covariance() * H.transpose(), ss.z_covariance, 1e-6, 1e-12);
  }
}

// Numerical DARE on the reference array (q_w T = 1e4 R_d: the hard case) against the Riccati recursion.
TEST(KalmanGaussMarkovTest, NumericalSteadyStateOnReferenceArray) {
  ArrayNoiseModel model = ReferenceSixGyroModel();
  std::vector<ExtraNoiseTerms> t(6);
  const double s0 = std::sqrt(model.R_per_sample()(1, 1));
  t[1].gauss_markov_sigma_rad_s = 0.3 * s0;
  t[1].gauss_markov_tau_s = 200.0;
  t[4].gauss_markov_sigma_rad_s = 0.2 * s0;
  t[4].gauss_markov_tau_s = 50.0;
  model.set_extra_terms(t);
  auto kf = MakeKfGm(model, 0.0, false, KalmanGaussMarkov::kStates);
  ASSERT_NE(kf, nullptr);
  const KalmanSteadyState& ss = kf->full_steady_state();
  ASSERT_LT(ss.convergence_epochs, kMaxKalmanWarmupEpochs);
  for (std::int64_t k = 0; k < ss.convergence_epochs; ++k) {
    ASSERT_TRUE(kf->Update(static_cast<double>(k), Eigen::VectorXd::Zero(6)).ok());
  }
  const double scale = ss.gain.cwiseAbs().maxCoeff();
  std::cout << "doubling steps " << ss.doubling_iterations << ", convergence epochs " << ss.convergence_epochs
            << ", max |K_tv - K_ss| / max|K| = " << (kf->LastGain() - ss.gain).cwiseAbs().maxCoeff() / scale << "\n";
  EXPECT_EIGEN_NEAR(kf->LastGain(), ss.gain, 0.0, 1e-6 * scale);
  // The drift of the output does not depend on the Gauss-Markov states.
  auto plain = MakeKfGm(model, 0.0, false, KalmanGaussMarkov::kOff);
  EXPECT_NEAR(kf->Predicted().rrw_psd_rad2_per_s3, plain->Predicted().rrw_psd_rad2_per_s3,
              1e-9 * plain->Predicted().rrw_psd_rad2_per_s3);
}

// A vanishing Gauss-Markov term: the numerical steady state tends to the closed form of the plain filter.
TEST(KalmanGaussMarkovTest, VanishingTermGivesClosedForm) {
  ArrayNoiseModel model = FastModel();
  std::vector<ExtraNoiseTerms> t(3);
  t[1].gauss_markov_sigma_rad_s = 1e-9;
  t[1].gauss_markov_tau_s = 0.3;
  model.set_extra_terms(t);
  for (double q_w : {0.1, 1e4}) {
    auto gm = MakeKfGm(model, q_w, false, KalmanGaussMarkov::kStates);
    auto plain = MakeKfGm(model, q_w, false, KalmanGaussMarkov::kOff);
    const KalmanSteadyState& a = gm->full_steady_state();
    const KalmanSteadyState& b = plain->full_steady_state();
    EXPECT_EIGEN_NEAR(a.gain.topRows(4), b.gain, 1e-7, 1e-12);
    EXPECT_EIGEN_NEAR(a.z_covariance, b.z_covariance, 1e-7, 1e-14);
    EXPECT_NEAR(a.noise.arw_psd_rad2_per_s, b.noise.arw_psd_rad2_per_s, 1e-7 * b.noise.arw_psd_rad2_per_s);
    // The slowest pole is the (unobserved) c's own decay phi = e^(-T/tc) when that is slower.
    const double T = model.sample_period_s();
    const double c_pole = T / (1.0 - std::exp(-T / 0.3));
    const double expect = std::max(b.slowest_time_constant_s, c_pole);
    EXPECT_NEAR(a.slowest_time_constant_s, expect, 1e-5 * expect);
  }
}

// Steady-state mode with Gauss-Markov states: after the warm-up it uses the numerical gain and follows
// the time-varying filter; a missing gyro uses that subset's steady state.
TEST(KalmanGaussMarkovTest, SteadyStateModeMatchesTimeVarying) {
  const ArrayNoiseModel model = FastGaussMarkovModel();
  auto tv = MakeKfGm(model, 1.0, false, KalmanGaussMarkov::kStates);
  auto ss = MakeKfGm(model, 1.0, true, KalmanGaussMarkov::kStates);
  SimulatorOptions so;
  so.seed = 12;
  auto sim = ArraySimulator::Create(model, so);
  ASSERT_TRUE(sim.ok());
  Eigen::MatrixXd y(3, 20000);
  sim->Generate(y);
  double max_diff = 0.0, scale = 0.0;
  for (Eigen::Index k = 0; k < y.cols(); ++k) {
    auto a = tv->Update(k * 0.01, y.col(k));
    auto b = ss->Update(k * 0.01, y.col(k));
    ASSERT_TRUE(a.ok() && b.ok());
    if (k > 15000) {
      max_diff = std::max(max_diff, std::abs(a->rate_rad_s - b->rate_rad_s));
      scale = std::max(scale, std::abs(a->rate_rad_s));
    }
  }
  EXPECT_TRUE(ss->using_steady_gain());
  std::cout << "max |tv - ss| " << max_diff << " (max |rate| " << scale << ")\n";
  EXPECT_LT(max_diff, 1e-6 * scale);
  // A subset steady state with one Gauss-Markov gyro missing.
  auto sub = SolveKalmanSteadyState(model, 1.0, {1, 2});
  ASSERT_TRUE(sub.ok()) << sub.status().ToString();
  EXPECT_EQ(sub->gm_gyros, (std::vector<int>{2}));
  EXPECT_EQ(sub->gain.rows(), 6);
  EXPECT_EQ(sub->gain.row(4).cwiseAbs().maxCoeff(), 0.0);   // gyro 0's c: not measured
  EXPECT_GT(sub->gain.row(5).cwiseAbs().maxCoeff(), 0.0);
}

}  // namespace
}  // namespace vgyro
