// One conformance suite that every fuser passes (value-parameterized over the fuser kinds and the
// Kalman filter's two modes): the contract of fuser.h, checked the same way for each.
//   - batch and per-epoch updates give the same outputs;
//   - Reset() returns to the state right after construction (same outputs again, counters cleared);
//   - bad input (wrong size, +-Inf, non-increasing time) is refused and leaves the fuser unchanged;
//   - an epoch without gyros gives NaN / kNoGyros and the stream continues;
//   - a noise-free constant rate is reproduced (every combiner has 1'c = 1);
//   - Predicted() and PredictedForSubset() against an independent computation;
//   - FuserOptions::initial_bias_std_rad_s / initial_rate_std_rad_s enter the first epoch's variance as
//     the formulas of fuser.h say (computed here from the weights or a dense Kalman step);
//   - FuserOptions::max_cached_subsets only bounds the cache: the outputs do not depend on it.
// The model: a small full-R, full-Q array whose Kalman filter converges in a few hundred epochs.
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/LU>
#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/filters/static_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

ArrayNoiseModel SmallModel() {
  Eigen::MatrixXd R_d(3, 3), Q_d(3, 3);
  R_d << 1.0, 0.2, 0.0,
         0.2, 2.0, 0.3,
         0.0, 0.3, 0.5;
  Q_d << 0.02, 0.005, -0.004,
         0.005, 0.01, 0.002,
         -0.004, 0.002, 0.03;
  auto m = ArrayNoiseModel::FromPerSample(0.01, 1e-4 * R_d, 1e-8 * Q_d);
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  return *m;
}

struct FuserCase {
  std::string label;
  FuserKind kind;
  bool steady = false;
};

std::string CaseName(const ::testing::TestParamInfo<FuserCase>& info) { return info.param.label; }

class FuserConformance : public ::testing::TestWithParam<FuserCase> {
 protected:
  FuserOptions Options() const {
    FuserOptions opt;
    opt.kind = GetParam().kind;
    opt.kalman_steady_state = GetParam().steady;
    opt.pinv_drop = 1;
    opt.regularization = 0.05;
    return opt;
  }
  std::unique_ptr<Fuser> Make(const FuserOptions& opt) const {
    auto f = MakeFuser(opt, model_);
    EXPECT_TRUE(f.ok()) << f.status().ToString();
    return f.ok() ? std::move(*f) : nullptr;
  }
  // n epochs of the simulated array (seed fixed) with a few dropouts and one empty epoch.
  Eigen::MatrixXd Record(Eigen::Index n) const {
    SimulatorOptions so;
    so.seed = 11;
    so.profile.kind = RateProfile::Kind::kSinusoid;
    so.profile.amplitude_rad_s = 0.1;
    so.profile.frequency_hz = 0.5;
    auto sim = ArraySimulator::Create(model_, so);
    EXPECT_TRUE(sim.ok());
    Eigen::MatrixXd y(3, n);
    sim->Generate(y);
    for (Eigen::Index k = n / 4; k < n / 2; k += 7) y(1, k) = kNaN;
    for (Eigen::Index k = n / 3; k < n / 2; k += 11) y(0, k) = kNaN;
    y.col(n / 2).setConstant(kNaN);
    return y;
  }
  ArrayNoiseModel model_ = SmallModel();
};

// A Kalman filter in steady-state mode switches gain after its warm-up, so the records below are
// longer than that (KalmanSteadyState::convergence_epochs, a few hundred epochs here).
constexpr Eigen::Index kEpochs = 3000;

TEST_P(FuserConformance, BatchEqualsPerEpochUpdates) {
  const Eigen::MatrixXd y = Record(kEpochs);
  auto a = Make(Options());
  auto b = Make(Options());
  ASSERT_TRUE(a && b);
  FuseBatch batch;
  ASSERT_TRUE(a->UpdateBatch(0.0, y, &batch).ok());
  ASSERT_EQ(batch.size(), kEpochs);
  const double T = model_.sample_period_s();
  for (Eigen::Index k = 0; k < kEpochs; ++k) {
    auto r = b->Update(static_cast<double>(k) * T, y.col(k));
    ASSERT_TRUE(r.ok());
    const FuseResult e = batch.At(k);
    ASSERT_EQ(r->status, e.status) << k;
    ASSERT_EQ(r->gyros_used_mask, e.gyros_used_mask) << k;
    if (r->status == FuseStatus::kNoGyros) {
      ASSERT_TRUE(std::isnan(e.rate_rad_s));
      continue;
    }
    // Same arithmetic up to the order of a few sums: 1e-12 of the signal level (0.1 rad/s).
    ASSERT_NEAR(r->rate_rad_s, e.rate_rad_s, 1e-13) << k;
    ASSERT_NEAR(r->variance_rad2_per_s2, e.variance_rad2_per_s2, 1e-12 * e.variance_rad2_per_s2) << k;
  }
  EXPECT_EQ(a->epochs(), kEpochs);
  EXPECT_EQ(a->epochs_without_gyros(), 1);
  EXPECT_EQ(b->epochs_without_gyros(), 1);
}

TEST_P(FuserConformance, ResetReturnsToTheFreshState) {
  const Eigen::MatrixXd y = Record(kEpochs);
  auto f = Make(Options());
  ASSERT_TRUE(f);
  FuseBatch first, again;
  ASSERT_TRUE(f->UpdateBatch(0.0, y, &first).ok());
  f->Reset();
  EXPECT_EQ(f->epochs(), 0);
  EXPECT_EQ(f->epochs_without_gyros(), 0);
  // Times may start anywhere again after a reset (the next epoch is a first epoch).
  ASSERT_TRUE(f->UpdateBatch(0.0, y, &again).ok());
  for (Eigen::Index k = 0; k < kEpochs; ++k) {
    if (first.status[k] == FuseStatus::kNoGyros) continue;
    ASSERT_EQ(first.rate_rad_s(k), again.rate_rad_s(k)) << k;
    ASSERT_EQ(first.variance_rad2_per_s2(k), again.variance_rad2_per_s2(k)) << k;
  }
  EXPECT_EQ(f->epochs(), kEpochs);
}

TEST_P(FuserConformance, BadInputIsRefusedAndChangesNothing) {
  const Eigen::MatrixXd y = Record(200);
  auto clean = Make(Options());
  auto f = Make(Options());
  ASSERT_TRUE(clean && f);
  const double T = model_.sample_period_s();
  for (Eigen::Index k = 0; k < 200; ++k) {
    const double t = static_cast<double>(k) * T;
    if (k == 50) {
      EXPECT_EQ(f->Update(t, Eigen::VectorXd::Zero(2)).status().code(), StatusCode::kInvalidArgument);
      Eigen::VectorXd inf = y.col(k);
      inf(2) = std::numeric_limits<double>::infinity();
      EXPECT_EQ(f->Update(t, inf).status().code(), StatusCode::kInvalidArgument);
      EXPECT_EQ(f->Update(t - T, y.col(k)).status().code(), StatusCode::kInvalidArgument);   // not increasing
      EXPECT_EQ(f->Update(std::numeric_limits<double>::quiet_NaN(), y.col(k)).status().code(),
                StatusCode::kInvalidArgument);
      FuseBatch out;
      Eigen::MatrixXd bad = y.middleCols(k, 3);
      bad(0, 2) = -std::numeric_limits<double>::infinity();
      EXPECT_EQ(f->UpdateBatch(t, bad, &out).code(), StatusCode::kInvalidArgument);
      EXPECT_EQ(f->epochs(), 50);
    }
    auto a = clean->Update(t, y.col(k));
    auto b = f->Update(t, y.col(k));
    ASSERT_TRUE(a.ok() && b.ok());
    if (a->status == FuseStatus::kNoGyros) continue;
    ASSERT_EQ(a->rate_rad_s, b->rate_rad_s) << k;
    ASSERT_EQ(a->variance_rad2_per_s2, b->variance_rad2_per_s2) << k;
  }
}

TEST_P(FuserConformance, EpochWithoutGyrosIsNaNAndTheStreamContinues) {
  auto f = Make(Options());
  ASSERT_TRUE(f);
  const double T = model_.sample_period_s();
  ASSERT_TRUE(f->Update(0.0, Eigen::Vector3d(0.1, 0.1, 0.1)).ok());
  auto r = f->Update(T, Eigen::Vector3d(kNaN, kNaN, kNaN));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, FuseStatus::kNoGyros);
  EXPECT_TRUE(std::isnan(r->rate_rad_s));
  EXPECT_TRUE(std::isnan(r->variance_rad2_per_s2));
  EXPECT_EQ(r->gyros_used_mask, 0u);
  EXPECT_EQ(r->gyros_used, 0);
  r = f->Update(2 * T, Eigen::Vector3d(0.1, kNaN, 0.1));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, FuseStatus::kSubset);
  EXPECT_EQ(r->gyros_used_mask, 0b101u);
  EXPECT_EQ(r->gyros_used, 2);
  EXPECT_TRUE(std::isfinite(r->rate_rad_s));
  EXPECT_EQ(f->epochs(), 3);
  EXPECT_EQ(f->epochs_without_gyros(), 1);
}

// y_k = w 1 exactly (no noise, zero biases): a static combiner returns w to rounding (1'c = 1); the
// Kalman filter's first estimate is the prior-weighted w P_ww/(P_ww + ...), within (R_d / P0_ww)
// ~ 1e-6 relative of w at the default prior (1e3 sqrt(max R_d)), and converges to w.
TEST_P(FuserConformance, NoiseFreeConstantRateIsReproduced) {
  auto f = Make(Options());
  ASSERT_TRUE(f);
  const double w = 0.3;
  const double T = model_.sample_period_s();
  const bool kalman = GetParam().kind == FuserKind::kKalman;
  for (int k = 0; k < 2000; ++k) {
    auto r = f->Update(k * T, Eigen::Vector3d::Constant(w));
    ASSERT_TRUE(r.ok());
    if (!kalman || k >= 1000) {
      ASSERT_NEAR(r->rate_rad_s, w, 1e-12) << k;
    }
    if (kalman && k == 0) {
      ASSERT_NEAR(r->rate_rad_s, w, 1e-6 * w);
    }
  }
  auto r = f->Update(2000 * T, Eigen::Vector3d(kNaN, w, w));
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->rate_rad_s, w, 1e-12);
}

// Static: c'Rc and c'Qc from weights() (and from SubsetWeights for a subset). Kalman: the closed form
// rrw = (1/q_w + 1'Q_SS^-1 1)^-1 (kalman_fuser.h), with 1'Q^-1 1 from a full-pivot LU here.
TEST_P(FuserConformance, PredictedNoiseFromAnIndependentFormula) {
  auto f = Make(Options());
  ASSERT_TRUE(f);
  const Eigen::MatrixXd& R = model_.R_rad2_per_s();
  const Eigen::MatrixXd& Q = model_.Q_rad2_per_s3();
  auto full = f->PredictedForSubset(FullGyroMask(3));
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(full->arw_psd_rad2_per_s, f->Predicted().arw_psd_rad2_per_s);
  EXPECT_EQ(full->rrw_psd_rad2_per_s3, f->Predicted().rrw_psd_rad2_per_s3);
  EXPECT_EQ(f->PredictedForSubset(0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(f->PredictedForSubset(0b1000).status().code(), StatusCode::kInvalidArgument);
  const std::uint64_t sub = 0b011;
  auto ps = f->PredictedForSubset(sub);
  ASSERT_TRUE(ps.ok()) << ps.status().ToString();
  if (GetParam().kind != FuserKind::kKalman) {
    const Eigen::VectorXd& c = f->weights();
    ASSERT_EQ(c.size(), 3);
    EXPECT_NEAR(c.sum(), 1.0, 1e-14);
    EXPECT_NEAR(f->Predicted().arw_psd_rad2_per_s, c.dot(R * c), 1e-12 * c.dot(R * c));
    EXPECT_NEAR(f->Predicted().rrw_psd_rad2_per_s3, c.dot(Q * c), 1e-12 * c.dot(Q * c));
    auto cs = static_cast<StaticFuser*>(f.get())->SubsetWeights(sub);
    ASSERT_TRUE(cs.ok());
    EXPECT_EQ((*cs)(2), 0.0);
    EXPECT_NEAR(cs->sum(), 1.0, 1e-14);
    EXPECT_NEAR(ps->arw_psd_rad2_per_s, cs->dot(R * *cs), 1e-12 * cs->dot(R * *cs));
    EXPECT_NEAR(ps->rrw_psd_rad2_per_s3, cs->dot(Q * *cs), 1e-12 * cs->dot(Q * *cs));
  } else {
    auto* kf = static_cast<KalmanFuser*>(f.get());
    EXPECT_EQ(f->weights().size(), 0);
    const double q_w = kf->q_w_rad2_per_s3();
    const double s_full = Q.fullPivLu().solve(Eigen::VectorXd::Ones(3)).sum();
    const Eigen::MatrixXd Qs = Q.topLeftCorner(2, 2);
    const double s_sub = Qs.fullPivLu().solve(Eigen::VectorXd::Ones(2)).sum();
    EXPECT_NEAR(f->Predicted().rrw_psd_rad2_per_s3, 1.0 / (1.0 / q_w + s_full), 1e-8 / s_full);
    EXPECT_NEAR(ps->rrw_psd_rad2_per_s3, 1.0 / (1.0 / q_w + s_sub), 1e-8 / s_sub);
    // The Nyquist-level ARW is T a R_d a' for the Nyquist weights a = G(-1), and by Cauchy-Schwarz at
    // least (a'1)^2 / (1'R^-1 1): the bound, scaled by the filter's gain (a'1 < 1) on a rate at Nyquist.
    const Eigen::RowVectorXd& a = kf->full_steady_state().nyquist_weights;
    const double arw = f->Predicted().arw_psd_rad2_per_s;
    EXPECT_NEAR(arw, a * R * a.transpose(), 1e-12 * arw);
    const double r_bound = 1.0 / R.fullPivLu().solve(Eigen::VectorXd::Ones(3)).sum();
    EXPECT_GE(arw, a.sum() * a.sum() * r_bound * (1 - 1e-12));
    EXPECT_LE(a.sum(), 1.0);
    EXPECT_GT(a.sum(), 0.99);   // q_w T = 1e4 R_d,min: the filter passes the Nyquist rate nearly whole
  }
}

// fuser.h: a static combiner's first-epoch variance is c'(R/T + P_b0)c, P_b0 = initial_bias_std^2 I,
// and grows by c'Qc per second. The Kalman filter's first posterior variance of w is the dense update
// of the prior blkdiag(initial_rate_std^2, initial_bias_std^2 I) with H = [1 I], R_d = R/T.
TEST_P(FuserConformance, InitialStdOptionsEnterTheVariance) {
  FuserOptions opt = Options();
  opt.initial_bias_std_rad_s = 0.02;
  opt.initial_rate_std_rad_s = 0.5;
  auto f = Make(opt);
  ASSERT_TRUE(f);
  const double T = model_.sample_period_s();
  const Eigen::MatrixXd Rd = model_.R_per_sample();
  auto r0 = f->Update(0.0, Eigen::Vector3d(0.1, 0.2, 0.05));
  ASSERT_TRUE(r0.ok());
  if (GetParam().kind != FuserKind::kKalman) {
    const Eigen::VectorXd& c = f->weights();
    const double v0 = c.dot(Rd * c) + 0.02 * 0.02 * c.squaredNorm();
    EXPECT_NEAR(r0->variance_rad2_per_s2, v0, 1e-12 * v0);
    auto r1 = f->Update(10 * T, Eigen::Vector3d(0.1, 0.2, 0.05));
    ASSERT_TRUE(r1.ok());
    const double v1 = v0 + c.dot(model_.Q_rad2_per_s3() * c) * 10 * T;
    EXPECT_NEAR(r1->variance_rad2_per_s2, v1, 1e-12 * v1);
  } else {
    Eigen::MatrixXd P = Eigen::MatrixXd::Zero(4, 4);
    P(0, 0) = 0.25;
    P.diagonal().tail(3).setConstant(0.02 * 0.02);
    Eigen::MatrixXd H(3, 4);
    H << Eigen::VectorXd::Ones(3), Eigen::MatrixXd::Identity(3, 3);
    const Eigen::MatrixXd K = P * H.transpose() * (H * P * H.transpose() + Rd).inverse();
    const Eigen::MatrixXd post = (Eigen::MatrixXd::Identity(4, 4) - K * H) * P;
    EXPECT_NEAR(r0->variance_rad2_per_s2, post(0, 0), 1e-9 * post(0, 0));
    // The default prior is much wider: a different first variance (the option is used).
    auto d = Make(Options());
    auto rd = d->Update(0.0, Eigen::Vector3d(0.1, 0.2, 0.05));
    ASSERT_TRUE(rd.ok());
    EXPECT_GT(std::abs(rd->variance_rad2_per_s2 / r0->variance_rad2_per_s2 - 1.0), 1e-3);
  }
}

// Subsets cycling through more sets than the cache holds: the outputs are those of the default cache.
TEST_P(FuserConformance, CacheSizeDoesNotChangeTheOutputs) {
  Eigen::MatrixXd y = Record(kEpochs);
  for (Eigen::Index k = 0; k < kEpochs; ++k) y(k % 3, k) = kNaN;   // three subsets in turn
  FuserOptions small = Options();
  small.max_cached_subsets = 1;
  auto a = Make(Options());
  auto b = Make(small);
  ASSERT_TRUE(a && b);
  FuseBatch oa, ob;
  ASSERT_TRUE(a->UpdateBatch(0.0, y, &oa).ok());
  ASSERT_TRUE(b->UpdateBatch(0.0, y, &ob).ok());
  for (Eigen::Index k = 0; k < kEpochs; ++k) {
    if (oa.status[k] == FuseStatus::kNoGyros) continue;
    ASSERT_EQ(oa.status[k], ob.status[k]) << k;
    ASSERT_EQ(oa.rate_rad_s(k), ob.rate_rad_s(k)) << k;
    ASSERT_EQ(oa.variance_rad2_per_s2(k), ob.variance_rad2_per_s2(k)) << k;
  }
  FuserOptions bad = Options();
  bad.max_cached_subsets = 0;
  EXPECT_EQ(MakeFuser(bad, model_).status().code(), StatusCode::kInvalidArgument);
}

TEST_P(FuserConformance, NameAndKindRoundTrip) {
  auto f = Make(Options());
  ASSERT_TRUE(f);
  EXPECT_EQ(f->kind(), GetParam().kind);
  EXPECT_EQ(f->name(), FuserKindName(GetParam().kind));
  auto parsed = ParseFuserKind(f->name());
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(*parsed, GetParam().kind);
  EXPECT_EQ(f->num_gyros(), 3);
  EXPECT_EQ(f->sample_period_s(), model_.sample_period_s());
  EXPECT_NE(f->Describe().find(f->name()), std::string::npos);
}

INSTANTIATE_TEST_SUITE_P(EveryFuser, FuserConformance,
                         ::testing::Values(FuserCase{"average", FuserKind::kAverage},
                                           FuserCase{"diagonal", FuserKind::kDiagonal},
                                           FuserCase{"olc", FuserKind::kOlc},
                                           FuserCase{"olc_pinv", FuserKind::kOlcPinv},
                                           FuserCase{"olc_reg", FuserKind::kOlcRegularized},
                                           FuserCase{"kalman", FuserKind::kKalman, false},
                                           FuserCase{"kalman_ss", FuserKind::kKalman, true}),
                         CaseName);

}  // namespace
}  // namespace vgyro
