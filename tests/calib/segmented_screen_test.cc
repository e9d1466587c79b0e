// The scale screen on segment-pooled records (ScreenSegmentedScales, CalibrateSegmentedRecord): Welch windows
// inside one segment only, first differences never across a boundary, then the contiguous record's tests.
// Fixed seeds; 2 gyros at 100 Hz (tests/adequacy_sim.h), 2^18 samples.
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "adequacy_sim.h"
#include "vgyro/allan/allan.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/segmented_calibrate.h"

namespace vgyro {
namespace {

using testing::OutsideTerm;
using testing::OutsideTermSpec;

constexpr std::int64_t kN = std::int64_t{1} << 18;

// The record cut into consecutive pieces of `len` samples (no gaps), so that the contiguous record made of
// the segments' samples is the record itself.
std::vector<SampleSegment> Pieces(std::int64_t n, std::int64_t len, std::int64_t gap = 0) {
  std::vector<SampleSegment> s;
  for (std::int64_t b = 0; b + len <= n; b += len + gap) s.push_back({b, b + len});
  return s;
}

struct Screens {
  ScaleScreen seg, contiguous;
  std::vector<std::int64_t> m;
};

// The segmented screen and the contiguous screen of the same record, on the same scales (those the segments
// support), so that the excluded flags compare one to one.
Screens ScreenBoth(const GyroRecord& rec, const std::vector<SampleSegment>& segs) {
  Screens out;
  auto m = MakeSegmentScales("octave", SegmentLengths(segs), AllanEstimator::kOverlapping);
  EXPECT_TRUE(m.ok()) << m.status().message();
  out.m = *m;
  auto seg_set = ComputeSegmentedAllanCovariance(rec, segs, AllanEstimator::kOverlapping, *m, true);
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, *m, true);
  EXPECT_TRUE(seg_set.ok() && set.ok());
  auto a = ScreenSegmentedScales(rec, segs, *seg_set);
  auto b = ScreenScales(rec, *set);
  EXPECT_TRUE(a.ok()) << a.status().message();
  EXPECT_TRUE(b.ok()) << b.status().message();
  out.seg = *a;
  out.contiguous = *b;
  return out;
}

bool HasLine(const ScaleScreen& sc, int gyro, double f_hz, double tol_hz) {
  for (const SpectralLine& l : sc.lines) {
    if (l.gyro == gyro && std::fabs(l.frequency_hz - f_hz) < tol_hz) return true;
  }
  return false;
}

OutsideTermSpec Tone(double f_hz) {
  OutsideTermSpec spec;
  spec.kind = OutsideTerm::kTone;
  spec.relative_change = 1.0;  // doubles the Allan variance at its worst octave scale (gyro 0)
  spec.freq_hz = f_hz;
  return spec;
}

// 8 poses of 2^15 samples (15 Welch windows of 4096 each, 120 in all against 127 on the contiguous record):
// the 2 Hz tone on gyro 0 is found, only there, and the same scales are left out as on the contiguous record.
TEST(SegmentedScaleScreen, ToneFoundAndSameScalesAsTheContiguousRecord) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, kN, 7, Tone(2.0));
  const Screens s = ScreenBoth(rec, Pieces(kN, kN / 8));
  EXPECT_EQ(s.seg.num_segments, 8);
  EXPECT_EQ(s.seg.welch_window, 4096);
  EXPECT_EQ(s.seg.welch_segments_used, 8);
  EXPECT_EQ(s.contiguous.num_segments, 0);
  EXPECT_TRUE(HasLine(s.seg, 0, 2.0, 0.05));
  EXPECT_TRUE(HasLine(s.contiguous, 0, 2.0, 0.05));
  for (const SpectralLine& l : s.seg.lines) EXPECT_EQ(l.gyro, 0) << "line at " << l.frequency_hz << " Hz";
  EXPECT_GT(s.seg.num_excluded(), 0);
  ASSERT_EQ(s.seg.excluded.size(), s.m.size());
  for (size_t k = 0; k < s.m.size(); ++k) {
    EXPECT_EQ(s.seg.excluded[k], s.contiguous.excluded[k]) << "m = " << s.m[k] << ": " << s.seg.reasons[k] << " | "
                                                          << s.contiguous.reasons[k];
  }
  // The first differences of the 8 segments: 8 boundaries fewer than the contiguous record's.
  EXPECT_EQ(s.seg.num_differences, kN - 8);
}

// Poses shorter than the default window (3000 samples, 1000 between them): the window drops to 2048 (one per
// pose), the tone is still found, and the scales it biases are left out as on the contiguous record of the
// same samples (the poses joined, which puts phase jumps into the tone: its line is the same).
TEST(SegmentedScaleScreen, ShortPosesUseAShorterWindow) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord full = testing::SimulateWithOutsideTerm(model, kN, 9, Tone(4.0));
  const std::vector<SampleSegment> segs = Pieces(kN, 3000, 1000);
  auto m = MakeSegmentScales("octave", SegmentLengths(segs), AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok());
  auto set = ComputeSegmentedAllanCovariance(full, segs, AllanEstimator::kOverlapping, *m, true);
  ASSERT_TRUE(set.ok());
  auto sc = ScreenSegmentedScales(full, segs, *set);
  ASSERT_TRUE(sc.ok()) << sc.status().message();
  EXPECT_EQ(sc->num_segments, static_cast<int>(segs.size()));
  EXPECT_EQ(sc->welch_window, 2048);
  EXPECT_EQ(sc->welch_segments_used, static_cast<int>(segs.size()));
  EXPECT_TRUE(HasLine(*sc, 0, 4.0, 0.1));
  for (const SpectralLine& l : sc->lines) EXPECT_EQ(l.gyro, 0) << "line at " << l.frequency_hz << " Hz";
  EXPECT_GT(sc->num_excluded(), 0);
  // The joined samples as one record.
  GyroRecord joined;
  joined.sample_period_s = full.sample_period_s;
  joined.gyro_names = full.gyro_names;
  joined.samples.resize(2, static_cast<Eigen::Index>(segs.size()) * 3000);
  for (size_t s = 0; s < segs.size(); ++s) {
    joined.samples.middleCols(static_cast<Eigen::Index>(s) * 3000, 3000) = full.samples.middleCols(segs[s].begin, 3000);
  }
  auto jset = ComputeAllanCovariance(joined, AllanEstimator::kOverlapping, *m, true);
  ASSERT_TRUE(jset.ok());
  auto jsc = ScreenScales(joined, *jset);
  ASSERT_TRUE(jsc.ok());
  EXPECT_TRUE(HasLine(*jsc, 0, 4.0, 0.1));
  for (size_t k = 0; k < m->size(); ++k) EXPECT_EQ(sc->excluded[k], jsc->excluded[k]) << "m = " << (*m)[k];
}

// Shorter segments than one window are skipped (and counted); the rest still give the line.
TEST(SegmentedScaleScreen, SegmentsShorterThanAWindowAreSkipped) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, kN, 7, Tone(2.0));
  std::vector<SampleSegment> segs = Pieces(kN / 2, kN / 8);        // 4 long poses
  for (const SampleSegment& s : Pieces(kN / 2, 3000, 3000)) segs.push_back({s.begin + kN / 2, s.end + kN / 2});
  const Screens s = ScreenBoth(rec, segs);
  EXPECT_EQ(s.seg.num_segments, static_cast<int>(segs.size()));
  EXPECT_EQ(s.seg.welch_window, 4096);
  EXPECT_EQ(s.seg.welch_segments_used, 4);
  EXPECT_TRUE(HasLine(s.seg, 0, 2.0, 0.05));
  EXPECT_GT(s.seg.num_excluded(), 0);
  // With the periodogram, the colour test reads the Welch segments' differences only.
  EXPECT_EQ(s.seg.num_differences, 4 * (kN / 8 - 1));
}

// Too short for any test: 40-sample pieces hold no window of >= 64 and are shorter than the colour test's
// 4 L + 2 samples: no line test, no autocovariance, nothing excluded, and the report says so.
TEST(SegmentedScaleScreen, SegmentsTooShortForEitherTest) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, std::int64_t{1} << 16, 3, Tone(2.0));
  const std::vector<SampleSegment> segs = Pieces(rec.samples.cols(), 40, 10);
  auto m = MakeSegmentScales("octave", SegmentLengths(segs), AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok()) << m.status().message();
  auto set = ComputeSegmentedAllanCovariance(rec, segs, AllanEstimator::kOverlapping, *m, true);
  ASSERT_TRUE(set.ok());
  auto sc = ScreenSegmentedScales(rec, segs, *set);
  ASSERT_TRUE(sc.ok()) << sc.status().message();
  EXPECT_EQ(sc->welch_window, 0);
  EXPECT_EQ(sc->welch_segments_used, 0);
  EXPECT_EQ(sc->colour_segments_used, 0);
  EXPECT_EQ(sc->num_differences, 0);
  EXPECT_TRUE(sc->lines.empty());
  EXPECT_EQ(sc->num_excluded(), 0);
  for (const GyroColour& c : sc->colour) EXPECT_TRUE(c.gamma_d.empty());
}

TEST(SegmentedScaleScreen, RejectsOverlappingOrOutsideSegments) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, 10000, 3, OutsideTermSpec{});
  EXPECT_FALSE(ScreenSegmentedRecordStats(rec, {{0, 6000}, {5000, 9000}}).ok());
  EXPECT_FALSE(ScreenSegmentedRecordStats(rec, {{0, 6000}, {7000, 10001}}).ok());
  EXPECT_TRUE(ScreenSegmentedRecordStats(rec, {{0, 6000}, {6000, 10000}}).ok());
}

// Without a tone (white noise + random walk only), 5 seeds: neither screen finds a line or excludes a scale.
// Per record the false-alarm rate is line_false_alarm (1e-3) plus 7e-6 per lag and gyro, as for contiguous
// records, so 5 clean records pass with probability > 0.99.
TEST(SegmentedScaleScreen, NothingExcludedWithoutATone) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  for (std::uint64_t seed = 11; seed < 16; ++seed) {
    const GyroRecord rec = testing::SimulateWithOutsideTerm(model, kN, seed, OutsideTermSpec{});
    const Screens s = ScreenBoth(rec, Pieces(kN, 20000, 500));
    EXPECT_GT(s.seg.welch_segments_used, 0);
    EXPECT_TRUE(s.seg.lines.empty()) << seed << ": line at " << s.seg.lines[0].frequency_hz << " Hz";
    EXPECT_EQ(s.seg.num_excluded(), 0) << seed;
    EXPECT_EQ(s.contiguous.num_excluded(), 0) << seed;
  }
}

// One segment covering a rate record: the screen of the contiguous record (same lines, same exclusions,
// the same lag autocorrelations to rounding).
TEST(SegmentedScaleScreen, OneSegmentIsTheContiguousScreen) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, kN, 7, Tone(2.0));
  const Screens s = ScreenBoth(rec, {{0, kN}});
  ASSERT_EQ(s.seg.lines.size(), s.contiguous.lines.size());
  for (size_t i = 0; i < s.seg.lines.size(); ++i) {
    EXPECT_EQ(s.seg.lines[i].frequency_hz, s.contiguous.lines[i].frequency_hz);
    EXPECT_NEAR(s.seg.lines[i].power_rad2_per_s2, s.contiguous.lines[i].power_rad2_per_s2,
                1e-9 * s.contiguous.lines[i].power_rad2_per_s2);
  }
  EXPECT_EQ(s.seg.excluded, s.contiguous.excluded);
  ASSERT_EQ(s.seg.colour.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    ASSERT_EQ(s.seg.colour[i].rho_d.size(), s.contiguous.colour[i].rho_d.size());
    for (size_t l = 0; l < s.seg.colour[i].rho_d.size(); ++l) {
      EXPECT_NEAR(s.seg.colour[i].rho_d[l], s.contiguous.colour[i].rho_d[l], 1e-9);
    }
  }
}

// CalibrateSegmentedRecord runs the screen (joint fit default): the line is reported, its scales are left
// out of the fit and listed, and a note says how the statistics were pooled.
TEST(SegmentedScaleScreen, CalibrateSegmentedRecordLeavesOutTheToneScales) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(2);
  const GyroRecord rec = testing::SimulateWithOutsideTerm(model, kN, 7, Tone(2.0));
  CalibrationOptions opt;
  opt.require_identified_q = false;
  auto cal = CalibrateSegmentedRecord(rec, Pieces(kN, kN / 8), opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->screen.has_value());
  EXPECT_TRUE(HasLine(*cal->screen, 0, 2.0, 0.05));
  EXPECT_FALSE(cal->excluded_tau_s.empty());
  EXPECT_EQ(cal->model.fit_info().adequacy.excluded_tau_s.size(), cal->excluded_tau_s.size());
  bool note = false;
  for (const std::string& n : cal->notes) note = note || n.find("scale screen pooled over 8 segments") == 0;
  EXPECT_TRUE(note);
  ASSERT_TRUE(cal->adequacy.has_value());
  EXPECT_TRUE(cal->adequacy->adequate) << cal->adequacy->Summary(rec.gyro_names);
  // Switched off: every scale is fitted.
  opt.screen_scales = false;
  auto plain = CalibrateSegmentedRecord(rec, Pieces(kN, kN / 8), opt);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->screen.has_value());
  EXPECT_TRUE(plain->excluded_tau_s.empty());
}

}  // namespace
}  // namespace vgyro
