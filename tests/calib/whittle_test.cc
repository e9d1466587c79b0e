// Whittle (spectral maximum-likelihood) fit: expected periodogram, fit accuracy against its own
// standard errors, factor-rank selection, predicted efficiency, bad input (vgyro/calib/whittle.h).
#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include "simulate_record.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/core/units.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::SimulateRecord;

// White noise only: E[I_b] = a_b sigma^2 exactly (the taper's lag-1 term included). The bin means over
// the K = 2^17 - 1 frequencies, pooled with weights n_b, have relative standard error
// sqrt(kappa / K) ~ 0.0028 (kappa ~ 1.02 the taper's variance inflation); 4 sigma = 0.012.
TEST(Whittle, ExpectedPeriodogramOfWhiteNoiseIsExact) {
  NormalRng rng(5);
  GyroRecord rec;
  rec.sample_period_s = 0.01;
  rec.gyro_names = {"a"};
  const std::int64_t n = (std::int64_t{1} << 18) + 2;
  rec.samples.resize(1, n);
  const double sigma = 0.3;
  for (std::int64_t k = 0; k < n; ++k) rec.samples(0, k) = sigma * rng.Normal();
  WhittleOptions o;
  o.taper_fraction = 0.05;
  auto sp = ComputeWhittleSpectrum(rec, o);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  double num = 0, den = 0, lowest_a = 1e300;
  for (size_t b = 0; b < sp->count.size(); ++b) {
    num += sp->count[b] * sp->periodogram[b](0, 0);
    den += sp->count[b] * sp->a[b] * sigma * sigma;
    lowest_a = std::min(lowest_a, sp->a[b]);
  }
  EXPECT_NEAR(num / den, 1.0, 0.012);
  EXPECT_GT(lowest_a, 0.0);  // a(w) stays positive at the lowest frequency (cancellation-free form)
  EXPECT_GT(sp->variance_inflation, 1.0);
  EXPECT_LT(sp->variance_inflation, 1.1);
}

// Angle input gives the same spectrum as its rate (the second difference / T is the differenced rate).
TEST(Whittle, AngleInputMatchesRateInput) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  GyroRecord rate = SimulateRecord(model, 1 << 14, 3);
  GyroRecord angle = rate;
  angle.kind = InputKind::kAngle;
  angle.samples.resize(6, rate.num_epochs() + 1);
  angle.samples.col(0).setZero();
  for (Eigen::Index k = 0; k < rate.num_epochs(); ++k) {
    angle.samples.col(k + 1) = angle.samples.col(k) + rate.samples.col(k) * rate.sample_period_s;
  }
  auto a = ComputeWhittleSpectrum(rate), b = ComputeWhittleSpectrum(angle);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->count.size(), b->count.size());
  for (size_t k = 0; k < a->count.size(); ++k) {
    EXPECT_LT((a->periodogram[k] - b->periodogram[k]).norm(), 1e-5 * a->periodogram[k].norm()) << "bin " << k;
  }
}

// 6-gyro array, N = 2^18: every fitted Q_ii and R_ii lies within 4 of its own standard errors of the
// truth (24 comparisons; at 4 sigma a false alarm has probability ~1.5e-3), and the predicted
// efficiency is a number in (0, 1).
TEST(Whittle, SixGyroFitAgreesWithTheTruthWithinItsStandardErrors) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const GyroRecord rec = SimulateRecord(model, 1 << 18, 11);
  for (QStructure qs : {QStructure::kFull, QStructure::kAuto}) {
    WhittleOptions o;
    o.q_structure = qs;
    auto sp = ComputeWhittleSpectrum(rec, o);
    ASSERT_TRUE(sp.ok());
    auto fit = FitWhittle(*sp, o);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ASSERT_TRUE(fit->standard_errors_available);
    const Eigen::MatrixXd Q = model.Q_per_sample(), R = model.R_per_sample();
    for (int i = 0; i < 6; ++i) {
      EXPECT_LT(std::abs(fit->q_d(i, i) - Q(i, i)), 4.0 * fit->q_d_stderr(i, i)) << "Q gyro " << i;
      EXPECT_LT(std::abs(fit->r_d(i, i) - R(i, i)), 4.0 * fit->r_d_stderr(i, i)) << "R gyro " << i;
    }
    EXPECT_GT(fit->predicted_efficiency, 0.5);
    EXPECT_LT(fit->predicted_efficiency, 1.0);
    if (qs == QStructure::kFull) {
      EXPECT_EQ(fit->summary.termination, FitTermination::kConverged) << fit->summary.message;
    }
    // chi^2/dof ~ 1 for a correct model; the bins' within-bin spread and the single-ordinate bins'
    // heavy tails make it approximate: a generous +-0.3.
    EXPECT_NEAR(fit->summary.chi2_per_dof, 1.0, 0.3);
  }
}

// CalibrateRecord with method whittle, RRW not required (the records below are short), every frequency bin
// fitted: the tests below check how the fit reports a tone it does not leave out (the frequency mask, which
// leaves it out, is tested in whittle_mask_test.cc).
CalibrationOptions WhittleCalibration() {
  CalibrationOptions co;
  co.method = CalibrationMethod::kWhittle;
  co.require_identified_q = false;
  co.whittle.mask.enabled = false;
  return co;
}

// A tone of 3 white-noise standard deviations at 0.37 of the Nyquist frequency on gyro 0.
void AddToneToGyro0(const ArrayNoiseModel& model, GyroRecord* rec) {
  const double amp = 3.0 * std::sqrt(model.R_per_sample()(0, 0));
  for (Eigen::Index k = 0; k < rec->samples.cols(); ++k) {
    rec->samples(0, k) += amp * std::sin(0.37 * M_PI * static_cast<double>(k));
  }
}

// A fit whose chi2 is far above its dof (a tone the white + random-walk spectrum cannot hold) must say so:
// CalibrateRecord multiplies every standard error by sqrt(chi2/dof) and says why in a note (issue 12: SEs
// inflated when misfit). On the right model (same record without the tone) the factor stays near 1: chi2/dof
// is 1 +- 0.3 there (the test above), so sqrt(1.3) = 1.14 bounds it.
TEST(Whittle, CalibrateInflatesStandardErrorsWhenTheSpectrumIsNotWhitePlusRandomWalk) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  GyroRecord rec = SimulateRecord(model, 1 << 16, 7);
  const CalibrationOptions co = WhittleCalibration();
  auto clean = CalibrateRecord(rec, co);
  ASSERT_TRUE(clean.ok()) << clean.status().message();
  EXPECT_LT(clean->whittle_se_inflation, 1.14);
  AddToneToGyro0(model, &rec);
  auto toned = CalibrateRecord(rec, co);
  ASSERT_TRUE(toned.ok()) << toned.status().message();
  const double f = toned->whittle_se_inflation;
  EXPECT_NEAR(f, std::sqrt(toned->summary.chi2_per_dof), 1e-9 * f);
  EXPECT_GT(f, 1.5);
  // The standard errors are the Fisher ones times f.
  auto sp = ComputeWhittleSpectrum(rec);
  ASSERT_TRUE(sp.ok());
  auto raw = FitWhittle(*sp);
  ASSERT_TRUE(raw.ok());
  ASSERT_TRUE(toned->whittle.has_value());
  for (int i = 0; i < 6; ++i) {
    EXPECT_NEAR(toned->whittle->r_d_stderr(i, i), f * raw->r_d_stderr(i, i), 1e-9 * f * raw->r_d_stderr(i, i));
    if (!(toned->whittle->q_d(i, i) > 2.0 * toned->whittle->q_d_stderr(i, i))) {
      EXPECT_FALSE(toned->gyros[static_cast<size_t>(i)].q_identified) << i;
    }
  }
  bool noted = false;
  for (const std::string& n : toned->notes) noted = noted || n.find("every standard error is multiplied") != std::string::npos;
  EXPECT_TRUE(noted);
}

// The whittle fit's adequacy verdict: each gyro's Allan variances against their exact estimator covariance at the
// fitted R_ii, Q_ii (AssessAdequacyPerGyro, Bonferroni over the gyros). Measured false-alarm rate of this test:
// 2 of 100 records (docs/calibration.md §9). A clean record (fixed seed) is adequate and its model file says so
// with the per-gyro identification; the same record with a tone on gyro 0 is a misfit naming gyro 0, its model
// needs an override in fuse/compare, and the reported standard errors carry the inflation.
TEST(Whittle, CalibrateGivesAnAdequacyVerdictFromEachGyrosAllanVariances) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  GyroRecord rec = SimulateRecord(model, 1 << 16, 7);
  const CalibrationOptions co = WhittleCalibration();
  auto clean = CalibrateRecord(rec, co);
  ASSERT_TRUE(clean.ok()) << clean.status().message();
  ASSERT_TRUE(clean->adequacy.has_value());
  EXPECT_TRUE(clean->adequacy->adequate) << clean->adequacy->Summary(rec.gyro_names);
  EXPECT_EQ(clean->adequacy->pairs.size(), 6u);
  const ModelFitInfo& fi = clean->model.fit_info();
  EXPECT_TRUE(fi.adequacy.computed);
  EXPECT_EQ(fi.adequacy.verdict, "adequate");
  ASSERT_EQ(fi.identified.size(), 6u);
  EXPECT_FALSE(fi.adequacy.misfit());

  AddToneToGyro0(model, &rec);
  auto toned = CalibrateRecord(rec, co);
  ASSERT_TRUE(toned.ok()) << toned.status().message();
  ASSERT_TRUE(toned->adequacy.has_value());
  const AdequacyResult& a = *toned->adequacy;
  EXPECT_FALSE(a.adequate);
  ASSERT_FALSE(a.worst_gyros.empty());
  EXPECT_EQ(a.worst_gyros[0], 0);
  EXPECT_LT(a.p_value, 0.01);
  EXPECT_TRUE(toned->model.fit_info().adequacy.misfit());
  EXPECT_TRUE(toned->model.fit_info().NeedsOverride());
  // Reported SE = Fisher SE x max(spectral inflation, this test's inflation).
  auto sp = ComputeWhittleSpectrum(rec);
  ASSERT_TRUE(sp.ok());
  auto raw = FitWhittle(*sp);
  ASSERT_TRUE(raw.ok());
  const double f = std::max(toned->whittle_se_inflation, a.se_inflation);
  const double arw_se = toned->gyros[0].arw_stderr_deg_per_sqrt_h;
  const double arw_se_raw = SqrtStderr(raw->r_d(0, 0) * model.sample_period_s(),
                                       raw->r_d_stderr(0, 0) * model.sample_period_s(), ArwPerSqrtPsdFactor(),
                                       SqrtStderrAtZero::kZero);
  EXPECT_NEAR(arw_se, f * arw_se_raw, 1e-9 * arw_se);
}

// A 4-gyro Q and a random covariance C of vech(dQ) (fixed seed) for the prediction tests below.
struct EfficiencyCase {
  Eigen::MatrixXd q, c;
};
EfficiencyCase MakeEfficiencyCase(NormalRng* rng) {
  const int g = 4, P = g * (g + 1) / 2;
  EfficiencyCase e;
  e.q.resize(g, g);
  e.q << 4, 1, 0.5, 0, 1, 3, 0.2, 0.1, 0.5, 0.2, 2, 0.3, 0, 0.1, 0.3, 1;
  Eigen::MatrixXd A(P, P);
  for (int i = 0; i < P; ++i) {
    for (int j = 0; j < P; ++j) A(i, j) = 0.03 * rng->Normal();
  }
  e.c = A * A.transpose() + 1e-4 * Eigen::MatrixXd::Identity(P, P);
  return e;
}

// The realized efficiency DriftEfficiency(Q + dQ, Q) over draws of vech(dQ) ~ N(0, C): mean, its standard
// error (from the draws) and how many draws had OLC weights.
struct McEfficiency {
  double mean = 0.0, se = 0.0;
  int draws = 0;
};
McEfficiency MonteCarloEfficiency(const EfficiencyCase& e, int draws, NormalRng* rng) {
  const int g = static_cast<int>(e.q.rows()), P = g * (g + 1) / 2;
  const Eigen::MatrixXd L = e.c.llt().matrixL();
  double sum = 0, sum2 = 0;
  McEfficiency out;
  Eigen::VectorXd z(P);
  for (int d = 0; d < draws; ++d) {
    for (int k = 0; k < P; ++k) z(k) = rng->Normal();
    const Eigen::VectorXd v = L * z;
    Eigen::MatrixXd qh = e.q;
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) qh(i, j) = qh(j, i) = e.q(i, j) + v(VechIndex(i, j, g));
    }
    auto eff = DriftEfficiency(qh, e.q);
    if (!eff.ok()) continue;  // no OLC weights for this draw
    sum += *eff;
    sum2 += *eff * *eff;
    ++out.draws;
  }
  if (out.draws < 2) return out;
  out.mean = sum / out.draws;
  out.se = std::sqrt(std::max(0.0, sum2 / out.draws - out.mean * out.mean) / (out.draws - 1));
  return out;
}

// PredictedDriftEfficiency against a direct Monte Carlo of Q_hat = Q + dQ, vech(dQ) ~ N(0, C).
// The covariance is chosen so that the predicted loss 1 - e is ~1 % (checked: between 0.2 % and 5 %), the
// regime of a calibration that is nearly good enough, where the prediction matters.
// Tolerance: the efficiency loss is a smooth function of dQ that vanishes with its gradient at dQ = 0, so
// loss(dQ) = q2(dQ) + q3(dQ) + O(|dQ|^4); PredictedDriftEfficiency is E q2. E q3 = 0 (odd moments of a
// zero-mean Gaussian), so the prediction's error is the O(|dQ|^4) term, of order loss^2 (constant of order
// one; we allow 10 loss^2). The Monte Carlo mean has standard error sd / sqrt(draws), measured from the
// draws; 4 of them bound it at a two-sided 6e-5 false-failure probability.
TEST(Whittle, PredictedEfficiencyMatchesMonteCarloOfTheCovariance) {
  NormalRng rng(9);
  const EfficiencyCase e = MakeEfficiencyCase(&rng);
  auto pred = PredictedDriftEfficiency(e.q, e.c);
  ASSERT_TRUE(pred.ok());
  const double loss = 1.0 - *pred;
  ASSERT_LT(loss, 0.05);
  ASSERT_GT(loss, 0.002);
  const McEfficiency mc = MonteCarloEfficiency(e, 4000, &rng);
  ASSERT_EQ(mc.draws, 4000);
  EXPECT_NEAR(mc.mean, *pred, 4.0 * mc.se + 10.0 * loss * loss)
      << "predicted loss " << loss << ", MC loss " << 1.0 - mc.mean << " +- " << mc.se;
  // E[x] (eff = 1/(1+x)) halves when the record doubles: 1/0.9 - 1 = 1/9 to 1/0.95 - 1 = 1/19 takes 19/9 of it.
  EXPECT_NEAR(RecordDurationForEfficiency(100.0, 0.9, 0.95), 100.0 * 19.0 / 9.0, 1e-9);
  EXPECT_EQ(RecordDurationForEfficiency(100.0, 0.9, 1.0), 0.0);
}

// The same at a large loss (~0.2, as on the 28-gyro factor array at N = 1e7), where the first-order form
// 1 - s tr(M C) = 1 - E[x] is below E[eff] = E[1/(1+x)] by about E[x]^2 (0.03 on that array). dQ is drawn
// as Q^1/2 W Q^1/2 with W symmetric and Gaussian. Checked: the Monte Carlo mean of 1/(1+x), x = s u'Mu
// (u = dQ c, exactly Gaussian here), within 4 se of the prediction; the first-order form more than 4 se
// from it (so the test fails with the old formula). (The linearization c_hat - c = -M dQ c is not tested
// here: at this size Q + dQ is not always positive definite.)
TEST(Whittle, PredictedEfficiencyHoldsAtALargeLoss) {
  const int g = 6, P = g * (g + 1) / 2;
  NormalRng rng(21);
  Eigen::MatrixXd B(g, g);
  for (int i = 0; i < g; ++i) {
    for (int j = 0; j < g; ++j) B(i, j) = rng.Normal();
  }
  const Eigen::MatrixXd Q = B * B.transpose() + 0.5 * Eigen::MatrixXd::Identity(g, g);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Q);
  const Eigen::MatrixXd qh = es.operatorSqrt();
  // vech(dQ) = T vech(W), W symmetric with independent N(0, sw^2) entries: C = sw^2 T T'.
  const double sw = 0.2;
  Eigen::MatrixXd T = Eigen::MatrixXd::Zero(P, P);
  for (int j = 0; j < g; ++j) {
    for (int i = j; i < g; ++i) {
      Eigen::MatrixXd w = Eigen::MatrixXd::Zero(g, g);
      w(i, j) = w(j, i) = 1.0;
      const Eigen::MatrixXd d = qh * w * qh;
      for (int l = 0; l < g; ++l) {
        for (int k = l; k < g; ++k) T(VechIndex(k, l, g), VechIndex(i, j, g)) = d(k, l);
      }
    }
  }
  const Eigen::MatrixXd C = sw * sw * T * T.transpose();
  auto pred = PredictedDriftEfficiency(Q, C);
  ASSERT_TRUE(pred.ok());
  auto pd = PredictOlcDrift(Q, C);
  ASSERT_TRUE(pd.ok());
  const double first_order = 1.0 - pd->excess / pd->in_sample;
  ASSERT_GT(1.0 - first_order, 0.1);
  ASSERT_LT(1.0 - first_order, 0.4);
  const Eigen::VectorXd one = Eigen::VectorXd::Ones(g);
  const Eigen::VectorXd qi1 = Q.ldlt().solve(one);
  const double s = qi1.sum();
  const Eigen::VectorXd c = qi1 / s;
  const Eigen::MatrixXd M = Q.inverse() - qi1 * qi1.transpose() / s;
  double sum = 0, sum2 = 0;
  const int draws = 4000;
  for (int d = 0; d < draws; ++d) {
    Eigen::MatrixXd w(g, g);
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) w(i, j) = w(j, i) = sw * rng.Normal();
    }
    const Eigen::MatrixXd dq = qh * w * qh;
    const Eigen::VectorXd u = dq * c;
    const double e = 1.0 / (1.0 + s * u.dot(M * u));
    sum += e;
    sum2 += e * e;
  }
  const double mean = sum / draws;
  const double se = std::sqrt(std::max(0.0, sum2 / draws - mean * mean) / (draws - 1));
  EXPECT_NEAR(mean, *pred, 4.0 * se) << "MC " << mean << " +- " << se << ", first order " << first_order;
  EXPECT_GT(std::abs(mean - first_order), 4.0 * se) << "MC " << mean << " first order " << first_order;
}

// A predicted efficiency below kPredictedEfficiencyReliable comes with a note that calls it rough and gives the
// record that reaches 0.95; a negative one (a model file written before the exact-mean form, whose first-order
// value went negative) is never shown as a number. Why rough: on the covariance of the first test above scaled to
// a first-order loss of 0.2, the prediction is below 0.9 and the realized efficiency (DriftEfficiency of
// Q + dQ, the weights' linearization not assumed) is more than 4 SE away from it (measured: 0.72).
TEST(Whittle, PredictedEfficiencyBelowTheReliableRangeIsFlagged) {
  EXPECT_EQ(PredictedEfficiencyNote(0.95, 100.0), "");
  EXPECT_EQ(PredictedEfficiencyNote(0.0, 100.0), "");  // unknown
  const std::string rough = PredictedEfficiencyNote(0.85, 100.0);
  EXPECT_NE(rough.find("rough"), std::string::npos) << rough;
  EXPECT_NE(rough.find("335 s"), std::string::npos) << rough;  // (1/0.85 - 1) / (1/0.95 - 1) = 3.35 records
  const std::string none = PredictedEfficiencyNote(-1153.0, 100.0);
  EXPECT_NE(none.find("no predicted efficiency"), std::string::npos) << none;
  EXPECT_EQ(none.find("-1153"), std::string::npos) << none;

  NormalRng rng(9);
  EfficiencyCase e = MakeEfficiencyCase(&rng);
  auto base = PredictOlcDrift(e.q, e.c);
  ASSERT_TRUE(base.ok());
  e.c *= 0.2 / (base->excess / base->in_sample);  // first-order loss s tr(MC) = 0.2
  auto pred = PredictedDriftEfficiency(e.q, e.c);
  ASSERT_TRUE(pred.ok());
  ASSERT_LT(*pred, kPredictedEfficiencyReliable);
  EXPECT_NE(PredictedEfficiencyNote(*pred, 100.0), "");
  const McEfficiency mc = MonteCarloEfficiency(e, 4000, &rng);
  ASSERT_GT(mc.draws, 3000);
  EXPECT_GT(std::abs(mc.mean - *pred), 4.0 * mc.se) << "MC " << mc.mean << " +- " << mc.se << ", predicted " << *pred;
}

TEST(Whittle, BadInputIsAnErrorNotACrash) {
  GyroRecord rec;
  rec.sample_period_s = 0.01;
  rec.gyro_names = {"a", "b"};
  rec.samples = Eigen::MatrixXd::Zero(2, 40);
  EXPECT_EQ(ComputeWhittleSpectrum(rec).status().code(), StatusCode::kOutOfRange);
  rec.samples = Eigen::MatrixXd::Zero(2, 1 << 12);
  NormalRng rng(1);
  for (Eigen::Index k = 0; k < rec.samples.cols(); ++k) rec.samples(1, k) = rng.Normal();
  auto sp = ComputeWhittleSpectrum(rec);
  ASSERT_TRUE(sp.ok());
  auto fit = FitWhittle(*sp);
  EXPECT_EQ(fit.status().code(), StatusCode::kFailedPrecondition);  // gyro a is constant
  for (Eigen::Index k = 0; k < rec.samples.cols(); ++k) rec.samples(0, k) = rec.samples(1, k);
  sp = ComputeWhittleSpectrum(rec);
  ASSERT_TRUE(sp.ok());
  EXPECT_EQ(FitWhittle(*sp).status().code(), StatusCode::kFailedPrecondition);  // duplicated channel
  WhittleOptions o;
  o.taper_fraction = 2.0;
  EXPECT_EQ(ComputeWhittleSpectrum(rec, o).status().code(), StatusCode::kInvalidArgument);
  CalibrationOptions co;
  co.method = CalibrationMethod::kWhittle;
  AllanCovarianceSet set;
  EXPECT_EQ(CalibrateAllanSet(set, co).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vgyro
