// ComputeAllanCovarianceConsuming (vgyro/allan/allan.h): the record's storage reused for the cumulative sum.
// The results must be bit-identical to ComputeAllanCovariance on the same record (the same arithmetic in the
// same order, only in place), for every kernel path: one gyro (segmented Kahan sum), 2..8 gyros (the AVX2 path
// where the machine has it), more than 8 gyros (portable), angle input and the non-overlapping estimator
// (which delegate); and the record is released in every case, errors included. The same for the pooled
// statistics of a segmented record (ComputeSegmentedAllanCovarianceConsuming, vgyro/allan/segmented_allan.h),
// whose segments' cumulative sums are written over the record's storage.
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/models/simulator.h"

namespace {

vgyro::GyroRecord MakeRecord(int g, Eigen::Index n, vgyro::InputKind kind, std::uint64_t seed) {
  vgyro::GyroRecord rec;
  rec.sample_period_s = 0.01;
  rec.kind = kind;
  rec.samples.resize(g, n);
  vgyro::NormalRng rng(seed);
  rng.FillNormal(rec.samples.data(), rec.samples.size());
  rec.samples.array() += 0.3;  // an offset: the centring is exercised
  for (int i = 0; i < g; ++i) rec.gyro_names.push_back("gyro" + std::to_string(i));
  return rec;
}

void ExpectSameAsCopying(int g, Eigen::Index n, vgyro::InputKind kind, vgyro::AllanEstimator est, bool full) {
  SCOPED_TRACE("g = " + std::to_string(g) + ", n = " + std::to_string(n) + ", " + vgyro::AllanEstimatorName(est) +
               (kind == vgyro::InputKind::kAngle ? ", angle" : ", rate") + (full ? ", full" : ", diagonal"));
  const vgyro::GyroRecord rec = MakeRecord(g, n, kind, 11 + static_cast<std::uint64_t>(g));
  auto m = vgyro::MakeScales("octave", n - (kind == vgyro::InputKind::kAngle ? 1 : 0), est);
  ASSERT_TRUE(m.ok()) << m.status().message();
  if (est == vgyro::AllanEstimator::kNonOverlapping) m->push_back(3);  // a non-octave scale (direct path)
  auto want = vgyro::ComputeAllanCovariance(rec, est, *m, full);
  ASSERT_TRUE(want.ok()) << want.status().message();
  vgyro::GyroRecord consumed = rec;
  auto got = vgyro::ComputeAllanCovarianceConsuming(&consumed, est, *m, full);
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(consumed.samples.size(), 0);
  EXPECT_EQ(got->gyro_names, rec.gyro_names);
  EXPECT_EQ(got->num_samples, want->num_samples);
  ASSERT_EQ(got->m, want->m);
  EXPECT_EQ(got->count, want->count);
  for (size_t k = 0; k < want->num_scales(); ++k) {
    for (int i = 0; i < g; ++i) {
      for (int j = 0; j < g; ++j) {
        // Bit for bit: == on doubles, no tolerance.
        EXPECT_EQ(got->ac[k](i, j), want->ac[k](i, j)) << "scale " << want->m[k] << " entry " << i << "," << j;
      }
    }
  }
}

TEST(AllanConsuming, OverlappingRateIsBitIdenticalOnEveryKernelPath) {
  ExpectSameAsCopying(1, 5003, vgyro::InputKind::kRate, vgyro::AllanEstimator::kOverlapping, true);
  ExpectSameAsCopying(3, 4099, vgyro::InputKind::kRate, vgyro::AllanEstimator::kOverlapping, true);
  ExpectSameAsCopying(6, 4096, vgyro::InputKind::kRate, vgyro::AllanEstimator::kOverlapping, false);
  ExpectSameAsCopying(8, 2050, vgyro::InputKind::kRate, vgyro::AllanEstimator::kOverlapping, true);
  ExpectSameAsCopying(11, 2049, vgyro::InputKind::kRate, vgyro::AllanEstimator::kOverlapping, true);
}

TEST(AllanConsuming, OtherEstimatorsAndAngleInputDelegate) {
  ExpectSameAsCopying(3, 4099, vgyro::InputKind::kAngle, vgyro::AllanEstimator::kOverlapping, true);
  ExpectSameAsCopying(3, 4099, vgyro::InputKind::kRate, vgyro::AllanEstimator::kNonOverlapping, true);
  ExpectSameAsCopying(1, 4099, vgyro::InputKind::kAngle, vgyro::AllanEstimator::kNonOverlapping, true);
}

TEST(AllanConsuming, ErrorsReleaseTheRecordAndNameTheGyro) {
  vgyro::GyroRecord rec = MakeRecord(2, 1000, vgyro::InputKind::kRate, 5);
  rec.samples(1, 17) = std::numeric_limits<double>::quiet_NaN();
  auto got = vgyro::ComputeAllanCovarianceConsuming(&rec, vgyro::AllanEstimator::kOverlapping, {2, 4});
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), vgyro::StatusCode::kInvalidArgument);
  EXPECT_NE(got.status().message().find("gyro1"), std::string::npos) << got.status().message();
  EXPECT_EQ(rec.samples.size(), 0);
  // A scale the record cannot hold: the same error as the copying call.
  vgyro::GyroRecord small = MakeRecord(2, 10, vgyro::InputKind::kRate, 6);
  auto want = vgyro::ComputeAllanCovariance(small, vgyro::AllanEstimator::kOverlapping, {8});
  auto got2 = vgyro::ComputeAllanCovarianceConsuming(&small, vgyro::AllanEstimator::kOverlapping, {8});
  ASSERT_FALSE(want.ok());
  ASSERT_FALSE(got2.ok());
  EXPECT_EQ(got2.status().message(), want.status().message());
  EXPECT_EQ(small.samples.size(), 0);
}

void ExpectSameSets(const vgyro::AllanCovarianceSet& got, const vgyro::AllanCovarianceSet& want) {
  EXPECT_EQ(got.gyro_names, want.gyro_names);
  EXPECT_EQ(got.num_samples, want.num_samples);
  EXPECT_EQ(got.segment_lengths, want.segment_lengths);
  ASSERT_EQ(got.m, want.m);
  EXPECT_EQ(got.count, want.count);
  for (size_t k = 0; k < want.num_scales(); ++k) {
    ASSERT_EQ(got.ac[k].rows(), want.ac[k].rows());
    for (Eigen::Index i = 0; i < want.ac[k].rows(); ++i) {
      for (Eigen::Index j = 0; j < want.ac[k].cols(); ++j) {
        EXPECT_EQ(got.ac[k](i, j), want.ac[k](i, j)) << "scale " << want.m[k] << " entry " << i << "," << j;
      }
    }
  }
}

void ExpectSegmentedSameAsCopying(int g, Eigen::Index n, const std::vector<vgyro::SampleSegment>& segs,
                                  vgyro::AllanEstimator est, bool full) {
  SCOPED_TRACE("g = " + std::to_string(g) + ", n = " + std::to_string(n) + ", first segment at " +
               std::to_string(segs.front().begin) + ", " + vgyro::AllanEstimatorName(est));
  const vgyro::GyroRecord rec = MakeRecord(g, n, vgyro::InputKind::kRate, 21 + static_cast<std::uint64_t>(g));
  auto m = vgyro::MakeSegmentScales("octave", vgyro::SegmentLengths(segs), est);
  ASSERT_TRUE(m.ok()) << m.status().message();
  auto want = vgyro::ComputeSegmentedAllanCovariance(rec, segs, est, *m, full);
  ASSERT_TRUE(want.ok()) << want.status().message();
  vgyro::GyroRecord consumed = rec;
  auto got = vgyro::ComputeSegmentedAllanCovarianceConsuming(&consumed, segs, est, *m, full);
  ASSERT_TRUE(got.ok()) << got.status().message();
  EXPECT_EQ(consumed.samples.size(), 0);
  ExpectSameSets(*got, *want);
}

TEST(AllanConsuming, SegmentedOverlappingIsBitIdentical) {
  using S = std::vector<vgyro::SampleSegment>;
  const auto ov = vgyro::AllanEstimator::kOverlapping;
  // The first segment at epoch 0 (the storage grows by one column), touching segments (each sum written over
  // the previous segment's last column), a gap, a segment too short for the long scales, the record's end.
  for (int g : {1, 3, 6, 11}) {
    ExpectSegmentedSameAsCopying(g, 3000, S{{0, 1000}, {1000, 1700}, {1750, 1760}, {1800, 3000}}, ov, true);
    ExpectSegmentedSameAsCopying(g, 3000, S{{5, 1200}, {1200, 2999}}, ov, g != 6);
    ExpectSegmentedSameAsCopying(g, 2048, S{{0, 2048}}, ov, true);  // one segment: the whole record
  }
}

TEST(AllanConsuming, SegmentedNonOverlappingDelegatesAndErrorsReleaseTheRecord) {
  using S = std::vector<vgyro::SampleSegment>;
  ExpectSegmentedSameAsCopying(3, 3000, S{{0, 1000}, {1200, 3000}}, vgyro::AllanEstimator::kNonOverlapping, true);
  // A missing sample in the second segment: the copying call's error, and the record released.
  vgyro::GyroRecord rec = MakeRecord(2, 1000, vgyro::InputKind::kRate, 7);
  rec.samples(1, 617) = std::numeric_limits<double>::quiet_NaN();
  const S segs{{0, 400}, {500, 1000}};
  auto want = vgyro::ComputeSegmentedAllanCovariance(rec, segs, vgyro::AllanEstimator::kOverlapping, {2, 4});
  auto got = vgyro::ComputeSegmentedAllanCovarianceConsuming(&rec, segs, vgyro::AllanEstimator::kOverlapping, {2, 4});
  ASSERT_FALSE(want.ok());
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), want.status().code());
  EXPECT_EQ(got.status().message(), want.status().message());
  EXPECT_EQ(rec.samples.size(), 0);
}

}  // namespace
