// Model adequacy (calib/adequacy.h): the chi-square goodness-of-fit test run after every calibration.
// The Monte-Carlo tests use a 2-gyro array at N = 2^20 (tests/adequacy_sim.h) with fixed seeds.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "adequacy_sim.h"
#include "vgyro/calib/adequacy.h"
#include "vgyro/allan/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/models/simulator.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

using testing::OutsideTerm;
using testing::OutsideTermSpec;

TEST(ExtraTermsAllanVariance, GaussMarkovLimits) {
  ExtraNoiseTerms t;
  t.gauss_markov_sigma_rad_s = 2.0;
  t.gauss_markov_tau_s = 10.0;
  // tau << Tc: a random walk of PSD 2 s^2/Tc, AV = (2 s^2/Tc) tau/3; tau >> Tc: white noise of PSD 2 s^2 Tc.
  EXPECT_NEAR(ExtraTermsAllanVariance(t, 0.01) / (2 * 4.0 / 10.0 * 0.01 / 3), 1.0, 1e-3);
  EXPECT_NEAR(ExtraTermsAllanVariance(t, 1e5) / (2 * 4.0 * 10.0 / 1e5), 1.0, 1e-3);
}

// Records simulated from the fitted family (white + random walk, correlated drift): the test must not
// cry wolf. 100 seeds at the nominal level 0.01. Tolerance: the target is a false-alarm rate <= 5 %;
// if the test held its nominal 1 %, 6 or more alarms in 100 would have probability 5.9e-4 (binomial
// tail), so more than 5 means the null distribution is not the chi-square the test assumes.
TEST(ModelAdequacy, FalseAlarmRateOnTheFittedFamily) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const std::int64_t n = std::int64_t{1} << 20;
  int alarms = 0, runs = 0;
  double chi2_per_dof = 0.0;
  for (std::uint64_t seed = 5000; seed < 5100; ++seed) {
    const GyroRecord rec = testing::SimulateWithOutsideTerm(model, n, seed, OutsideTermSpec{});
    CalibrationOptions opt;
    opt.require_identified_q = false;
    auto cal = CalibrateRecord(rec, opt);
    ASSERT_TRUE(cal.ok()) << cal.status().message();
    ASSERT_TRUE(cal->adequacy.has_value());
    ++runs;
    alarms += cal->adequacy->adequate ? 0 : 1;
    chi2_per_dof += cal->adequacy->chi2 / cal->adequacy->dof;
  }
  EXPECT_LE(alarms, 5) << "false alarms in " << runs << " records";
  // The mean of chi2/dof over 100 records: E = 1 with sd sqrt(2/dof)/10 per mean (dof = 3 K - 5 ~ 52,
  // sd ~ 0.02); the skew of the long-scale estimates widens it, 0.15 is several of those sds.
  EXPECT_NEAR(chi2_per_dof / runs, 1.0, 0.15);
}

// Records 5000..5099 of the 2-gyro test array with `spec` on gyro 0, each calibrated with the default joint
// fit and the scale screen off (the screen would leave the biased short scales out; tested separately):
// how many are flagged. Every flagged record names gyro 0 as the worst and inflates the standard errors.
int CountMisfits(const OutsideTermSpec& spec) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const std::int64_t n = std::int64_t{1} << 20;
  int detected = 0;
  for (std::uint64_t seed = 5000; seed < 5100; ++seed) {
    const GyroRecord rec = testing::SimulateWithOutsideTerm(model, n, seed, spec);
    CalibrationOptions opt;
    opt.require_identified_q = false;
    opt.screen_scales = false;
    auto cal = CalibrateRecord(rec, opt);
    EXPECT_TRUE(cal.ok()) << cal.status().message();
    if (!cal.ok()) continue;
    EXPECT_TRUE(cal->adequacy.has_value());
    if (cal->adequacy && !cal->adequacy->adequate) {
      ++detected;
      EXPECT_EQ(cal->adequacy->worst_gyros.front(), 0);
      EXPECT_GT(cal->adequacy->se_inflation, 1.0);
    }
  }
  return detected;
}

// A first-order Gauss-Markov process on gyro 0 (correlation time 1 s), sized to
// raise gyro 0's Allan variance by 20 % at its most affected octave scale: flagged in >= 95 of 100
// records. Tolerance: measured 99/100 with the bench program (2026-12-22) (docs/calibration.md §7); if the true
// power were 0.99, fewer than 95 detections would have probability 3e-3.
TEST(ModelAdequacy, PowerAgainstAGaussMarkovTerm) {
  OutsideTermSpec spec;
  spec.kind = OutsideTerm::kGaussMarkov;
  spec.relative_change = 0.2;
  EXPECT_GE(CountMisfits(spec), 95);
}

// A flicker floor (bias instability, the simulator's bank of relaxations) on gyro 0. Over the record's
// scales a floor is close to a combination of R / tau and Q tau / 3, so much of it is absorbed into R and
// Q: at size 0.2 (20 % of gyro 0's Allan minimum) the test flags 6 of 100 records and no test of these
// Allan covariances at the 1 % level could reach 95 % (docs/calibration.md §7, "What the test cannot see").
// At size 0.6 what the fit cannot absorb is as large as a 0.2 Gauss-Markov term (noncentrality 73 against
// 69): measured 98/100 with the bench program. Tolerance: if the true power were 0.98, fewer than 94
// detections in 100 would have probability 4e-3 (binomial tail).
TEST(ModelAdequacy, PowerAgainstAFlickerFloor) {
  OutsideTermSpec spec;
  spec.kind = OutsideTerm::kBiasInstability;
  spec.relative_change = 0.6;
  EXPECT_GE(CountMisfits(spec), 94);
}

// The verdict and the residuals reach the model file and come back.
TEST(ModelAdequacy, WrittenToTheModelFile) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  OutsideTermSpec spec;
  spec.kind = OutsideTerm::kTone;
  spec.relative_change = 1.0;
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 18, 7, spec);
  CalibrationOptions opt;
  opt.require_identified_q = false;
  opt.screen_scales = false;
  auto cal = CalibrateRecord(rec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->adequacy.has_value());
  EXPECT_FALSE(cal->adequacy->adequate);
  const std::string json = ModelToJson(cal->model);
  auto back = ModelFromJson(json, "test");
  ASSERT_TRUE(back.ok()) << back.status().message();
  const ModelAdequacyInfo& ad = back->fit_info().adequacy;
  EXPECT_TRUE(ad.computed);
  EXPECT_EQ(ad.verdict, "misfit");
  EXPECT_TRUE(back->fit_info().NeedsOverride());
  EXPECT_NEAR(ad.chi2, cal->adequacy->chi2, 1e-9 * cal->adequacy->chi2);
  EXPECT_EQ(ad.residual_pairs.size(), 3u);
  EXPECT_EQ(ad.residual_z.size(), 3u);
  EXPECT_EQ(ad.residual_z[0].size(), ad.residual_tau_s.size());
  EXPECT_EQ(back->fit_info().identified.size(), 2u);
  // The summary line; its "WARNING: " prefix in the printed table is tested in tests/tools/calibration_summary_test.cc.
  EXPECT_EQ(cal->adequacy->Summary(cal->acov.gyro_names).rfind("model adequacy: misfit", 0), 0u);
}

// With the scale screen (the default for the joint fit) the same 1 Hz tone is found as a spectral line and
// the short scales it biases are left out: the fit is then adequate and the model file lists the scales.
// A tone that doubles the Allan variance at its scale is a periodogram peak far above the threshold.
TEST(ScaleScreen, LeavesOutTheScalesAToneBiases) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  OutsideTermSpec spec;
  spec.kind = OutsideTerm::kTone;
  spec.relative_change = 1.0;
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 18, 7, spec);
  CalibrationOptions opt;
  opt.require_identified_q = false;
  auto cal = CalibrateRecord(rec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->screen.has_value());
  bool found = false;
  for (const SpectralLine& l : cal->screen->lines) found = found || (l.gyro == 0 && std::fabs(l.frequency_hz - 1.0) < 0.05);
  EXPECT_TRUE(found);
  for (const SpectralLine& l : cal->screen->lines) EXPECT_EQ(l.gyro, 0) << "line at " << l.frequency_hz << " Hz";
  EXPECT_FALSE(cal->excluded_tau_s.empty());
  const auto back = ModelFromJson(ModelToJson(cal->model), "test");
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->fit_info().adequacy.excluded_tau_s.size(), cal->excluded_tau_s.size());
  ASSERT_TRUE(cal->adequacy.has_value());
  EXPECT_TRUE(cal->adequacy->adequate) << cal->adequacy->Summary(rec.gyro_names);
}

// White noise + random walk only: no line, no coloured scale on either gyro (one record, 2^20 samples).
TEST(ScaleScreen, KeepsEveryScaleOfTheFittedFamily) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 20, 11, OutsideTermSpec{});
  CalibrationOptions opt;
  opt.require_identified_q = false;
  auto cal = CalibrateRecord(rec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->screen.has_value());
  EXPECT_TRUE(cal->screen->lines.empty());
  EXPECT_TRUE(cal->excluded_tau_s.empty());
}

// Flicker (bias instability) is long-memory noise: its first differences are correlated at every lag
// (theory.h, BiasInstabilityDifferenceAutocovariance), which the short-memory colour rule reads as
// short-tau colour. At 1 Hz with a floor of 3e-4 rad/s on gyro 0 (ARW 1.5 deg/sqrt(h)), N = 2^20, the lag-2
// correlation is about -8e-3 against a Bartlett sd of 1.2e-3 (z ~ 7 > 4.5): the screen flags gyro 0.
// With the flicker's autocovariance subtracted (RescreenWithTerms) nothing is left on gyro 0 (what
// remains is white: |z| < 4.5 with probability 1 - 7e-6 per lag). Gyro 1 carries genuine short-memory
// colour, an MA(1) filter (y_k + y_{k-1}) / sqrt 2 (rho_d(1) = 0 against -1/2, rho_d(2) = -1/2: z in
// the hundreds), which no fitted term explains: it stays flagged, with its scales.
TEST(ScaleScreen, FittedFlickerIsNotReadAsShortTauColour) {
  const double T = 1.0;
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(2, 2), Q = Eigen::MatrixXd::Zero(2, 2);
  const double arw0 = 1.5 * M_PI / 180.0 / 60.0, arw1 = 1.2 * M_PI / 180.0 / 60.0;
  const double rrw = 2.0 * M_PI / 180.0 / 3600.0 / 60.0;
  R(0, 0) = arw0 * arw0;
  R(1, 1) = arw1 * arw1;
  Q(0, 0) = Q(1, 1) = rrw * rrw;
  auto model = ArrayNoiseModel::Create(T, R, Q);
  ASSERT_TRUE(model.ok());
  std::vector<ExtraNoiseTerms> terms(2);
  terms[0].bias_instability_rad_s = 3e-4;
  SimulatorOptions so;
  so.seed = 5;
  so.extra_terms = terms;
  auto sim = ArraySimulator::Create(*model, so);
  ASSERT_TRUE(sim.ok());
  const std::int64_t n = std::int64_t{1} << 20;
  GyroRecord rec;
  rec.samples.resize(2, n);
  rec.sample_period_s = T;
  rec.gyro_names = {"flicker", "coloured"};
  sim->Generate(rec.samples);
  for (std::int64_t k = n - 1; k >= 1; --k) rec.samples(1, k) = (rec.samples(1, k) + rec.samples(1, k - 1)) / std::sqrt(2.0);
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, *m, true);
  ASSERT_TRUE(set.ok());
  auto sc = ScreenScales(rec, *set);
  ASSERT_TRUE(sc.ok()) << sc.status().message();
  ASSERT_EQ(sc->colour.size(), 2u);
  EXPECT_GT(sc->colour[0].largest_lag, 0) << "the flicker no longer looks like colour: the test cannot fail";
  EXPECT_GT(sc->colour[1].largest_lag, 0);
  auto again = RescreenWithTerms(*sc, *set, terms);
  ASSERT_TRUE(again.ok()) << again.status().message();
  EXPECT_TRUE(again->colour[0].terms_subtracted);
  EXPECT_EQ(again->colour[0].largest_lag, 0) << "max |z| " << again->colour[0].max_abs_z;
  EXPECT_GT(again->colour[1].largest_lag, 0);
  EXPECT_FALSE(again->colour[1].terms_subtracted);
  EXPECT_GT(again->num_excluded(), 0);
  for (size_t k = 0; k < again->reasons.size(); ++k) {
    EXPECT_EQ(again->reasons[k].find("flicker"), std::string::npos) << again->reasons[k];
  }
  // No terms: the screen as it was.
  auto same = RescreenWithTerms(*sc, *set, {});
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(same->excluded, sc->excluded);
  EXPECT_EQ(same->reasons, sc->reasons);
  EXPECT_FALSE(RescreenWithTerms(*sc, *set, std::vector<ExtraNoiseTerms>(3)).ok());
}

}  // namespace
}  // namespace vgyro
