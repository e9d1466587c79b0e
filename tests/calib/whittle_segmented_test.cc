// The whittle method on the segments of a record (ComputeSegmentedWhittleSpectrum, CalibrateSegmentedRecord with
// method whittle): each segment's differences transformed on its own and the bins pooled.
// - One segment covering the record gives the record's spectrum exactly (the same transform and bins).
// - Three segments cut from a simulated record (gaps between them) recover R and Q within 3.5 standard errors
//   (two fixed seeds, 3 gyros: 24 checks, a false alarm below 1 %), and their standard errors are below 0.8 of
//   those of the first segment alone (three equal segments: about 1/sqrt(3) = 0.58 for Q, whose information grows
//   with the duration). Using only one segment's bins fails the second check; a spectrum across a gap is not
//   what the pooled one computes (the first check's counts).
#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "adequacy_sim.h"
#include "simulate_record.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/segmented_calibrate.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/calib/whittle_mask.h"

namespace vgyro {
namespace {

TEST(WhittleSegmented, OneSegmentIsTheRecordsSpectrum) {
  const GyroRecord rec = testing::SimulateRecord(testing::AdequacyTestModel(3), 50021, 3);
  auto whole = ComputeWhittleSpectrum(rec);
  auto pooled = ComputeSegmentedWhittleSpectrum(rec, {{0, rec.num_epochs()}});
  ASSERT_TRUE(whole.ok() && pooled.ok()) << pooled.status().message();
  EXPECT_EQ(pooled->num_samples, whole->num_samples);
  EXPECT_EQ(pooled->num_frequencies, whole->num_frequencies);
  EXPECT_EQ(pooled->count, whole->count);
  EXPECT_EQ(pooled->a, whole->a);
  EXPECT_EQ(pooled->omega, whole->omega);
  EXPECT_EQ(pooled->variance_inflation, whole->variance_inflation);
  ASSERT_EQ(pooled->periodogram.size(), whole->periodogram.size());
  for (size_t b = 0; b < whole->periodogram.size(); ++b) EXPECT_EQ(pooled->periodogram[b], whole->periodogram[b]);
  std::vector<double> lo, hi;
  WhittleBinFrequencies(*whole, &lo, &hi);
  EXPECT_EQ(pooled->low_hz, lo);
  EXPECT_EQ(pooled->high_hz, hi);
  EXPECT_EQ(pooled->num_segments, 1);
}

TEST(WhittleSegmented, SegmentsShorterThan64AreCountedAndNoSegmentIsAnError) {
  const GyroRecord rec = testing::SimulateRecord(testing::AdequacyTestModel(2), 20000, 4);
  std::int64_t left_out = 0;
  auto sp = ComputeSegmentedWhittleSpectrum(rec, {{0, 50}, {100, 10000}, {10010, 10060}}, {}, &left_out);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  EXPECT_EQ(left_out, 100);
  EXPECT_EQ(sp->num_segments, 1);
  EXPECT_EQ(ComputeSegmentedWhittleSpectrum(rec, {{0, 50}}).status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(ComputeSegmentedWhittleSpectrum(rec, {{100, 200}, {150, 300}}).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WhittleSegmented, PooledSegmentsRecoverTheModelWithTheirCombinedInformation) {
  const ArrayNoiseModel model = testing::AdequacyTestModel(3);
  const Eigen::MatrixXd r = model.R_per_sample(), q = model.Q_per_sample();
  const std::int64_t s = std::int64_t{1} << 18;
  const std::vector<SampleSegment> segs = {{0, s}, {s + 500, 2 * s + 500}, {2 * s + 3000, 3 * s + 3000}};
  CalibrationOptions opt;
  opt.method = CalibrationMethod::kWhittle;
  opt.require_identified_q = false;
  opt.whittle.q_structure = QStructure::kFull;
  for (std::uint64_t seed : {21u, 22u}) {
    const GyroRecord rec = testing::SimulateRecord(model, 3 * s + 3000, seed);
    auto pooled = CalibrateSegmentedRecord(rec, segs, opt);
    ASSERT_TRUE(pooled.ok()) << pooled.status().message();
    ASSERT_TRUE(pooled->whittle.has_value());
    GyroRecord first = rec;
    first.samples = rec.samples.leftCols(s);
    auto one = CalibrateRecord(first, opt);
    ASSERT_TRUE(one.ok()) << one.status().message();
    const WhittleFitResult& w = *pooled->whittle;
    for (int i = 0; i < 3; ++i) {
      EXPECT_LE(std::abs(w.r_d(i, i) - r(i, i)), 3.5 * w.r_d_stderr(i, i)) << "seed " << seed << " gyro " << i;
      EXPECT_LE(std::abs(w.q_d(i, i) - q(i, i)), 3.5 * w.q_d_stderr(i, i)) << "seed " << seed << " gyro " << i;
      EXPECT_LT(w.q_d_stderr(i, i), 0.8 * one->whittle->q_d_stderr(i, i)) << "seed " << seed << " gyro " << i;
      EXPECT_LT(w.r_d_stderr(i, i), 0.8 * one->whittle->r_d_stderr(i, i)) << "seed " << seed << " gyro " << i;
    }
    bool noted = false;
    for (const auto& n : pooled->notes) noted = noted || n.find("whittle likelihood summed over 3 segments") == 0;
    EXPECT_TRUE(noted);
  }
}

}  // namespace
}  // namespace vgyro
