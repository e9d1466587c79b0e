// TimeColumn (vgyro/core/time_column.h): every time reads back bit-identical, compact on regular grids and on
// jittered ones (2-4 bytes an epoch), a block of doubles where no code fits; and ReadRecord's overload that
// fills one instead of GyroRecord::time_s.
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
      // The decimal form predicts such a grid exactly: no codes, the 24 bytes of each block.
      EXPECT_LT(c.bytes(), n / 2) << "t0 " << t0 << " T " << T;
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

// Time stamps printed with `decimals` decimals, or every digit (-1), as a logger writes them and the reader parses them.
double Printed(double t, int decimals) {
  char buf[64];
  if (decimals < 0) {
    std::snprintf(buf, sizeof buf, "%.17g", t);
  } else {
    std::snprintf(buf, sizeof buf, "%.*f", decimals, t);
  }
  return std::strtod(buf, nullptr);
}

// Jittered 100 Hz columns stay compact: the bytes an epoch are at most the narrowest code width that holds the
// jitter (in units of the last decimal, or of the last place for every digit) plus the 24 bytes of each block.
TEST(TimeColumn, JitterOfRealisticSizeTakesTwoToFourBytesAnEpoch) {
  struct Case {
    int decimals;
    double sigma;
    double t0;
    double max_code_bytes;
  };
  const std::int64_t n = 50000;
  for (const Case& cs : {Case{6, 1e-6, 0.0, 1}, Case{6, 1e-5, 1e5, 1}, Case{6, 1e-4, 1e5, 2}, Case{6, 1e-3, 20.0, 2},
                         Case{7, 1e-4, 1e5, 2}, Case{9, 1e-6, 1e5, 2}, Case{9, 1e-5, 3.0, 4}, Case{9, 1e-3, 1e5, 4},
                         Case{-1, 1e-6, 1e5, 4}, Case{-1, 1e-3, 1e5, 4}}) {
    std::mt19937_64 gen(static_cast<std::uint64_t>(cs.decimals * 1000 + 7));
    std::normal_distribution<double> jitter(0.0, cs.sigma);
    std::vector<double> v;
    for (std::int64_t k = 0; k < n; ++k) v.push_back(Printed(cs.t0 + 0.01 * static_cast<double>(k) + jitter(gen), cs.decimals));
    TimeColumn c;
    ExpectExact(v, &c);
    c.ShrinkToFit();
    EXPECT_TRUE(c.compact());
    const double per_epoch = static_cast<double>(c.bytes()) / static_cast<double>(n);
    EXPECT_LE(per_epoch, cs.max_code_bytes + 0.375 + 0.02)
        << "decimals " << cs.decimals << " sigma " << cs.sigma << " t0 " << cs.t0;
    for (std::int64_t k = n - 1; k >= 0; k -= 101) ASSERT_EQ(Bits(c(k)), Bits(v[static_cast<std::size_t>(k)])) << k;
  }
  // Jitter wider than int32 codes (every digit, times of ~10 s: 1e-3 s is 5e11 units in the last place) keeps
  // the blocks as doubles: still exact, at most 8.4 bytes an epoch.
  std::mt19937_64 gen(11);
  std::normal_distribution<double> jitter(0.0, 1e-3);
  std::vector<double> v;
  for (std::int64_t k = 0; k < 20000; ++k) v.push_back(Printed(10.0 + 1e-4 * static_cast<double>(k) + jitter(gen), -1));
  TimeColumn c;
  ExpectExact(v, &c);
  c.ShrinkToFit();
  EXPECT_TRUE(c.compact());
  EXPECT_LE(c.bytes(), static_cast<std::int64_t>(8.4 * 20000));
  EXPECT_GE(c.bytes(), 8 * 20000 - 64 * 8);
}

// Against a plain vector: columns made of random runs (decimal grids at random rates, origins, signs and
// decimals; jitter; gaps; rate changes; random bit patterns including NaNs, infinities, signed zeros and
// subnormals), read back in random order, after copies, Reserve and ShrinkToFit, with fixed seeds.
TEST(TimeColumn, RandomColumnsReadBackAsAPlainVector) {
  for (std::uint64_t seed = 1; seed <= 40; ++seed) {
    std::mt19937_64 gen(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<double> v;
    const std::size_t want = static_cast<std::size_t>(gen() % 6000);
    double t = (u(gen) < 0.3 ? -1.0 : 1.0) * std::pow(10.0, 6.0 * u(gen) - 1.0);
    while (v.size() < want) {
      const std::size_t run = 1 + static_cast<std::size_t>(gen() % 300);
      const int kind = static_cast<int>(gen() % 5);
      const double T = std::pow(10.0, -3.0 * u(gen));
      const int decimals = static_cast<int>(gen() % 11) - 1;
      const double sigma = kind == 1 ? T * std::pow(10.0, -1.0 - 5.0 * u(gen)) : 0.0;
      std::normal_distribution<double> jitter(0.0, sigma > 0 ? sigma : 1.0);
      for (std::size_t i = 0; i < run && v.size() < want; ++i) {
        if (kind == 4) {
          const std::uint64_t pick = gen() % 8;
          const double special[] = {0.0, -0.0, 4.9e-324, -2.2250738585072014e-308, HUGE_VAL, -HUGE_VAL, std::nan("")};
          double x;
          if (pick < 7) {
            x = special[pick];
          } else {
            const std::uint64_t b = gen();
            std::memcpy(&x, &b, sizeof x);
          }
          v.push_back(x);
          continue;
        }
        t += T;
        if (kind == 2 && i == run / 2) t += 100.0 * T * u(gen);  // a gap
        v.push_back(Printed(t + (sigma > 0 ? jitter(gen) : 0.0), decimals));
      }
    }
    TimeColumn c;
    c.Reserve(static_cast<std::int64_t>(want / 2));
    for (std::size_t k = 0; k < v.size(); ++k) {
      c.Append(v[k]);
      if (k == v.size() / 3) c.Reserve(static_cast<std::int64_t>(want));
    }
    const TimeColumn copy = c;
    c.ShrinkToFit();
    ASSERT_EQ(c.size(), static_cast<std::int64_t>(v.size()));
    for (std::size_t i = 0; i < 3 * v.size(); ++i) {
      const std::size_t k = static_cast<std::size_t>(gen() % v.size());
      ASSERT_EQ(Bits(c(static_cast<std::int64_t>(k))), Bits(v[k])) << "seed " << seed << " epoch " << k;
      ASSERT_EQ(Bits(copy(static_cast<std::int64_t>(k))), Bits(v[k])) << "seed " << seed << " epoch " << k;
    }
    const Eigen::VectorXd all = c.ToVector();
    for (std::size_t k = 0; k < v.size(); ++k) ASSERT_EQ(Bits(all[static_cast<Eigen::Index>(k)]), Bits(v[k])) << seed;
    // Appending after a shrink goes on exactly.
    for (int k = 0; k < 100; ++k) {
      v.push_back(Printed(0.5 * k, 3));
      c.Append(v.back());
    }
    for (std::size_t k = 0; k < v.size(); ++k) ASSERT_EQ(Bits(c(static_cast<std::int64_t>(k))), Bits(v[k])) << seed;
  }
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

// ReadOptions::max_record_bytes counts a compact column at what it takes, not at 8 bytes an epoch: a jittered
// record (2 gyros, 70 000 epochs, microsecond stamps off by ~1e-4 s: ~2.4 bytes an epoch) under a limit between
// the two is read with the column and refused without it. The limit, 1.75 MiB, passes the check before reading
// (65 536 epochs x 24 bytes = 1.5 MiB, the column counted at 8) and the growth to 81 920 epochs only when the
// column is counted at its ~2.4-3 bytes (81 920 x 24 bytes = 1.875 MiB, x ~19 bytes = 1.5 MiB).
TEST(TimeColumn, TheMemoryLimitCountsTheColumnAtItsSize) {
  const std::string path = ::testing::TempDir() + "vgyro_tcl_" + std::to_string(::getpid()) + ".csv";
  {
    std::ofstream f(path);
    f << "t_s,a,b\n";
    std::mt19937_64 gen(5);
    std::normal_distribution<double> jitter(0.0, 1e-4);
    char buf[64];
    for (int k = 0; k < 70000; ++k) {
      std::snprintf(buf, sizeof buf, "%.6f", 100.0 + 0.01 * k + jitter(gen));
      f << buf << "," << 1e-3 * (k % 7) << "," << -1e-3 * (k % 5) << "\n";
    }
  }
  ReadOptions limited;
  limited.max_record_bytes = std::int64_t{7} << 18;  // 1.75 MiB
  TimeColumn times;
  auto compact = ReadRecord(path, limited, nullptr, &times);
  ASSERT_TRUE(compact.ok()) << compact.status().message();
  EXPECT_EQ(times.size(), 70000);
  EXPECT_TRUE(times.compact());
  EXPECT_LT(times.bytes(), 3 * 70000);
  auto plain = ReadRecord(path, limited);
  ASSERT_FALSE(plain.ok());
  EXPECT_EQ(plain.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(plain.status().message().find("x 24 bytes"), std::string::npos) << plain.status().message();
  std::remove(path.c_str());
}

}  // namespace
}  // namespace vgyro
