// The scale screen's Welch periodograms (ScreenRecordStats, ScreenSegmentedRecordStats; FFTW since issue 16's
// speed work) against the definition evaluated directly: one-sided PSD 2 / (fs sum w^2 S) sum_s |sum_t
// (x_t - mean_s) w_t e^{-2 pi i k t / L}|^2, Hann window w_t = 1/2 - 1/2 cos(2 pi t / L), 50 % overlap, S
// segments, by an O(L^2) DFT in long double. A transform of another length, a missing bin, a window or scale
// error, a segment skipped or counted twice, or a series mixed up with its neighbour departs by far more than
// rounding. Fixed seeds.
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/calib/scale_screen.h"
#include "vgyro/core/gyro_record.h"

namespace vgyro {
namespace {

// Welch PSD of one series by the definition (long double DFT).
std::vector<double> DirectWelch(const std::vector<double>& x, int L, double fs, int* segments) {
  const double kPi = std::acos(-1.0L);
  std::vector<long double> w(static_cast<size_t>(L));
  long double w2 = 0.0L;
  for (int t = 0; t < L; ++t) {
    w[static_cast<size_t>(t)] = 0.5L - 0.5L * std::cos(2.0L * kPi * t / L);
    w2 += w[static_cast<size_t>(t)] * w[static_cast<size_t>(t)];
  }
  std::vector<long double> sum(static_cast<size_t>(L / 2 + 1), 0.0L);
  int s = 0;
  for (size_t start = 0; start + static_cast<size_t>(L) <= x.size(); start += static_cast<size_t>(L / 2), ++s) {
    long double mean = 0.0L;
    for (int t = 0; t < L; ++t) mean += x[start + static_cast<size_t>(t)];
    mean /= L;
    for (int k = 0; k <= L / 2; ++k) {
      long double re = 0.0L, im = 0.0L;
      for (int t = 0; t < L; ++t) {
        const long double v = (x[start + static_cast<size_t>(t)] - mean) * w[static_cast<size_t>(t)];
        const long double a = -2.0L * kPi * static_cast<long double>((static_cast<std::int64_t>(k) * t) % L) / L;
        re += v * std::cos(a);
        im += v * std::sin(a);
      }
      sum[static_cast<size_t>(k)] += re * re + im * im;
    }
  }
  *segments = s;
  std::vector<double> psd(sum.size());
  for (size_t k = 0; k < sum.size(); ++k) psd[k] = static_cast<double>(2.0L * sum[k] / (fs * w2 * s));
  return psd;
}

// Max over bins of |a - b| / (mean of b): FFT rounding is relative to the series' energy, not to each bin.
double MaxRelativeError(const std::vector<double>& a, const std::vector<double>& b) {
  double mean = 0.0;
  for (double v : b) mean += v;
  mean /= static_cast<double>(b.size());
  double e = 0.0;
  for (size_t k = 0; k < b.size(); ++k) e = std::max(e, std::fabs(a[k] - b[k]) / mean);
  return e;
}

constexpr int kL = 256;            // Welch segment
constexpr int kGyros = 3;
constexpr std::int64_t kN = 2600;  // 19 segments of 256 at 50 % overlap, and a remainder that no segment holds
constexpr double kFs = 100.0;

// White noise of a different level per gyro, a tone on gyro 1 and an offset (the de-meaning matters).
GyroRecord MakeRecord(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  GyroRecord rec;
  rec.sample_period_s = 1.0 / kFs;
  rec.gyro_names = {"a", "b", "c"};
  rec.samples.resize(kGyros, kN);
  for (std::int64_t t = 0; t < kN; ++t) {
    for (int i = 0; i < kGyros; ++i) {
      double v = 0.01 * (i + 1) * n01(rng) + 0.3 * i;
      if (i == 1) v += 0.05 * std::sin(2.0 * M_PI * 12.7 * static_cast<double>(t) / kFs);
      rec.samples(i, t) = v;
    }
  }
  return rec;
}

std::vector<double> Row(const GyroRecord& rec, int i) {
  std::vector<double> x(static_cast<size_t>(rec.num_epochs()));
  for (Eigen::Index t = 0; t < rec.num_epochs(); ++t) x[static_cast<size_t>(t)] = rec.samples(i, t);
  return x;
}

ScaleScreenOptions Options() {
  ScaleScreenOptions o;
  o.segment_length = kL;
  return o;
}

TEST(ScaleScreenWelch, RateRecordEqualsTheDefinition) {
  const GyroRecord rec = MakeRecord(11);
  auto rs = ScreenRecordStats(rec, Options());
  ASSERT_TRUE(rs.ok()) << rs.status().message();
  ASSERT_EQ(rs->psd.size(), static_cast<size_t>(kGyros));
  for (int i = 0; i < kGyros; ++i) {
    int segments = 0;
    const std::vector<double> ref = DirectWelch(Row(rec, i), kL, kFs, &segments);
    ASSERT_EQ(rs->psd[static_cast<size_t>(i)].size(), ref.size()) << "gyro " << i;
    EXPECT_EQ(rs->psd_segments[static_cast<size_t>(i)], segments) << "gyro " << i;
    EXPECT_LT(MaxRelativeError(rs->psd[static_cast<size_t>(i)], ref), 1e-12) << "gyro " << i;
  }
}

TEST(ScaleScreenWelch, AngleRecordEqualsTheDefinitionOfItsRates) {
  // Angle input: each gyro's rates (theta_{t+1} - theta_t) / T, differenced one row at a time.
  const GyroRecord rate = MakeRecord(12);
  GyroRecord angle = rate;
  angle.kind = InputKind::kAngle;
  angle.samples.resize(kGyros, kN + 1);
  for (int i = 0; i < kGyros; ++i) {
    double theta = 0.0;
    angle.samples(i, 0) = 0.0;
    for (std::int64_t t = 0; t < kN; ++t) {
      theta += rate.samples(i, t) * rate.sample_period_s;
      angle.samples(i, t + 1) = theta;
    }
  }
  auto rs = ScreenRecordStats(angle, Options());
  ASSERT_TRUE(rs.ok()) << rs.status().message();
  for (int i = 0; i < kGyros; ++i) {
    std::vector<double> x(static_cast<size_t>(kN));
    for (std::int64_t t = 0; t < kN; ++t) {
      x[static_cast<size_t>(t)] = (angle.samples(i, t + 1) - angle.samples(i, t)) / angle.sample_period_s;
    }
    int segments = 0;
    const std::vector<double> ref = DirectWelch(x, kL, kFs, &segments);
    EXPECT_EQ(rs->psd_segments[static_cast<size_t>(i)], segments) << "gyro " << i;
    EXPECT_LT(MaxRelativeError(rs->psd[static_cast<size_t>(i)], ref), 1e-12) << "gyro " << i;
  }
}

TEST(ScaleScreenWelch, SegmentedWelchPoolsTheWindowsOfEachSegment) {
  // Two segments of 1000 and 1400 samples with a gap: the windows of each (6 and 9), none across the gap.
  const GyroRecord rec = MakeRecord(13);
  const std::vector<SampleSegment> segs = {{0, 1000}, {1100, 2500}};
  auto rs = ScreenSegmentedRecordStats(rec, segs, Options());
  ASSERT_TRUE(rs.ok()) << rs.status().message();
  ASSERT_EQ(rs->segment_length, kL);
  for (int i = 0; i < kGyros; ++i) {
    const std::vector<double> x = Row(rec, i);
    int s1 = 0, s2 = 0;
    const std::vector<double> a = DirectWelch(std::vector<double>(x.begin(), x.begin() + 1000), kL, kFs, &s1);
    const std::vector<double> b = DirectWelch(std::vector<double>(x.begin() + 1100, x.begin() + 2500), kL, kFs, &s2);
    std::vector<double> ref(a.size());
    for (size_t k = 0; k < a.size(); ++k) ref[k] = (a[k] * s1 + b[k] * s2) / (s1 + s2);  // pooled over 15 windows
    EXPECT_EQ(rs->psd_segments[static_cast<size_t>(i)], s1 + s2) << "gyro " << i;
    EXPECT_LT(MaxRelativeError(rs->psd[static_cast<size_t>(i)], ref), 1e-12) << "gyro " << i;
  }
}

}  // namespace
}  // namespace vgyro
