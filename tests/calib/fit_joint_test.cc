// Joint fit (fit.h): accuracy against the simulated truth, honest standard errors, identifiability,
// full R, extra terms. Fixed seeds; tolerances are multiples of the fit's own standard errors.
// With k independent-ish z-scores checked at |z| < 4, a correct fit fails with probability
// below k * 6.3e-5 (normal tail), so these tests only fail when the fit or its SEs are wrong.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "simulate_record.h"
#include "factor_array.h"
#include "test_util.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::SimulateRecord;

StatusOr<AllanCovarianceSet> Stats(const GyroRecord& rec, AllanEstimator est) {
  VGYRO_ASSIGN_OR_RETURN(auto m, MakeScales("octave", rec.num_epochs(), est));
  return ComputeAllanCovariance(rec, est, m);
}

void ExpectWithinSe(const Eigen::MatrixXd& est, const Eigen::MatrixXd& se, const Eigen::MatrixXd& truth,
                    double z, bool diagonal_only) {
  for (Eigen::Index i = 0; i < est.rows(); ++i) {
    for (Eigen::Index j = diagonal_only ? i : 0; j < (diagonal_only ? i + 1 : est.cols()); ++j) {
      ASSERT_GT(se(i, j), 0.0) << i << "," << j;
      EXPECT_LT(std::abs(est(i, j) - truth(i, j)), z * se(i, j))
          << "entry " << i << "," << j << ": " << est(i, j) << " vs " << truth(i, j) << " se " << se(i, j);
    }
  }
}

class JointFitReference : public ::testing::TestWithParam<AllanEstimator> {};

TEST_P(JointFitReference, RecoversTheSixGyroArray) {
  const ArrayNoiseModel truth = ReferenceSixGyroModel();
  const GyroRecord rec = SimulateRecord(truth, std::int64_t{1} << 19, 11);
  auto set = Stats(rec, GetParam());
  ASSERT_TRUE(set.ok()) << set.status().message();
  auto fit = FitJoint(*set, {});
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  const FitSummary& s = fit->summary;
  EXPECT_EQ(s.termination, FitTermination::kConverged) << s.BriefReport();
  EXPECT_TRUE(s.IsSolutionUsable());
  EXPECT_GT(s.reweightings, 1);
  EXPECT_EQ(s.num_residuals, 21 * static_cast<int>(set->num_scales()));
  EXPECT_EQ(s.num_parameters, 6 + 21);
  // Whitened by the exact covariance: chi2 ~ chi2(dof), sd of chi2/dof = sqrt(2/dof).
  const double dof = s.num_residuals - s.num_parameters;
  EXPECT_LT(std::abs(s.chi2_per_dof - 1.0), 5.0 * std::sqrt(2.0 / dof)) << s.BriefReport();
  // PSD by construction.
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(fit->q_d);
  EXPECT_GE(es.eigenvalues()(0), 0.0);
  ASSERT_TRUE(fit->standard_errors_available);
  ExpectWithinSe(fit->q_d, fit->q_d_stderr, truth.Q_per_sample(), 4.0, false);
  ExpectWithinSe(fit->r_d, fit->r_d_stderr, truth.R_per_sample(), 4.0, true);
  // OLC drift and its propagated SE.
  auto bound = InverseOnesQuadratic(truth.Q_per_sample());
  ASSERT_TRUE(bound.ok());
  ASSERT_GT(fit->olc_drift_d_stderr, 0.0);
  EXPECT_LT(std::abs(fit->olc_drift_d - *bound), 4.0 * fit->olc_drift_d_stderr);
  auto eff = DriftEfficiency(fit->q_d, truth.Q_per_sample());
  ASSERT_TRUE(eff.ok());
  // A gross-loss floor for one record, from a Monte-Carlo quantile (calib_montecarlo 64 19: seeds
  // 1000..1063 of this array at this N). z = log(1 - efficiency) is close to normal there: overlapping
  // mean -2.519, sd 0.659 (efficiency mean 0.901, min 0.690); non-overlapping mean -2.379, sd 0.628
  // (mean 0.887, min 0.686). The floor is the 1e-3 quantile of that model, 1 - exp(mean + 3.09 sd):
  // 0.383 and 0.355, so a correct fit fails it on one seed in a thousand. (The floors were 0.85 and
  // 0.8, set from this seed's 0.91 / 0.89: about 17 % and 11 % of seeds fall below them. Issue 4's 0.85
  // target is checked where it is meaningful, as a mean over 24 seeds: fit_joint_coverage_test.)
  std::printf("drift efficiency (%s): %.4f\n", AllanEstimatorName(GetParam()), *eff);
  EXPECT_GT(*eff, GetParam() == AllanEstimator::kOverlapping ? 0.383 : 0.355);
  EXPECT_LE(*eff, 1.0 + 1e-12);
  for (bool id : fit->q_identified) EXPECT_TRUE(id);
}

INSTANTIATE_TEST_SUITE_P(Estimators, JointFitReference,
                         ::testing::Values(AllanEstimator::kOverlapping, AllanEstimator::kNonOverlapping));

// The correlation shrinkage intensity is the estimated variance share of Q's off-diagonal entries:
// on the 6-gyro array, whose correlations the record resolves, it is small, and it falls like 1/N
// (the GLS variances do, the squared correlations do not): four times the record, a quarter of the
// intensity (checked with a factor-2 margin for the sampling spread of the estimate).
TEST(JointFit, CorrelationShrinkageVanishesAsTheRecordGrows) {
  const ArrayNoiseModel truth = ReferenceSixGyroModel();
  double alpha[2] = {0.0, 0.0};
  for (int k = 0; k < 2; ++k) {
    const GyroRecord rec = SimulateRecord(truth, std::int64_t{1} << (19 + 2 * k), 31);
    auto set = Stats(rec, AllanEstimator::kOverlapping);
    ASSERT_TRUE(set.ok()) << set.status().message();
    JointFitOptions opt;
    opt.compute_standard_errors = false;
    auto fit = FitJoint(*set, opt);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    alpha[k] = fit->q_correlation_shrinkage;
    JointFitOptions off = opt;
    off.shrink_correlations = false;
    auto raw = FitJoint(*set, off);
    ASSERT_TRUE(raw.ok()) << raw.status().message();
    // q_d = (1 - alpha) raw + alpha diag(raw).
    Eigen::MatrixXd expect = (1.0 - alpha[k]) * raw->q_d;
    expect.diagonal() = raw->q_d.diagonal();
    EXPECT_LT((fit->q_d - expect).norm(), 1e-12 * raw->q_d.norm());
  }
  std::printf("shrinkage intensity: N = 2^19 %.4f, N = 2^21 %.4f\n", alpha[0], alpha[1]);
  EXPECT_GT(alpha[0], 0.0);
  EXPECT_LT(alpha[0], 0.3);
  EXPECT_LT(alpha[1], 0.5 * alpha[0]);
}

TEST(JointFit, FullWhiteNoiseMatrix) {
  Eigen::MatrixXd R(3, 3), Q(3, 3);
  R << 4e-4, 2e-4, 0, 2e-4, 3e-4, -1e-4, 0, -1e-4, 5e-4;
  Q << 2e-8, 1e-8, 0, 1e-8, 3e-8, 0, 0, 0, 1e-8;
  auto truth = ArrayNoiseModel::Create(0.1, R, Q);
  ASSERT_TRUE(truth.ok());
  const GyroRecord rec = SimulateRecord(*truth, std::int64_t{1} << 18, 5);
  auto set = Stats(rec, AllanEstimator::kOverlapping);
  ASSERT_TRUE(set.ok());
  JointFitOptions opt;
  opt.full_r = true;
  auto fit = FitJoint(*set, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_TRUE(fit->summary.IsSolutionUsable()) << fit->summary.BriefReport();
  ExpectWithinSe(fit->r_d, fit->r_d_stderr, truth->R_per_sample(), 4.0, false);
  ExpectWithinSe(fit->q_d, fit->q_d_stderr, truth->Q_per_sample(), 4.0, true);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(fit->r_d);
  EXPECT_GT(es.eigenvalues()(0), 0.0);
}

TEST(JointFit, RateRandomWalkNotIdentifiedGivesABoundNotNaN) {
  // Gyro a: white noise only; gyro b: a drift visible well within the record.
  Eigen::MatrixXd R(2, 2), Q(2, 2);
  R << 1e-2, 0, 0, 1e-2;
  Q << 0, 0, 0, 1e-5;
  auto truth = ArrayNoiseModel::Create(1.0, R, Q, {"a", "b"});
  ASSERT_TRUE(truth.ok());
  const GyroRecord rec = SimulateRecord(*truth, std::int64_t{1} << 16, 3);
  CalibrationOptions opt;
  auto cal = CalibrateRecord(rec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->joint.has_value());
  const JointFitResult& f = *cal->joint;
  EXPECT_FALSE(f.q_identified[0]);
  EXPECT_TRUE(f.q_identified[1]);
  EXPECT_TRUE(f.q_d.allFinite());
  EXPECT_TRUE(f.q_d_stderr.allFinite());
  EXPECT_GE(f.q_d(0, 0), 0.0);
  EXPECT_TRUE(std::isfinite(f.q_d_upper_bound[0]));
  EXPECT_GT(f.q_d_upper_bound[0], 0.0);
  EXPECT_FALSE(cal->gyros[0].q_identified);
  bool said = false;
  for (const auto& n : cal->notes) said = said || n.find("gyro a: rate random walk not identified") != std::string::npos;
  EXPECT_TRUE(said);
  // With no drift anywhere the result is refused (exit 4 in the tool), with bounds in the message.
  Q(1, 1) = 0;
  auto white = ArrayNoiseModel::Create(1.0, R, Q, {"a", "b"});
  ASSERT_TRUE(white.ok());
  auto refused = CalibrateRecord(SimulateRecord(*white, 4096, 4), opt);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(refused.status().message().find("upper bounds"), std::string::npos) << refused.status().message();
}

TEST(JointFit, ExtraTermsReportBiasInstability) {
  // Per sample (T = 0.01 s): R_d = 1e-2, Q_d = 3e-11, so AV = 1e-2/m + 1e-11 m has its minimum 6.3e-7
  // at m = 3.2e4; gyro a adds a flicker floor 2 ln2/pi B^2 = 1e-6 (B = 1.5e-3 rad/s) that dominates
  // the AV over m = 1e4..1e5, well inside the record (m up to 2^19).
  Eigen::MatrixXd R = Eigen::MatrixXd::Identity(2, 2) * 1e-4, Q = Eigen::MatrixXd::Identity(2, 2) * 3e-9;
  auto truth = ArrayNoiseModel::Create(0.01, R, Q, {"a", "b"});
  ASSERT_TRUE(truth.ok());
  std::vector<ExtraNoiseTerms> terms(2);
  terms[0].bias_instability_rad_s = 1.5e-3;
  const GyroRecord rec = SimulateRecord(*truth, std::int64_t{1} << 20, 9, terms);
  auto set = Stats(rec, AllanEstimator::kOverlapping);
  ASSERT_TRUE(set.ok());
  JointFitOptions opt;
  opt.extra_terms = true;
  // The two terms this test was designed for. With every family as a candidate, a Gauss-Markov process
  // with Tc = 12 s fits this record's simulated flicker (a bank of Gauss-Markov poles) better than the flat
  // floor (likelihood ratio 25 for 3 parameters against 18 for 2) and is selected instead: a legitimate
  // choice between two terms that stand in for each other, tested in extra_terms_test.cc.
  opt.extra_term_candidates = {ExtraTermFamily::kQuantization, ExtraTermFamily::kBiasInstability};
  auto fit = FitJoint(*set, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  ASSERT_EQ(fit->terms.size(), 2u);
  ASSERT_EQ(fit->term_support.size(), 2u);
  EXPECT_TRUE(fit->term_support[0].bias_instability_supported) << fit->term_support[0].bias_instability_z;
  EXPECT_FALSE(fit->term_support[1].bias_instability_supported) << fit->term_support[1].bias_instability_z;
  EXPECT_FALSE(fit->term_support[1].quantization_supported) << fit->term_support[1].quantization_z;
  EXPECT_GT(fit->extra_terms_chi2_improvement, 0.0);
  // The selection keeps the bias-instability family (g = 2 parameters); the other families may or may
  // not be kept, and each kept family adds g parameters (g + 1 for Gauss-Markov's Tc is counted apart).
  ASSERT_EQ(fit->term_selection.size(), 4u);
  EXPECT_TRUE(fit->term_selection[static_cast<int>(ExtraTermFamily::kBiasInstability)].selected);
  int kept = 0;
  for (const auto& ts : fit->term_selection) kept += ts.selected ? 1 : 0;
  EXPECT_EQ(fit->extra_terms_dof, 2 * kept);
  // The fitted bias instability against its true value, within 4 of its reported SE; gyro b has none
  // (true 0: within 4 SE of 0 too), and neither has quantization.
  ASSERT_EQ(fit->terms_stderr.size(), 2u);
  const double b_hat = fit->terms[0].bias_instability_rad_s, b_se = fit->terms_stderr[0].bias_instability_rad_s;
  std::printf("bias instability: fitted %.4e +- %.2e rad/s, true 1.5e-3\n", b_hat, b_se);
  ASSERT_GT(b_se, 0.0);
  EXPECT_NEAR(b_hat, 1.5e-3, 4 * b_se);
  EXPECT_LT(b_se, 0.25 * 1.5e-3);   // the record resolves it (z > 4)
  EXPECT_NEAR(fit->terms[1].bias_instability_rad_s, 0.0, 4 * fit->terms_stderr[1].bias_instability_rad_s);
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(fit->terms[i].quantization_rad, 0.0, 4 * fit->terms_stderr[i].quantization_rad) << i;
  }
  // Without the terms, the bias instability leaks into gyro a's Q; with them it does not (as much).
  auto plain = FitJoint(*set, {});
  ASSERT_TRUE(plain.ok());
  const double q_true = truth->Q_per_sample()(0, 0);
  EXPECT_LT(std::abs(fit->q_d(0, 0) - q_true), std::abs(plain->q_d(0, 0) - q_true));
}

// A 12-gyro array driven by two common drift factors plus small individual drifts (MATH.md §3's
// example, smaller): at N = 2^20 the record resolves the common-factor directions of Q but not all
// of the small individual ones, so the unconstrained GLS estimate is indefinite there. The least-
// squares point on the PSD cone is then singular and its OLC weights load on a direction whose drift
// the data does not show; the fit must instead report a positive definite Q (posterior mean of the
// unresolved eigenvalues) and say how many directions were unresolved.
TEST(JointFit, UnresolvedDirectionsOfACorrelatedArrayDoNotCollapseTheWeights) {
  const ArrayNoiseModel truth = TwoFactorArray(12).Model();
  const GyroRecord rec = SimulateRecord(truth, std::int64_t{1} << 20, 21);
  auto set = Stats(rec, AllanEstimator::kOverlapping);
  ASSERT_TRUE(set.ok()) << set.status().message();
  JointFitOptions opt;
  opt.compute_standard_errors = false;
  auto fit = FitJoint(*set, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  JointFitOptions plain_opt = opt;
  plain_opt.lift_unresolved = false;  // the least-squares point on the cone, weights there too
  plain_opt.shrink_correlations = false;
  auto plain = FitJoint(*set, plain_opt);
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  JointFitOptions lift_opt = opt;
  lift_opt.shrink_correlations = false;  // the lift alone
  auto lift = FitJoint(*set, lift_opt);
  ASSERT_TRUE(lift.ok()) << lift.status().message();

  EXPECT_GT(fit->q_unresolved_directions, 0);
  EXPECT_LT(fit->q_unresolved_directions, 12);
  bool noted = false;
  for (const auto& n : fit->notes) noted = noted || n.find("not resolved") != std::string::npos;
  EXPECT_TRUE(noted);
  // The lifted Q: positive definite, its unresolved eigenvalues not pinned at 0 (the cone fit's are).
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> lifted(lift->q_d, truth.Q_per_sample());
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> cone(plain->q_d, truth.Q_per_sample());
  EXPECT_GT(lifted.eigenvalues().minCoeff(), 1e-3);
  EXPECT_LT(cone.eigenvalues().minCoeff(), 1e-6);
  // The default then shrinks the correlations (the record does not resolve them: a sizeable
  // intensity) and keeps the diagonal.
  EXPECT_GT(fit->q_correlation_shrinkage, 0.05);
  EXPECT_LT(fit->q_correlation_shrinkage, 1.0);
  EXPECT_EQ(lift->q_correlation_shrinkage, 0.0);
  for (int i = 0; i < 12; ++i) EXPECT_DOUBLE_EQ(fit->q_d(i, i), lift->q_d(i, i));
  // RRW efficiency. Monte Carlo (calib_montecarlo --factor-mc 12 1048576 32: seeds 100..131, the same
  // array from a direct factor sampler): the default fit has mean 0.702 and minimum 0.519, the lift
  // alone mean 0.411 and minimum 0.204, the cone fit (lift off) mean 0.092 and minimum 0.001; this seed
  // gives 0.70, 0.28 and 0.07. Floor for one record: z = log(1 - efficiency) of the default fit has mean
  // -1.274 and sd 0.382 over those seeds; its 1e-3 quantile 1 - exp(-1.274 + 3.09 x 0.382) = 0.089 is
  // the floor (it was 0.15, which a correct fit undercuts with probability 2e-3 under that model).
  auto e_fit = DriftEfficiency(fit->q_d, truth.Q_per_sample());
  auto e_plain = DriftEfficiency(plain->q_d, truth.Q_per_sample());
  ASSERT_TRUE(e_fit.ok()) << e_fit.status().message();
  EXPECT_GT(*e_fit, 0.089);
  // The cone fit's Q may be singular, so that it gives no OLC weights at all: that is the worst case
  // (efficiency 0), said explicitly rather than skipped.
  if (e_plain.ok()) {
    EXPECT_GT(*e_fit, 2.0 * *e_plain);
  } else {
    EXPECT_EQ(e_plain.status().code(), StatusCode::kFailedPrecondition) << e_plain.status().ToString();
    std::printf("cone fit gives no OLC weights (%s): efficiency 0\n", e_plain.status().message().c_str());
  }
  std::printf("two-factor array g = 12, N = 2^20: efficiency %.3f (cone fit %.3f), %d unresolved directions\n",
              *e_fit, e_plain.ok() ? *e_plain : 0.0, fit->q_unresolved_directions);
}

// The Anderson acceleration of the reweighting (JointFitOptions::reweighting_acceleration_memory) reaches
// the fixed point of the plain damped iteration in fewer reweightings. Both runs are given enough
// reweightings to converge (relative change < 1e-4); the two end points may then differ by what that
// tolerance leaves, which must be a small fraction of the estimates' standard errors (0.25 SE: the
// acceleration must not change what is reported).
TEST(JointFit, AcceleratedReweightingReachesTheSameFixedPointSooner) {
  const ArrayNoiseModel truth = ReferenceSixGyroModel();
  int plain_total = 0, accelerated_total = 0;
  for (int seed = 0; seed < 4; ++seed) {
    const GyroRecord rec = SimulateRecord(truth, std::int64_t{1} << 18, 300 + static_cast<std::uint64_t>(seed));
    auto set = Stats(rec, AllanEstimator::kOverlapping);
    ASSERT_TRUE(set.ok()) << set.status().message();
    JointFitOptions plain_opt;
    plain_opt.max_reweightings = 80;
    plain_opt.reweighting_acceleration_memory = 0;
    JointFitOptions accelerated_opt = plain_opt;
    accelerated_opt.reweighting_acceleration_memory = 3;
    auto plain = FitJoint(*set, plain_opt);
    auto accelerated = FitJoint(*set, accelerated_opt);
    ASSERT_TRUE(plain.ok() && accelerated.ok());
    ASSERT_EQ(plain->summary.termination, FitTermination::kConverged) << plain->summary.BriefReport();
    ASSERT_EQ(accelerated->summary.termination, FitTermination::kConverged) << accelerated->summary.BriefReport();
    plain_total += plain->summary.reweightings;
    accelerated_total += accelerated->summary.reweightings;
    ASSERT_TRUE(plain->standard_errors_available);
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < 6; ++j) {
        EXPECT_LT(std::abs(plain->q_d(i, j) - accelerated->q_d(i, j)), 0.25 * plain->q_d_stderr(i, j))
            << "seed " << seed << " Q " << i << "," << j;
      }
      EXPECT_LT(std::abs(plain->r_d(i, i) - accelerated->r_d(i, i)), 0.25 * plain->r_d_stderr(i, i))
          << "seed " << seed << " R " << i;
    }
  }
  std::printf("reweightings over 4 records: plain %d, accelerated %d\n", plain_total, accelerated_total);
  EXPECT_LT(accelerated_total, plain_total);
}

TEST(JointFit, DriftEfficiencyIsOneAtTheTruth) {
  const Eigen::MatrixXd Q = ReferenceSixGyroModel().Q_per_sample();
  auto e = DriftEfficiency(Q, Q);
  ASSERT_TRUE(e.ok());
  EXPECT_NEAR(*e, 1.0, 1e-12);
  auto w = OlcWeights(Q);
  ASSERT_TRUE(w.ok());
  EXPECT_NEAR(w->sum(), 1.0, 1e-12);
  // MATH.md §8 table: OLC weights 0.5600 0.1196 -0.0145 -0.0039 0.3480 -0.0092.
  Eigen::VectorXd ref(6);
  ref << 0.5600, 0.1196, -0.0145, -0.0039, 0.3480, -0.0092;
  EXPECT_EIGEN_NEAR(*w, ref, 0.0, 5e-5);
}

}  // namespace
}  // namespace vgyro
