#include <gtest/gtest.h>

#include "vgyro/core/status.h"
#include "vgyro/core/units.h"

namespace vgyro {
namespace {

TEST(Status, CodesAndMessages) {
  Status s = OutOfRangeError("need 16 samples, have 8");
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kOutOfRange);
  EXPECT_EQ(s.ToString(), "kOutOfRange: need 16 samples, have 8");
  StatusOr<int> v = 3;
  EXPECT_TRUE(v.ok());
  EXPECT_EQ(*v, 3);
  StatusOr<int> e = InvalidArgumentError("x");
  EXPECT_EQ(e.status().code(), StatusCode::kInvalidArgument);
}

TEST(Units, DatasheetRoundTrips) {
  // 1 deg/sqrt(h) = (pi/180)/60 rad/sqrt(s): R = 8.4616e-8 rad^2/s (independent arithmetic).
  const double r = ArwDegPerSqrtHToPsd(1.0);
  EXPECT_NEAR(r, std::pow(kPi / 180.0 / 60.0, 2), 1e-22);
  EXPECT_NEAR(PsdToArwDegPerSqrtH(r), 1.0, 1e-12);
  const double q = RrwDegPerHPerSqrtHToPsd(2.5);
  EXPECT_NEAR(q / std::pow(2.5 * kPi / 180.0 / std::pow(3600.0, 1.5), 2), 1.0, 1e-14);
  EXPECT_NEAR(PsdToRrwDegPerHPerSqrtH(q), 2.5, 1e-12);
  EXPECT_NEAR(DegPerHToRadPerS(3600.0), kPi / 180.0, 1e-15);
  EXPECT_NEAR(RadPerSToDegPerS(kPi), 180.0, 1e-12);
  EXPECT_DOUBLE_EQ(ArwPsdToPerSample(2.0, 0.01), 200.0);
  EXPECT_DOUBLE_EQ(RrwPsdToPerSample(2.0, 0.01), 0.02);
  EXPECT_DOUBLE_EQ(ArwPerSampleToPsd(ArwPsdToPerSample(3.0, 0.1), 0.1), 3.0);
  EXPECT_DOUBLE_EQ(RrwPerSampleToPsd(RrwPsdToPerSample(3.0, 0.1), 0.1), 3.0);
  EXPECT_EQ(ParseRateUnit("deg/h").value(), RateUnit::kDegPerH);
  EXPECT_EQ(ParseRateUnit("furlong").status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vgyro
