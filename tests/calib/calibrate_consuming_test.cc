// CalibrateRecordConsuming (vgyro/calib/calibrate.h): the scale screen reads the samples before the Allan
// statistics reuse the record's storage, and the result is CalibrateRecord's, bit for bit (the model JSON,
// the screen's findings); so is the whittle method's, whose spectra are stored in the record's storage
// (ComputeWhittleSpectrumConsuming, every batching of the gyros over the threads). ScreenScales on record statistics computed first (ScreenRecordStats) equals the
// one-call form. Exact equality: both paths run the same floating-point operations in the same order.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "adequacy_sim.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

void ExpectSameScreen(const ScaleScreen& a, const ScaleScreen& b) {
  EXPECT_EQ(a.excluded, b.excluded);
  EXPECT_EQ(a.reasons, b.reasons);
  ASSERT_EQ(a.lines.size(), b.lines.size());
  for (size_t k = 0; k < a.lines.size(); ++k) {
    EXPECT_EQ(a.lines[k].gyro, b.lines[k].gyro);
    EXPECT_EQ(a.lines[k].frequency_hz, b.lines[k].frequency_hz);
    EXPECT_EQ(a.lines[k].power_rad2_per_s2, b.lines[k].power_rad2_per_s2);
  }
  ASSERT_EQ(a.colour.size(), b.colour.size());
  for (size_t i = 0; i < a.colour.size(); ++i) {
    EXPECT_EQ(a.colour[i].largest_lag, b.colour[i].largest_lag);
    EXPECT_EQ(a.colour[i].kappa, b.colour[i].kappa);
    EXPECT_EQ(a.colour[i].rho_d, b.colour[i].rho_d);
  }
}

// Calibrates `rec` both ways; returns the copying result for further checks.
CalibrationResult ExpectConsumingEqualsCopying(const GyroRecord& rec, const CalibrationOptions& opt) {
  auto want = CalibrateRecord(rec, opt);
  GyroRecord consumed = rec;
  auto got = CalibrateRecordConsuming(&consumed, opt);
  EXPECT_EQ(consumed.samples.size(), 0) << "the record is released";
  EXPECT_EQ(got.ok(), want.ok());
  if (!want.ok() || !got.ok()) {
    EXPECT_EQ(got.status().message(), want.status().message());
    return {};
  }
  EXPECT_EQ(ModelToJson(got->model), ModelToJson(want->model));
  EXPECT_EQ(got->notes, want->notes);
  EXPECT_EQ(got->excluded_tau_s, want->excluded_tau_s);
  EXPECT_EQ(got->screen.has_value(), want->screen.has_value());
  if (got->screen && want->screen) ExpectSameScreen(*got->screen, *want->screen);
  return *want;
}

CalibrationOptions Options() {
  CalibrationOptions opt;
  opt.require_identified_q = false;
  return opt;
}

// A tone on gyro 0: the screen finds the line and leaves scales out (so the screen's result matters).
TEST(CalibrateConsuming, ScreenedJointFitWithALineIsBitIdentical) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(3);
  testing::OutsideTermSpec spec;
  spec.kind = testing::OutsideTerm::kTone;
  spec.relative_change = 1.0;
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 17, 7, spec);
  const CalibrationResult want = ExpectConsumingEqualsCopying(rec, Options());
  ASSERT_TRUE(want.screen.has_value());
  EXPECT_FALSE(want.screen->lines.empty());
  EXPECT_FALSE(want.excluded_tau_s.empty());
}

// Shorter than two periodogram segments: the screen's colour test uses the autocovariances of the first
// differences computed from the samples (not from a periodogram). Gyro 0 is a 3-tap moving average (coloured).
TEST(CalibrateConsuming, ShortColouredRecordUsesTheSampleAutocovariances) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  GyroRecord rec = testing::SimulateWithOutsideTerm(model, 6000, 3, testing::OutsideTermSpec{});
  const Eigen::RowVectorXd y = rec.samples.row(0);
  for (Eigen::Index k = 2; k < y.size(); ++k) rec.samples(0, k) = (y(k) + y(k - 1) + y(k - 2)) / 3.0;
  const CalibrationResult want = ExpectConsumingEqualsCopying(rec, Options());
  ASSERT_TRUE(want.screen.has_value());
  ASSERT_EQ(want.screen->colour.size(), 2u);
  EXPECT_GT(want.screen->colour[0].largest_lag, 0) << "the colour test did not see the moving average";
}

TEST(CalibrateConsuming, AngleInputPaperAndUnscreenedPathsAreBitIdentical) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rate = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 15, 5, testing::OutsideTermSpec{});
  GyroRecord angle = rate;
  angle.kind = InputKind::kAngle;
  angle.samples.resize(rate.num_gyros(), rate.num_epochs() + 1);
  angle.samples.col(0).setZero();
  for (Eigen::Index k = 0; k < rate.num_epochs(); ++k) {
    angle.samples.col(k + 1) = angle.samples.col(k) + rate.samples.col(k) * rate.sample_period_s;
  }
  ExpectConsumingEqualsCopying(angle, Options());
  CalibrationOptions paper = Options();
  paper.method = CalibrationMethod::kPaper;
  ExpectConsumingEqualsCopying(rate, paper);
  CalibrationOptions unscreened = Options();
  unscreened.screen_scales = false;
  ExpectConsumingEqualsCopying(rate, unscreened);
  CalibrationOptions nonoverlapping = Options();
  nonoverlapping.estimator = AllanEstimator::kNonOverlapping;
  ExpectConsumingEqualsCopying(rate, nonoverlapping);
}

// The whittle spectrum in the record's storage: the gyros transformed options.threads at a time and squeezed
// out; odd and even gyro counts against 1-3 threads (a last batch of one), rate and angle input.
TEST(CalibrateConsuming, WhittleSpectraInTheRecordsStorageAreBitIdentical) {
  for (int g : {1, 3, 4}) {
    const ArrayNoiseModel model = testing::AdequacyTestModel(g);
    const GyroRecord rate = testing::SimulateWithOutsideTerm(model, 20011, 4, testing::OutsideTermSpec{});
    GyroRecord angle = rate;
    angle.kind = InputKind::kAngle;
    for (Eigen::Index k = 1; k < angle.samples.cols(); ++k) {
      angle.samples.col(k) = angle.samples.col(k - 1) + angle.samples.col(k) * angle.sample_period_s;
    }
    for (const GyroRecord* rec : {&rate, static_cast<const GyroRecord*>(&angle)}) {
      for (int threads : {1, 2, 3}) {
        SCOPED_TRACE("g = " + std::to_string(g) + ", threads = " + std::to_string(threads) +
                     (rec == &angle ? ", angle" : ", rate"));
        WhittleOptions wo;
        wo.threads = threads;
        auto want = ComputeWhittleSpectrum(*rec, wo);
        ASSERT_TRUE(want.ok()) << want.status().message();
        GyroRecord consumed = *rec;
        auto got = ComputeWhittleSpectrumConsuming(&consumed, wo);
        ASSERT_TRUE(got.ok()) << got.status().message();
        EXPECT_EQ(consumed.samples.size(), 0);
        EXPECT_EQ(got->num_samples, want->num_samples);
        EXPECT_EQ(got->variance_inflation, want->variance_inflation);
        EXPECT_EQ(got->count, want->count);
        ASSERT_EQ(got->periodogram.size(), want->periodogram.size());
        for (size_t b = 0; b < want->periodogram.size(); ++b) {
          EXPECT_TRUE(got->periodogram[b] == want->periodogram[b]) << "bin " << b;  // == : bit for bit
        }
        CalibrationOptions opt = Options();
        opt.method = CalibrationMethod::kWhittle;
        opt.whittle.threads = threads;
        ExpectConsumingEqualsCopying(*rec, opt);
      }
    }
  }
  // Too short: the same error, the record released.
  GyroRecord tiny = testing::SimulateWithOutsideTerm(testing::AdequacyTestModel(2), 40, 4, testing::OutsideTermSpec{});
  CalibrationOptions opt = Options();
  opt.method = CalibrationMethod::kWhittle;
  ExpectConsumingEqualsCopying(tiny, opt);
}

TEST(CalibrateConsuming, ErrorsAreTheSameAndReleaseTheRecord) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  GyroRecord rec = testing::SimulateWithOutsideTerm(model, 20000, 9, testing::OutsideTermSpec{});
  rec.samples(1, 12345) = std::nan("");
  ExpectConsumingEqualsCopying(rec, Options());  // non-finite sample: the Allan step's error
  // An invalid screen option: reported after the Allan statistics, as before the reordering.
  GyroRecord ok = testing::SimulateWithOutsideTerm(model, 20000, 9, testing::OutsideTermSpec{});
  CalibrationOptions bad = Options();
  bad.screen.segment_length = 100;  // not a power of two
  EXPECT_EQ(CalibrateRecord(ok, bad).status().code(), StatusCode::kInvalidArgument);
  ExpectConsumingEqualsCopying(ok, bad);
  EXPECT_FALSE(CalibrateRecordConsuming(nullptr, Options()).ok());
}

TEST(ScreenRecordStats, TwoStepScreenEqualsOneCallAndChecksItsInputs) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  testing::OutsideTermSpec spec;
  spec.kind = testing::OutsideTerm::kTone;
  spec.relative_change = 1.0;
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 16, 4, spec);
  auto m = MakeScales("octave", rec.num_epochs(), AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, *m);
  ASSERT_TRUE(set.ok());
  auto stats = ScreenRecordStats(rec);
  ASSERT_TRUE(stats.ok()) << stats.status().message();
  auto two = ScreenScales(*stats, *set);
  auto one = ScreenScales(rec, *set);
  ASSERT_TRUE(two.ok() && one.ok());
  ExpectSameScreen(*two, *one);
  EXPECT_FALSE(one->lines.empty());
  ScaleScreenOptions other;
  other.segment_length = 2048;
  EXPECT_EQ(ScreenScales(*stats, *set, other).status().code(), StatusCode::kInvalidArgument);
  ScaleScreenRecordStats wrong = *stats;
  wrong.psd.pop_back();
  EXPECT_EQ(ScreenScales(wrong, *set).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vgyro
