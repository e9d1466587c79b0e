// The white-noise correlation test that chooses a diagonal or a full R for the whittle fit
// (TestWhiteNoiseCorrelation, WhittleOptions::select_r; vgyro/calib/whittle.h).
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
