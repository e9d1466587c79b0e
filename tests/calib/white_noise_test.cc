// The white-noise correlation tests: the one that chooses a diagonal or a full R for the whittle fit
// (TestWhiteNoiseCorrelation, WhittleOptions::select_r; vgyro/calib/whittle.h), and the joint fit's note when its
// diagonal R meets correlated white noise.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "simulate_record.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {
namespace {

using testing::SimulateRecord;

// The 6-gyro reference array with its white noise made correlated: R = (1 - common) diag(R) + b b', b_i =
// sqrt(common R_ii), so every pair's white-noise correlation is `common`.
ArrayNoiseModel CorrelatedWhiteNoiseArray(double common) {
  const ArrayNoiseModel six = ReferenceSixGyroModel();
  const Eigen::VectorXd w = six.R_rad2_per_s().diagonal();
  Eigen::MatrixXd r = Eigen::MatrixXd((1.0 - common) * w.asDiagonal());
  const Eigen::VectorXd b = (common * w).cwiseSqrt();
  r += b * b.transpose();
  auto m = ArrayNoiseModel::Create(six.sample_period_s(), r, six.Q_rad2_per_s3());
  EXPECT_TRUE(m.ok());
  return *m;
}

// Under a diagonal R (the reference array: its Q is full, but negligible at f >= fs/4) the 15 pairs' z are
// independent N(0, 1) if the variance kappa / (2 n) is right, so at alpha = 0.2 the Bonferroni test rejects
// with probability 1 - (1 - P(|z| > 2.713))^15 = 0.183 (P(|z| > z) = 0.2 / 15). Over 200 records: 36.6
// expected, binomial sd 5.5; the band is 4 sd. A variance off by a factor 2 either way gives a rate of 0.6 or
// 0.01 (outside it).
TEST(WhittleR, FalseAlarmRateOfTheTestUnderADiagonalR) {
  const ArrayNoiseModel six = ReferenceSixGyroModel();
  int rejected = 0;
  const int records = 200;
  for (int s = 0; s < records; ++s) {
    const GyroRecord rec = SimulateRecord(six, 1 << 14, 7000 + s);
    auto sp = ComputeWhittleSpectrum(rec, {});
    ASSERT_TRUE(sp.ok()) << sp.status().message();
    auto t = TestWhiteNoiseCorrelation(*sp, 0.2);
    ASSERT_TRUE(t.ok()) << t.status().message();
    EXPECT_GT(t->frequencies, 4000);  // about a quarter of the 2^14 - 1 differenced samples
    if (t->diagonal_rejected) ++rejected;
  }
  const double expected = 0.183 * records, sd = std::sqrt(records * 0.183 * 0.817);
  EXPECT_GE(rejected, expected - 4 * sd);
  EXPECT_LE(rejected, expected + 4 * sd);
}

// A 5 % white-noise correlation at N = 2^16: E z = 0.05 sqrt(2 * 16384 / kappa) ~ 9, far above the Bonferroni
// threshold 3.2 (alpha 0.01, 15 pairs); every record must reject, and the calibration then fits a full R whose
// off-diagonal entries recover the common term (within 4 of their standard errors, averaged over the pairs).
TEST(WhittleR, CorrelatedWhiteNoiseSelectsAFullR) {
  const ArrayNoiseModel truth = CorrelatedWhiteNoiseArray(0.05);
  for (int s = 0; s < 5; ++s) {
    const GyroRecord rec = SimulateRecord(truth, 1 << 16, 7300 + s);
    auto sp = ComputeWhittleSpectrum(rec, {});
    ASSERT_TRUE(sp.ok());
    auto t = TestWhiteNoiseCorrelation(*sp, 0.01);
    ASSERT_TRUE(t.ok());
    EXPECT_TRUE(t->diagonal_rejected) << "seed " << s << " max |z| " << t->max_abs_z;
    EXPECT_NEAR(t->correlation, 0.05, 4.0 / std::sqrt(2.0 * t->frequencies)) << "seed " << s;
  }
  const GyroRecord rec = SimulateRecord(truth, 1 << 16, 7400);
  CalibrationOptions opt;
  opt.method = CalibrationMethod::kWhittle;
  opt.require_identified_q = false;
  auto cal = CalibrateRecord(rec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->whittle.has_value());
  bool noted = false;
  for (const std::string& n : cal->notes) noted = noted || n.find("so a full R is fitted") != std::string::npos;
  EXPECT_TRUE(noted);
  const Eigen::MatrixXd& r = cal->whittle->r_d;
  const Eigen::MatrixXd& se = cal->whittle->r_d_stderr;
  const Eigen::MatrixXd rt = truth.R_per_sample();
  double z2 = 0.0;
  int pairs = 0;
  for (int j = 0; j < 6; ++j) {
    for (int i = j + 1; i < 6; ++i) {
      ASSERT_GT(se(i, j), 0.0);
      const double z = (r(i, j) - rt(i, j)) / se(i, j);
      z2 += z * z;
      ++pairs;
    }
  }
  EXPECT_LT(z2 / pairs, 4.0);  // mean z^2 ~ 1 when right; a diagonal R gives z ~ 0.05 sqrt(2 n) / 1.4 ~ 9 each
  // With --diagonal-r (select_r = false) the test is not run and R stays diagonal.
  opt.whittle.select_r = false;
  auto diag = CalibrateRecord(rec, opt);
  ASSERT_TRUE(diag.ok()) << diag.status().message();
  EXPECT_EQ(diag->whittle->r_d(1, 0), 0.0);
}

// The joint fit keeps its diagonal R (the default) but says why it misfits: a note naming the correlated pair,
// and none on the same array with a diagonal R.
TEST(WhittleR, JointFitWithADiagonalRNotesCorrelatedWhiteNoise) {
  CalibrationOptions opt;
  opt.require_identified_q = false;
  auto has_note = [](const CalibrationResult& c) {
    for (const std::string& n : c.notes) {
      if (n.rfind("white noise: at tau", 0) == 0) return true;
    }
    return false;
  };
  auto cal = CalibrateRecord(SimulateRecord(CorrelatedWhiteNoiseArray(0.05), 1 << 16, 7500), opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  EXPECT_TRUE(has_note(*cal));
  EXPECT_EQ(cal->model.R_rad2_per_s()(1, 0), 0.0);  // still diagonal: the note advises, the user decides
  auto clean = CalibrateRecord(SimulateRecord(ReferenceSixGyroModel(), 1 << 16, 7500), opt);
  ASSERT_TRUE(clean.ok()) << clean.status().message();
  EXPECT_FALSE(has_note(*clean));
  opt.joint.full_r = true;  // a full R: nothing to advise
  auto full = CalibrateRecord(SimulateRecord(CorrelatedWhiteNoiseArray(0.05), 1 << 16, 7500), opt);
  ASSERT_TRUE(full.ok()) << full.status().message();
  EXPECT_FALSE(has_note(*full));
}

// The note's false-alarm rate under a diagonal R: at alpha = 0.01, 40 records should give 0.4 notes on average;
// 4 or more has probability 8e-4 under a right null distribution (and an S of 1 instead of the scale's own
// sum of rho^2 would double the rate at m = 2).
TEST(WhittleR, JointFitNoteIsRareUnderADiagonalR) {
  CalibrationOptions opt;
  opt.require_identified_q = false;
  int noted = 0;
  for (int s = 0; s < 40; ++s) {
    auto cal = CalibrateRecord(SimulateRecord(ReferenceSixGyroModel(), 1 << 14, 7600 + s), opt);
    ASSERT_TRUE(cal.ok()) << cal.status().message();
    for (const std::string& n : cal->notes) noted += n.rfind("white noise: at tau", 0) == 0 ? 1 : 0;
  }
  EXPECT_LE(noted, 3);
}

// A vibration line common to every gyro (the same tone, 5 white-noise sd, at 0.7 of Nyquist: inside the tested band
// f >= fs/4) correlates the gyros in its bins though their white noise is independent. With the frequency mask on,
// the test runs outside the lines' bands and keeps the diagonal R; with the mask off it sees the line and rejects.
TEST(WhittleR, ACommonLineDoesNotMakeTheWhiteNoiseLookCorrelated) {
  const ArrayNoiseModel six = ReferenceSixGyroModel();
  GyroRecord rec = SimulateRecord(six, 1 << 16, 7700);
  for (int i = 0; i < 6; ++i) {
    const double amp = 5.0 * std::sqrt(six.R_per_sample()(i, i));
    for (Eigen::Index k = 0; k < rec.samples.cols(); ++k) {
      rec.samples(i, k) += amp * std::sin(0.7 * M_PI * static_cast<double>(k) + 0.3);
    }
  }
  CalibrationOptions opt;
  opt.method = CalibrationMethod::kWhittle;
  opt.require_identified_q = false;
  auto note = [](const CalibrationResult& c) {
    for (const std::string& n : c.notes) {
      if (n.rfind("white noise:", 0) == 0) return n;
    }
    return std::string();
  };
  auto masked = CalibrateRecord(rec, opt);
  ASSERT_TRUE(masked.ok()) << masked.status().message();
  EXPECT_NE(note(*masked).find("outside the lines"), std::string::npos) << note(*masked);
  EXPECT_NE(note(*masked).find("a diagonal R is not rejected"), std::string::npos) << note(*masked);
  opt.whittle.mask.enabled = false;
  auto plain = CalibrateRecord(rec, opt);
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  EXPECT_NE(note(*plain).find("so a full R is fitted"), std::string::npos) << note(*plain);
}

TEST(WhittleR, BadAlphaIsRefused) {
  const GyroRecord rec = SimulateRecord(ReferenceSixGyroModel(), 1 << 12, 1);
  auto sp = ComputeWhittleSpectrum(rec, {});
  ASSERT_TRUE(sp.ok());
  EXPECT_FALSE(TestWhiteNoiseCorrelation(*sp, 0.0).ok());
  EXPECT_FALSE(TestWhiteNoiseCorrelation(*sp, 1.0).ok());
  WhittleOptions o;
  o.r_test_alpha = 1.5;
  EXPECT_FALSE(o.Validate().ok());
}

}  // namespace
}  // namespace vgyro
