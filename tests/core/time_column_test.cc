// TimeColumn (vgyro/core/time_column.h): every time reads back bit-identical, compact on regular grids, a block
// of doubles where a time is off the grid (gaps, a rate change), a plain array for jitter; and ReadRecord's
// overload that fills one instead of GyroRecord::time_s.
#include "vgyro/core/time_column.h"

#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

std::uint64_t Bits(double x) {
  std::uint64_t u;
  std::memcpy(&u, &x, sizeof u);
  return u;
}

// Decimal time stamps as a logger prints them (microseconds) and the reader parses them.
double Decimal(double t) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6f", t);
  return std::strtod(buf, nullptr);
}

// Appends v and checks every time, its ToVector and that a copy reads the same.
void ExpectExact(const std::vector<double>& v, TimeColumn* c) {
  for (double t : v) c->Append(t);
  ASSERT_EQ(c->size(), static_cast<std::int64_t>(v.size()));
  const Eigen::VectorXd all = c->ToVector();
  ASSERT_EQ(all.size(), c->size());
  for (std::int64_t k = 0; k < c->size(); ++k) {
    ASSERT_EQ(Bits((*c)(k)), Bits(v[static_cast<std::size_t>(k)])) << "epoch " << k;
    ASSERT_EQ(Bits(all[k]), Bits(v[static_cast<std::size_t>(k)])) << "epoch " << k;
  }
}

TEST(TimeColumn, RegularDecimalGridsAreExactInLessThanTwoBytesAnEpoch) {
  const std::int64_t n = 200000;
  for (const double t0 : {0.0, 1000.0, 1.7e9, -3.25}) {
    for (const double T : {1.0, 0.01, 0.0025, 1.0 / 400.0}) {
      std::vector<double> v(static_cast<std::size_t>(n));
      for (std::int64_t k = 0; k < n; ++k) v[static_cast<std::size_t>(k)] = Decimal(t0 + static_cast<double>(k) * T);
      TimeColumn c;
      ExpectExact(v, &c);
      c.ShrinkToFit();
      // 1 byte an epoch and 20 bytes per 64, unless the grid needs its blocks of doubles (seen as > 2 bytes).
      EXPECT_TRUE(c.compact()) << "t0 " << t0 << " T " << T;
      EXPECT_LT(c.bytes(), 2 * n) << "t0 " << t0 << " T " << T;
      for (std::int64_t k = 0; k < n; k += 997) EXPECT_EQ(Bits(c(k)), Bits(v[static_cast<std::size_t>(k)]));
    }
  }
}

TEST(TimeColumn, GapsAndARateChangeKeepTheirBlocksAsDoubles) {
  std::vector<double> v;
  double t = 5.0;
  for (std::int64_t k = 0; k < 100000; ++k) {
    v.push_back(Decimal(t));
    t += k < 60000 ? 0.01 : 0.02;             // a rate change
    if (k % 9973 == 100) t += 0.37;           // gaps
  }
  TimeColumn c;
  ExpectExact(v, &c);
  EXPECT_TRUE(c.compact());
  EXPECT_LT(c.bytes(), 3 * static_cast<std::int64_t>(v.size()));
}

TEST(TimeColumn, JitterTurnsItIntoAPlainArray) {
  std::mt19937_64 gen(3);
  std::normal_distribution<double> jitter(0.0, 1e-5);
  std::vector<double> v;
  for (std::int64_t k = 0; k < 50000; ++k) v.push_back(0.01 * static_cast<double>(k) + jitter(gen));
  TimeColumn c;
  ExpectExact(v, &c);
  EXPECT_FALSE(c.compact());
  c.ShrinkToFit();
  EXPECT_EQ(c.bytes(), 8 * static_cast<std::int64_t>(v.size()));
}

TEST(TimeColumn, SignsZerosAndTheBinadesAreBitExact) {
  // -0.0 then 0.0, a grid crossing zero and the powers of two, a denormal step, huge times.
  std::vector<double> v{-0.0, 0.0};
  for (int k = -300; k < 300; ++k) v.push_back(Decimal(0.125 * k + 0.001));
  for (int k = 0; k < 200; ++k) v.push_back(std::ldexp(1.0, k - 100));
  for (int k = 0; k < 200; ++k) v.push_back(4.9e-324 * k);
  for (int k = 0; k < 200; ++k) v.push_back(1e300 + 1e285 * k);
  TimeColumn c;
  ExpectExact(v, &c);
  TimeColumn plain(Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size())));
  EXPECT_FALSE(plain.compact());
  for (std::size_t k = 0; k < v.size(); ++k) ASSERT_EQ(Bits(plain(static_cast<std::int64_t>(k))), Bits(v[k]));
}

TEST(TimeColumn, ReadRecordFillsItInsteadOfTimeS) {
  const std::string path = ::testing::TempDir() + "vgyro_tc_" + std::to_string(::getpid()) + ".csv";
  {
    std::ofstream f(path);
    f << "t_s,a,b\n";
    char buf[64];
    for (int k = 0; k < 70000; ++k) {
      const double t = 12.5 + 0.01 * k + (k >= 50000 ? 1.0 : 0.0);  // one gap
      std::snprintf(buf, sizeof buf, "%.10g", t);
      f << buf << "," << 1e-3 * (k % 7) << "," << -1e-3 * (k % 5) << "\n";
    }
  }
  TimingReport plain_timing, compact_timing;
  auto plain = ReadRecord(path, ReadOptions(), &plain_timing);
  ASSERT_TRUE(plain.ok()) << plain.status().message();
  TimeColumn times;
  auto compact = ReadRecord(path, ReadOptions(), &compact_timing, &times);
  ASSERT_TRUE(compact.ok()) << compact.status().message();
  EXPECT_EQ(compact->time_s.size(), 0);
  ASSERT_EQ(times.size(), plain->time_s.size());
  EXPECT_TRUE(times.compact());
  for (std::int64_t k = 0; k < times.size(); ++k) ASSERT_EQ(Bits(times(k)), Bits(plain->time_s[k])) << k;
  EXPECT_EQ(compact->samples, plain->samples);
  EXPECT_EQ(compact->sample_period_s, plain->sample_period_s);
  EXPECT_EQ(compact_timing.Summary(), plain_timing.Summary());
  ReadOptions no_times;
  no_times.keep_times = false;
  TimeColumn none;
  ASSERT_TRUE(ReadRecord(path, no_times, nullptr, &none).ok());
  EXPECT_EQ(none.size(), 0);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace vgyro
