// WhittleRecordStream (vgyro/calib/whittle_stream.h) and its pieces, against the whole-record paths:
// - ScreenStatsAccumulator against ScreenRecordStats: the same Welch windows, their sums split differently, so
//   the PSDs agree to the rounding of the additions (1e-12 relative) and the window counts exactly;
// - ComputeWhittleSpectrumFromSamples against ComputeWhittleSpectrum: the samples rounded once to single
//   precision, which changes the differences' spectrum by a(w) var(e), a relative 1e-15 here, while the spectra are
//   single precision in both paths (relative 6e-8 an ordinate), so the binned periodograms agree to a few 1e-7 of
//   the largest diagonal (the bound used, 1e-5, is two orders above that and four below the periodogram's own
//   sampling error at these lengths, 1/sqrt(bin count) >= 0.03). Rounding the differences instead fails it: in
//   the lowest bins their white rounding floor is 2.5e-5 of the periodogram (tried);
// - the calibration against CalibrateRecord (method whittle): the same screen, the same Allan set (the octave
//   accumulator is the batch computation's), and every fitted R_d, Q_d entry within 1e-4 of its standard
//   error of the batch fit (the rounding moves them by ~1e-7 relative, ~1e-5 SE at most).
// Each comparison fails when the stream differs by a real change (a sample lost at a chunk boundary, a Welch
// window skipped: tried by hand on the code).
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "adequacy_sim.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/calib/whittle_stream.h"

namespace vgyro {
namespace {

// Pushes rec into f in uneven chunks (1, 999, 4097, then 65536 at a time).
template <typename F>
void PushInChunks(const GyroRecord& rec, F push) {
  const std::int64_t n = rec.num_epochs();
  std::int64_t k = 0;
  for (std::int64_t len : {std::int64_t{1}, std::int64_t{999}, std::int64_t{4097}}) {
    if (k + len > n) break;
    push(rec.samples.middleCols(k, len));
    k += len;
  }
  while (k < n) {
    const std::int64_t len = std::min<std::int64_t>(65536, n - k);
    push(rec.samples.middleCols(k, len));
    k += len;
  }
}

GyroRecord ToneRecord(int g, std::int64_t n, int seed) {
  testing::OutsideTermSpec spec;
  spec.kind = testing::OutsideTerm::kTone;
  spec.relative_change = 1.0;
  return testing::SimulateWithOutsideTerm(testing::AdequacyTestModel(g), n, seed, spec);
}

CalibrationOptions WhittleOptionsForTest() {
  CalibrationOptions co;
  co.method = CalibrationMethod::kWhittle;
  co.require_identified_q = false;
  return co;
}

TEST(ScreenStatsAccumulator, WelchPsdsEqualTheWholeRecordsToRounding) {
  const GyroRecord rec = ToneRecord(3, (std::int64_t{1} << 17) + 123, 11);
  ScaleScreenOptions o;
  auto want = ScreenRecordStats(rec, o);
  ASSERT_TRUE(want.ok()) << want.status().message();
  auto acc = ScreenStatsAccumulator::Create(rec.gyro_names, rec.sample_period_s, o);
  ASSERT_TRUE(acc.ok()) << acc.status().message();
  PushInChunks(rec, [&](const auto& c) { ASSERT_TRUE((*acc)->Push(c).ok()); });
  auto got = (*acc)->Finish();
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(got->num_rate_samples, want->num_rate_samples);
  EXPECT_EQ(got->psd_segments, want->psd_segments);
  ASSERT_EQ(got->psd.size(), want->psd.size());
  for (size_t i = 0; i < want->psd.size(); ++i) {
    ASSERT_EQ(got->psd[i].size(), want->psd[i].size());
    for (size_t k = 0; k < want->psd[i].size(); ++k) {
      EXPECT_NEAR(got->psd[i][k], want->psd[i][k], 1e-12 * want->psd[i][k]) << "gyro " << i << " bin " << k;
    }
  }
  // The screen built from either agrees: the same line found at the same frequency.
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kNonOverlapping,
                                    *MakeScales("octave", rec.num_epochs(), AllanEstimator::kNonOverlapping), false);
  ASSERT_TRUE(set.ok());
  auto a = ScreenScales(*want, *set, o), b = ScreenScales(*got, *set, o);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->lines.size(), b->lines.size());
  ASSERT_FALSE(a->lines.empty()) << "the tone is a line";
  for (size_t k = 0; k < a->lines.size(); ++k) EXPECT_EQ(a->lines[k].frequency_hz, b->lines[k].frequency_hz);
  EXPECT_EQ(a->excluded, b->excluded);
}

TEST(ScreenStatsAccumulator, TooShortForAPeriodogramAsksForTheWholeRecord) {
  const GyroRecord rec = ToneRecord(2, 6000, 3);  // 6000 < 2.5 x 4096: the autocovariances are needed
  auto acc = ScreenStatsAccumulator::Create(rec.gyro_names, rec.sample_period_s);
  ASSERT_TRUE(acc.ok());
  ASSERT_TRUE((*acc)->Push(rec.samples).ok());
  auto got = (*acc)->Finish();
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), StatusCode::kFailedPrecondition);
}

TEST(WhittleSpectrumFromSamples, EqualsTheRecordsSpectrumToSinglePrecision) {
  const GyroRecord rec = ToneRecord(3, 50021, 5);
  const std::int64_t n = rec.num_epochs(), stride = n + 17;
  std::vector<float> rows(static_cast<size_t>(3 * stride));
  for (int i = 0; i < 3; ++i) {
    for (std::int64_t t = 0; t < n; ++t) {
      rows[static_cast<size_t>(i * stride + t)] = static_cast<float>(rec.samples(i, t) - rec.samples(i, 0));
    }
  }
  for (int threads : {1, 2}) {
    WhittleOptions o;
    o.threads = threads;
    auto want = ComputeWhittleSpectrum(rec, o);
    std::vector<float> work = rows;
    auto got = ComputeWhittleSpectrumFromSamples(work.data(), stride, n, rec.sample_period_s, rec.gyro_names, o);
    ASSERT_TRUE(want.ok() && got.ok()) << got.status().message();
    EXPECT_EQ(got->num_samples, want->num_samples);
    EXPECT_EQ(got->num_frequencies, want->num_frequencies);
    EXPECT_EQ(got->count, want->count);
    EXPECT_EQ(got->a, want->a);
    ASSERT_EQ(got->periodogram.size(), want->periodogram.size());
    for (size_t b = 0; b < want->periodogram.size(); ++b) {
      const Eigen::MatrixXd& w = want->periodogram[b];
      const double scale = w.diagonal().cwiseAbs().maxCoeff();
      EXPECT_LE((got->periodogram[b] - w).cwiseAbs().maxCoeff(), 1e-5 * scale) << "bin " << b;
    }
  }
}

void ExpectStreamEqualsWhole(const GyroRecord& rec, const CalibrationOptions& opt) {
  auto want = CalibrateRecord(rec, opt);
  ASSERT_TRUE(want.ok()) << want.status().message();
  auto s = WhittleRecordStream::Create(rec.gyro_names, rec.sample_period_s, rec.num_epochs() + 5, opt);
  ASSERT_TRUE(s.ok()) << s.status().message();
  PushInChunks(rec, [&](const auto& c) { ASSERT_TRUE((*s)->Push(c).ok()); });
  EXPECT_EQ((*s)->num_epochs(), rec.num_epochs());
  auto got = (*s)->Finish();
  ASSERT_TRUE(got.ok()) << got.status().message();
  // The Allan set: the octave accumulator of the whole-record path, pushed in chunks.
  ASSERT_EQ(got->acov.m, want->acov.m);
  EXPECT_TRUE(got->acov.diagonal_only);
  for (size_t k = 0; k < want->acov.ac.size(); ++k) {
    const Eigen::MatrixXd& w = want->acov.ac[k];
    EXPECT_LE((got->acov.ac[k] - w).cwiseAbs().maxCoeff(), 1e-13 * w.cwiseAbs().maxCoeff()) << "scale " << k;
  }
  EXPECT_EQ(got->screen.has_value(), want->screen.has_value());
  if (got->screen && want->screen) {
    EXPECT_EQ(got->screen->excluded, want->screen->excluded);
    ASSERT_EQ(got->screen->lines.size(), want->screen->lines.size());
    for (size_t k = 0; k < want->screen->lines.size(); ++k) {
      EXPECT_EQ(got->screen->lines[k].frequency_hz, want->screen->lines[k].frequency_hz);
    }
  }
  ASSERT_TRUE(got->whittle && want->whittle);
  const WhittleFitResult& a = *got->whittle;
  const WhittleFitResult& b = *want->whittle;
  EXPECT_EQ(a.q_structure, b.q_structure);
  EXPECT_EQ(a.factor_rank, b.factor_rank);
  const int g = rec.num_gyros();
  for (int i = 0; i < g; ++i) {
    for (int j = 0; j < g; ++j) {
      EXPECT_LE(std::abs(a.r_d(i, j) - b.r_d(i, j)), 1e-4 * b.r_d_stderr(i, j) + 1e-300) << i << "," << j;
      EXPECT_LE(std::abs(a.q_d(i, j) - b.q_d(i, j)), 1e-4 * b.q_d_stderr(i, j) + 1e-300) << i << "," << j;
    }
  }
  EXPECT_EQ(got->adequacy.has_value(), want->adequacy.has_value());
  if (got->adequacy && want->adequacy) EXPECT_EQ(got->adequacy->adequate, want->adequacy->adequate);
  EXPECT_EQ(got->notes.size(), want->notes.size());
}

TEST(WhittleRecordStream, CalibrationEqualsTheWholeRecordsWithALine) {
  ExpectStreamEqualsWhole(ToneRecord(3, (std::int64_t{1} << 17) + 5, 7), WhittleOptionsForTest());
}

TEST(WhittleRecordStream, CalibrationEqualsTheWholeRecordsWithoutTheMaskAndWithFourGyros) {
  CalibrationOptions opt = WhittleOptionsForTest();
  opt.whittle.mask.enabled = false;
  ExpectStreamEqualsWhole(ToneRecord(4, 90001, 9), opt);
}

TEST(WhittleRecordStream, BadInputIsRefusedAndTheStateKept) {
  const GyroRecord rec = ToneRecord(2, 40000, 2);
  auto bad_method = WhittleRecordStream::Create(rec.gyro_names, 0.01, 100, CalibrationOptions{});
  EXPECT_EQ(bad_method.status().code(), StatusCode::kInvalidArgument);
  auto s = WhittleRecordStream::Create(rec.gyro_names, rec.sample_period_s, 30000, WhittleOptionsForTest());
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE((*s)->Push(rec.samples.leftCols(1000)).ok());
  Eigen::MatrixXd nan = rec.samples.middleCols(1000, 10);
  nan(1, 4) = std::nan("");
  EXPECT_EQ((*s)->Push(nan).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*s)->Push(rec.samples.topRows(1)).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*s)->num_epochs(), 1000);
  EXPECT_EQ((*s)->Push(rec.samples.middleCols(1000, 29001)).code(), StatusCode::kOutOfRange);
  EXPECT_EQ((*s)->num_epochs(), 1000);
  // Too short for the streamed screen: the caller is told to calibrate the record whole.
  auto got = (*s)->Finish();
  EXPECT_EQ(got.status().code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace vgyro
