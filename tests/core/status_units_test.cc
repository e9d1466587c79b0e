#include <cmath>
#include <string>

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

// Every factory gives its code and keeps the message; ToString / WithPrefix / StatusCodeName; a StatusOr
// built from an OK Status has no value and says so (kInternal); the two macros return early on errors.
TEST(Status, EveryFactoryAndHelper) {
  struct Case { Status s; StatusCode code; const char* name; };
  const Case cases[] = {{InvalidArgumentError("m"), StatusCode::kInvalidArgument, "kInvalidArgument"},
                        {OutOfRangeError("m"), StatusCode::kOutOfRange, "kOutOfRange"},
                        {FailedPreconditionError("m"), StatusCode::kFailedPrecondition, "kFailedPrecondition"},
                        {NotFoundError("m"), StatusCode::kNotFound, "kNotFound"},
                        {DataLossError("m"), StatusCode::kDataLoss, "kDataLoss"},
                        {InternalError("m"), StatusCode::kInternal, "kInternal"}};
  for (const Case& c : cases) {
    EXPECT_FALSE(c.s.ok()) << c.name;
    EXPECT_EQ(c.s.code(), c.code) << c.name;
    EXPECT_EQ(c.s.message(), "m") << c.name;
    EXPECT_STREQ(StatusCodeName(c.code), c.name);
    EXPECT_EQ(c.s.ToString(), std::string(c.name) + ": m");
    const Status p = c.s.WithPrefix("file.csv:3: ");
    EXPECT_EQ(p.code(), c.code);
    EXPECT_EQ(p.message(), "file.csv:3: m");
  }
  const Status ok = OkStatus();
  EXPECT_TRUE(ok.ok());
  EXPECT_EQ(ok.code(), StatusCode::kOk);
  EXPECT_EQ(ok.ToString(), "OK");
  EXPECT_TRUE(ok.WithPrefix("x: ").ok());
  EXPECT_EQ(ok.WithPrefix("x: ").message(), "");
  EXPECT_STREQ(StatusCodeName(StatusCode::kOk), "OK");
  StatusOr<int> from_ok = OkStatus();
  EXPECT_FALSE(from_ok.ok());
  EXPECT_EQ(from_ok.status().code(), StatusCode::kInternal);
  StatusOr<std::string> moved = std::string("abc");
  EXPECT_EQ(moved->size(), 3u);
  EXPECT_EQ(std::move(moved).value(), "abc");
}

Status ReturnsEarly(bool fail, int* reached) {
  VGYRO_RETURN_IF_ERROR(fail ? NotFoundError("gone") : OkStatus());
  *reached = 1;
  auto make = [fail]() -> StatusOr<int> {
    if (fail) return DataLossError("never");
    return 7;
  };
  VGYRO_ASSIGN_OR_RETURN(int v, make());
  *reached = v;
  return OkStatus();
}

TEST(Status, Macros) {
  int reached = 0;
  const Status s = ReturnsEarly(true, &reached);
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_EQ(reached, 0);
  EXPECT_TRUE(ReturnsEarly(false, &reached).ok());
  EXPECT_EQ(reached, 7);
}

// Every helper of units.h against arithmetic written out here (1 deg = pi/180 rad, 1 h = 3600 s).
TEST(Units, EveryHelper) {
  const double d2r = 3.14159265358979323846 / 180.0;
  for (const char* t : {"rad/s", "deg/s", "dps", "deg/h", "dph"}) EXPECT_TRUE(ParseRateUnit(t).ok()) << t;
  EXPECT_EQ(*ParseRateUnit("rad/s"), RateUnit::kRadPerS);
  EXPECT_EQ(*ParseRateUnit("dps"), RateUnit::kDegPerS);
  EXPECT_EQ(*ParseRateUnit("deg/s"), RateUnit::kDegPerS);
  EXPECT_EQ(*ParseRateUnit("dph"), RateUnit::kDegPerH);
  EXPECT_FALSE(ParseRateUnit("Deg/s").ok());   // case matters
  EXPECT_FALSE(ParseRateUnit("").ok());
  EXPECT_NE(ParseRateUnit("rpm").status().message().find("rpm"), std::string::npos);
  EXPECT_STREQ(RateUnitName(RateUnit::kRadPerS), "rad/s");
  EXPECT_STREQ(RateUnitName(RateUnit::kDegPerS), "deg/s");
  EXPECT_STREQ(RateUnitName(RateUnit::kDegPerH), "deg/h");
  for (RateUnit u : {RateUnit::kRadPerS, RateUnit::kDegPerS, RateUnit::kDegPerH}) {
    EXPECT_EQ(*ParseRateUnit(RateUnitName(u)), u);
  }
  EXPECT_EQ(RateUnitToRadPerS(RateUnit::kRadPerS), 1.0);
  EXPECT_NEAR(RateUnitToRadPerS(RateUnit::kDegPerS), d2r, 1e-17);
  EXPECT_NEAR(RateUnitToRadPerS(RateUnit::kDegPerH), d2r / 3600.0, 1e-20);
  EXPECT_NEAR(DegPerSToRadPerS(90.0), 3.14159265358979323846 / 2, 1e-15);
  EXPECT_NEAR(RadPerSToDegPerS(DegPerSToRadPerS(12.5)), 12.5, 1e-13);
  EXPECT_NEAR(RadPerSToDegPerH(d2r / 3600.0), 1.0, 1e-13);
  EXPECT_NEAR(DegPerHToRadPerS(RadPerSToDegPerH(1e-5)), 1e-5, 1e-18);
  EXPECT_NEAR(kRadToDeg * kDegToRad, 1.0, 1e-15);
  EXPECT_EQ(kSecondsPerHour, 3600.0);
  // A 0.15 deg/sqrt(h) ARW: sqrt(R) = 0.15 (pi/180) / 60 rad/sqrt(s).
  EXPECT_NEAR(std::sqrt(ArwDegPerSqrtHToPsd(0.15)), 0.15 * d2r / 60.0, 1e-18);
  EXPECT_NEAR(PsdToArwDegPerSqrtH(ArwDegPerSqrtHToPsd(0.15)), 0.15, 1e-14);
  // A 3 deg/h/sqrt(h) RRW: sqrt(Q) = 3 (pi/180) / 3600^1.5 rad/s^1.5.
  EXPECT_NEAR(std::sqrt(RrwDegPerHPerSqrtHToPsd(3.0)) / (3.0 * d2r / (3600.0 * 60.0)), 1.0, 1e-14);
  EXPECT_NEAR(ArwPerSampleToPsd(5.0, 0.01), 0.05, 1e-16);
  EXPECT_NEAR(RrwPerSampleToPsd(5.0, 0.01), 500.0, 1e-12);
}

}  // namespace
}  // namespace vgyro
