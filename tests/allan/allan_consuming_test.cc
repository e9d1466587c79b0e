// ComputeAllanCovarianceConsuming (vgyro/allan/allan.h): the record's storage reused for the cumulative sum.
// The results must be bit-identical to ComputeAllanCovariance on the same record (the same arithmetic in the
// same order, only in place), for every kernel path: one gyro (segmented Kahan sum), 2..8 gyros (the AVX2 path
// where the machine has it), more than 8 gyros (portable), angle input and the non-overlapping estimator
// (which delegate); and the record is released in every case, errors included.
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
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

}  // namespace
