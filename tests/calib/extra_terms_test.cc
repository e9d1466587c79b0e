// Extra noise terms (fit.h, JointFitOptions::extra_terms): each of quantization, bias instability,
// first-order Gauss-Markov and rate ramp, simulated on every gyro of a 3-gyro white + random-walk array
// (models/simulator.h generates all four), is selected by the backward elimination and recovered.
//
// Recovery criterion (issue 12: "within 2 standard errors over seeds"): over S seeds the mean estimate
// of each gyro's term is compared with the truth in units of its standard error of the mean,
// z = (mean - truth) / (rms(SE_reported) / sqrt(S)). For an unbiased estimator with honest SEs each z is
// ~N(0, 1); the test asserts |z| < 2 for the mean over the gyros' z (a 2-sigma criterion on the average,
// which for 3 nearly independent gyros has sd 1/sqrt(3)), and |z| < 4 for every gyro (two-sided 6e-5
// per check), so only a biased estimator or dishonest SEs fail. It also checks that terms absent from
// the record are not selected in most seeds (the selection's false-alarm rate is alpha = 1 % per family).
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/calib/adequacy.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

constexpr double kT = 0.01;  // 100 Hz
constexpr int kG = 3;

// ARW 0.3, 0.35, 0.4 deg/sqrt(h); tau0 = sqrt(3R/Q) = 30 s; independent gyros.
ArrayNoiseModel BaseModel() {
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(kG, kG), Q = Eigen::MatrixXd::Zero(kG, kG);
  for (int i = 0; i < kG; ++i) {
    const double arw = (0.3 + 0.05 * i) * M_PI / 180.0 / 60.0;
    R(i, i) = arw * arw;
    Q(i, i) = 3.0 * R(i, i) / (30.0 * 30.0);
  }
  return *ArrayNoiseModel::Create(kT, R, Q);
}

// The octave Allan covariances of a record simulated from model (plus terms, if any).
AllanCovarianceSet SimulatedSet(const ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed,
                                const std::vector<ExtraNoiseTerms>& terms) {
  SimulatorOptions so;
  so.seed = seed;
  so.extra_terms = terms;
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok()) << sim.status().message();
  GyroRecord rec;
  rec.samples.resize(kG, n);
  rec.sample_period_s = kT;
  rec.gyro_names = model.gyro_names();
  sim->Generate(rec.samples);
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  EXPECT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, *m);
  EXPECT_TRUE(set.ok()) << set.status().message();
  return *set;
}

double Field(const ExtraNoiseTerms& t, ExtraTermFamily f) {
  switch (f) {
    case ExtraTermFamily::kQuantization: return t.quantization_rad;
    case ExtraTermFamily::kBiasInstability: return t.bias_instability_rad_s;
    case ExtraTermFamily::kGaussMarkov: return t.gauss_markov_sigma_rad_s;
    case ExtraTermFamily::kRateRamp: return t.rate_ramp_rad_s2;
  }
  return 0.0;
}

// Each term sized to raise the Allan variance of gyro i by about the factor `size` at its most affected
// octave scale (so it is well inside what the adequacy test must detect).
std::vector<ExtraNoiseTerms> Terms(ExtraTermFamily f, const ArrayNoiseModel& m) {
  std::vector<ExtraNoiseTerms> t(kG);
  for (int i = 0; i < kG; ++i) {
    const double r = m.R_rad2_per_s()(i, i), q = m.Q_rad2_per_s3()(i, i);
    auto av = [&](double tau) { return r / tau + q * tau / 3.0; };
    switch (f) {
      case ExtraTermFamily::kQuantization:  // 3 q^2 / tau^2 = AV at tau = T (m = 1)
        t[i].quantization_rad = std::sqrt(av(kT) * kT * kT / 3.0);
        break;
      case ExtraTermFamily::kBiasInstability:  // floor 0.44 B^2 = AV minimum
        t[i].bias_instability_rad_s = std::sqrt(av(30.0) / (2.0 * std::log(2.0) / M_PI));
        break;
      case ExtraTermFamily::kGaussMarkov:  // Tc = 2 s; its AV peak (0.62 sigma^2 at 3.8 s) = the model's there
        t[i].gauss_markov_tau_s = 2.0;
        t[i].gauss_markov_sigma_rad_s = std::sqrt(av(3.8) / 0.62);
        break;
      case ExtraTermFamily::kRateRamp:  // K^2 tau^2 / 2 = the model's AV at tau = 300 s
        t[i].rate_ramp_rad_s2 = std::sqrt(2.0 * av(300.0)) / 300.0;
        break;
    }
  }
  return t;
}

// Simulates kSeeds records with `fam` on every gyro, fits, checks the selection, and (check_recovery)
// the recovery criterion of the file comment.
void SelectAndRecover(ExtraTermFamily fam, bool check_recovery) {
  const ArrayNoiseModel model = BaseModel();
  const std::vector<ExtraNoiseTerms> truth = Terms(fam, model);
  constexpr int kSeeds = 4;
  const std::int64_t n = std::int64_t{1} << 20;
  std::vector<double> sum(kG, 0.0), se2(kG, 0.0);
  int selected = 0, others_selected = 0;
  for (int s = 0; s < kSeeds; ++s) {
    const AllanCovarianceSet set = SimulatedSet(model, n, 500 + 17 * static_cast<std::uint64_t>(fam) + s, truth);
    JointFitOptions opt;
    opt.extra_terms = true;
    auto fit = FitJoint(set, opt);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ASSERT_EQ(fit->term_selection.size(), static_cast<size_t>(kNumExtraTermFamilies));
    for (const auto& ts : fit->term_selection) {
      std::printf("  seed %d %-16s candidate %d selected %d chi2 %.4g dof %d p %.3g\n", s,
                  ExtraTermFamilyName(ts.family), ts.candidate, ts.selected, ts.chi2_improvement, ts.dof, ts.p_value);
      if (ts.family == fam) {
        EXPECT_TRUE(ts.candidate) << ts.note;
        selected += ts.selected ? 1 : 0;
      } else if (ts.selected) {
        ++others_selected;
      }
    }
    if (!fit->term_selection[static_cast<int>(fam)].selected) continue;
    ASSERT_TRUE(fit->standard_errors_available);
    for (int i = 0; i < kG; ++i) {
      const double v = Field(fit->terms[i], fam), se = Field(fit->terms_stderr[i], fam);
      std::printf("  seed %d gyro %d: %.4e +- %.2e (true %.4e)%s\n", s, i, v, se, Field(truth[i], fam),
                  fam == ExtraTermFamily::kGaussMarkov
                      ? (" Tc " + std::to_string(fit->terms[i].gauss_markov_tau_s) + " s").c_str()
                      : "");
      sum[i] += v;
      se2[i] += se * se;
    }
  }
  // The term is there in every record at a size that doubles the AV: it must be selected every time.
  EXPECT_EQ(selected, kSeeds) << ExtraTermFamilyName(fam);
  // Other families: each seed tests 3 absent families at alpha = 1 %, but a present term can make a
  // similar-shaped one borrow from it; allow 1 of the 12 tests.
  EXPECT_LE(others_selected, 1);
  if (selected == 0 || !check_recovery) return;
  double zsum = 0.0;
  for (int i = 0; i < kG; ++i) {
    const double mean = sum[i] / selected, se_mean = std::sqrt(se2[i] / selected) / std::sqrt(selected);
    ASSERT_GT(se_mean, 0.0);
    const double z = (mean - Field(truth[i], fam)) / se_mean;
    std::printf("%s gyro %d: mean %.4e, true %.4e, z = %.2f\n", ExtraTermFamilyName(fam), i, mean,
                Field(truth[i], fam), z);
    EXPECT_LT(std::abs(z), 4.0) << ExtraTermFamilyName(fam) << " gyro " << i;
    zsum += z;
  }
  EXPECT_LT(std::abs(zsum / kG), 2.0) << ExtraTermFamilyName(fam);
}

class ExtraTermRecovery : public ::testing::TestWithParam<ExtraTermFamily> {};

TEST_P(ExtraTermRecovery, SelectedAndRecoveredOverSeeds) { SelectAndRecover(GetParam(), true); }

INSTANTIATE_TEST_SUITE_P(Families, ExtraTermRecovery,
                         ::testing::Values(ExtraTermFamily::kQuantization, ExtraTermFamily::kBiasInstability,
                                           ExtraTermFamily::kGaussMarkov),
                         [](const auto& info) { return std::string(ExtraTermFamilyName(info.param)); });

// The rate ramp shares the longest scales with the random walk, where the Allan estimates have few degrees
// of freedom. With weights from R and Q alone it was biased low by about 35 % (z = -7.0, -4.3, -3.6 on these
// seeds); the weights now carry the terms' level (BuildNormalEquations in fit_joint.cc), and the same seeds
// give z = -1.2, -0.9, -2.2 (docs/calibration.md section 4).
TEST(ExtraTerms, RateRampIsSelectedAndRecovered) { SelectAndRecover(ExtraTermFamily::kRateRamp, true); }

TEST(ExtraTerms, PlainRecordSelectsNothingAndReportsBounds) {
  const ArrayNoiseModel model = BaseModel();
  const std::int64_t n = std::int64_t{1} << 19;
  const AllanCovarianceSet set = SimulatedSet(model, n, 71, {});
  JointFitOptions opt;
  opt.extra_terms = true;
  auto fit = FitJoint(set, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  int selected = 0;
  for (const auto& ts : fit->term_selection) selected += ts.selected ? 1 : 0;
  // Four families at alpha = 1 % each: P(any selected) <= 4 %; seed fixed.
  EXPECT_EQ(selected, 0);
  ASSERT_EQ(fit->terms_upper_bound.size(), static_cast<size_t>(kG));
  for (int i = 0; i < kG; ++i) {
    // Every family was removed, so every gyro has a positive bound for each, and no fitted value.
    EXPECT_GT(fit->terms_upper_bound[i].quantization_rad, 0.0);
    EXPECT_GT(fit->terms_upper_bound[i].bias_instability_rad_s, 0.0);
    EXPECT_GT(fit->terms_upper_bound[i].gauss_markov_sigma_rad_s, 0.0);
    EXPECT_GT(fit->terms_upper_bound[i].rate_ramp_rad_s2, 0.0);
    EXPECT_FALSE(fit->terms[i].any());
  }
  EXPECT_EQ(fit->extra_terms_dof, 0);
}

// The adequacy test at the TRUE model with a bias instability that doubles gyro 0's Allan variance at its
// minimum (and dominates from a few seconds on). AssessAdequacy's kernels know only R and Q; its covariance
// scales each pair's block by the terms' level (adequacy.cc). At the truth chi2 ~ chi2(dof), so p < 1 % in
// about 1 % of records. Tolerance: at most 2 of 12. With an exact covariance P(>= 3 of 12) = 2e-4; with the
// approximation at a 5 % false-alarm rate, 2 %. Measured: 0 of 12 (p >= 0.043); without the scaling,
// 3 of 12 (p down to 6.5e-4), so the test fails on the unscaled covariance. On larger terms the unscaled
// covariance is far off: chi2/dof 1.2e6 on the 6-gyro example of docs/calibration.md §7.
TEST(ExtraTerms, AdequacyAtTheTruthWithADominantBiasInstability) {
  const ArrayNoiseModel model = BaseModel();
  std::vector<ExtraNoiseTerms> truth(kG);
  truth[0] = Terms(ExtraTermFamily::kBiasInstability, model)[0];
  constexpr int kSeeds = 12;
  const std::int64_t n = std::int64_t{1} << 19;
  int alarms = 0;
  for (int s = 0; s < kSeeds; ++s) {
    const AllanCovarianceSet set = SimulatedSet(model, n, 900 + static_cast<std::uint64_t>(s), truth);
    auto ad = AssessAdequacy(set, model.R_per_sample(), model.Q_per_sample(), truth, /*num_parameters=*/0);
    ASSERT_TRUE(ad.ok()) << ad.status().message();
    std::printf("  seed %d: chi2 %.4g dof %d p %.3g\n", s, ad->chi2, ad->dof, ad->p_value);
    alarms += ad->adequate ? 0 : 1;
  }
  EXPECT_LE(alarms, 2);
}

// With a dominant flicker floor (its Allan floor ~100x the white/random-walk minimum on every gyro) the
// level-scaled covariance has the wrong shape: at the true model the uncalibrated statistic averages
// ~1.4 per dof at N = 2^20 (measured: 1.42 over 6 seeds). The simulation-calibrated statistic
// (AdequacyOptions::term_replicates) must average 1 per dof at the truth. The model and the replicate
// seeds being fixed, c is the same for every record: it is computed once (by AssessAdequacy, default
// replicates) and the other records' calibrated statistic is their e' W^+ e / c. Tolerance: over S
// seeds the mean of chi2/dof has sd sqrt(2 / (rank S)) from the data, plus the calibration's own error
// c_se / c (common to all seeds); 3 sd of both. The uncalibrated mean must be farther from 1 than that,
// so that this test can fail.
TEST(ExtraTerms, CalibratedAdequacyAtTheTruthWithAFlickerFloorOnEveryGyro) {
  const ArrayNoiseModel model = BaseModel();
  std::vector<ExtraNoiseTerms> truth = Terms(ExtraTermFamily::kBiasInstability, model);
  for (auto& t : truth) t.bias_instability_rad_s *= 10.0;
  constexpr int kSeeds = 12;
  const std::int64_t n = std::int64_t{1} << 20;
  double sum = 0.0, sum_raw = 0.0, c = 0.0, c_se = 0.0;
  int rank = 0, alarms = 0;
  for (int s = 0; s < kSeeds; ++s) {
    const AllanCovarianceSet set = SimulatedSet(model, n, 1300 + static_cast<std::uint64_t>(s), truth);
    AdequacyOptions opt;
    if (s > 0) opt.term_replicates = 0;
    auto ad = AssessAdequacy(set, model.R_per_sample(), model.Q_per_sample(), truth, /*num_parameters=*/0, opt);
    ASSERT_TRUE(ad.ok()) << ad.status().message();
    if (s == 0) {
      ASSERT_GT(ad->covariance_replicates, 0) << ad->covariance;
      EXPECT_NEAR(ad->chi2 * ad->covariance_scale, ad->chi2_uncalibrated, 1e-9 * ad->chi2_uncalibrated);
      c = ad->covariance_scale;
      c_se = ad->covariance_scale_stderr;
      rank = ad->num_entries;
    }
    const double chi2 = ad->chi2_uncalibrated / c;
    const double p = ChiSquareSurvival(chi2, ad->dof);
    std::printf("  seed %d: chi2/dof %.4g (uncalibrated %.4g), c = %.4g +- %.2g, p %.3g\n", s, chi2 / ad->dof,
                ad->chi2_uncalibrated / ad->dof, c, c_se, p);
    sum += chi2 / ad->dof;
    sum_raw += ad->chi2_uncalibrated / ad->dof;
    alarms += p < 0.01 ? 1 : 0;
  }
  const double mean = sum / kSeeds, mean_raw = sum_raw / kSeeds;
  const double tol = 3.0 * std::sqrt(2.0 / (rank * kSeeds) + (c_se / c) * (c_se / c));
  EXPECT_NEAR(mean, 1.0, tol);
  EXPECT_GT(std::abs(mean_raw - 1.0), tol) << "the uncalibrated statistic is already calibrated: the test cannot fail";
  // Alarms at 1 %: 3 or more of 12 has probability 2e-4 for a calibrated test.
  EXPECT_LE(alarms, 2);
}

// Off (term_replicates = 0) and for a model without terms: nothing is simulated, chi2 is e' W^+ e.
TEST(ExtraTerms, CovarianceCalibrationOnlyWithTerms) {
  const ArrayNoiseModel model = BaseModel();
  const AllanCovarianceSet set = SimulatedSet(model, std::int64_t{1} << 14, 31, {});
  auto plain = AssessAdequacy(set, model.R_per_sample(), model.Q_per_sample(), {}, 0);
  ASSERT_TRUE(plain.ok());
  EXPECT_EQ(plain->covariance_replicates, 0);
  EXPECT_EQ(plain->chi2, plain->chi2_uncalibrated);
  std::vector<ExtraNoiseTerms> truth = Terms(ExtraTermFamily::kBiasInstability, model);
  auto with_replicates = [&](int replicates) {
    AdequacyOptions o;
    o.term_replicates = replicates;
    return AssessAdequacy(set, model.R_per_sample(), model.Q_per_sample(), truth, 0, o);
  };
  auto unc = with_replicates(0);
  ASSERT_TRUE(unc.ok());
  EXPECT_EQ(unc->covariance_replicates, 0);
  EXPECT_EQ(unc->covariance_scale, 1.0);
  auto cal = with_replicates(3);
  ASSERT_TRUE(cal.ok());
  EXPECT_EQ(cal->covariance_replicates, 3);
  EXPECT_GT(cal->covariance_scale, 0.0);
  EXPECT_NE(cal->covariance.find("calibrated by simulation"), std::string::npos) << cal->covariance;
  EXPECT_DOUBLE_EQ(cal->chi2_uncalibrated, unc->chi2_uncalibrated);
  EXPECT_FALSE(with_replicates(-2).ok());
}

// A fit can leave a gyro's white noise at 0 (bias instability dominating every scale it kept). The test is
// still computed (R floored for the covariance only, said in `covariance`) instead of "not assessed".
TEST(ExtraTerms, AdequacyIsAssessedWhenAGyrosWhiteNoiseIsZero) {
  const ArrayNoiseModel model = BaseModel();
  const AllanCovarianceSet set = SimulatedSet(model, std::int64_t{1} << 16, 77, {});
  Eigen::MatrixXd r_d = model.R_per_sample();
  r_d(1, 1) = 0.0;
  auto ad = AssessAdequacy(set, r_d, model.Q_per_sample(), {}, 0);
  ASSERT_TRUE(ad.ok()) << ad.status().message();
  EXPECT_NE(ad->covariance.find("floored"), std::string::npos) << ad->covariance;
  // Gyro 1's mean now lacks its white noise: the short scales are far off, so the verdict is misfit.
  EXPECT_FALSE(ad->adequate);
  EXPECT_EQ(ad->worst_gyros.front(), 1);
}

TEST(ExtraTerms, GaussMarkovShapeHasNoCancellation) {
  // The series branch and the closed form agree where both are accurate, and the small-x limit 2x/3.
  for (double x : {0.3, 0.49, 0.51, 1.0, 5.0}) {
    const double closed = (2.0 * x - 3.0 + 4.0 * std::exp(-x) - std::exp(-2.0 * x)) / (x * x);
    EXPECT_NEAR(GaussMarkovAllanShape(x), closed, 1e-12 * std::max(1.0, closed)) << x;
  }
  for (double x : {1e-9, 1e-6, 1e-3}) EXPECT_NEAR(GaussMarkovAllanShape(x) / (2.0 * x / 3.0), 1.0, 2.0 * x) << x;
  EXPECT_EQ(GaussMarkovAllanShape(0.0), 0.0);
}

}  // namespace
}  // namespace vgyro
