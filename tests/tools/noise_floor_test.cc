// tools/noise_floor.h: the static detector's noise floors from 16-bit keys and the recomputed candidates are
// bit-identical to the quantile over the whole array of variances (nth_element of rank floor(0.25 W) on a copy,
// then the smallest positive variance where that is not positive, 1e-300 where there is none): on noise-like
// variances (chi-square, a few candidates), on quantized ones (many ties, most windows share the key of rank r),
// on mostly-zero ones (the fallback), on all-zero ones, on tiny W and on subnormal and huge values.
#include "noise_floor.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace vgyro::tools {
namespace {

// The reference: what the detector computed before (a copy of the row, nth_element, the fallback).
double WholeArrayFloor(const Eigen::MatrixXd& var, int i) {
  std::vector<double> v(static_cast<size_t>(var.cols()));
  for (Eigen::Index k = 0; k < var.cols(); ++k) v[static_cast<size_t>(k)] = var(i, k);
  const size_t r = std::min(v.size() - 1, static_cast<size_t>(0.25 * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(r), v.end());
  double q = v[r];
  if (!(q > 0.0)) {
    q = std::numeric_limits<double>::infinity();
    for (double x : v) {
      if (x > 0.0) q = std::min(q, x);
    }
    if (!std::isfinite(q)) q = 1e-300;
  }
  return q;
}

// Feeds the columns of var window by window, counts the recomputations, and checks every floor bit for bit.
void ExpectSameFloors(const Eigen::MatrixXd& var, Eigen::Index* recomputed = nullptr) {
  const int n = static_cast<int>(var.rows());
  const size_t W = static_cast<size_t>(var.cols());
  FloorSelector sel(n, W);
  for (size_t k = 0; k < W; ++k) sel.Add(k, var.col(static_cast<Eigen::Index>(k)));
  ASSERT_TRUE(sel.exact());
  Eigen::Index calls = 0;
  const Eigen::VectorXd f = sel.Floors([&](size_t k) {
    ++calls;
    return Eigen::VectorXd(var.col(static_cast<Eigen::Index>(k)));
  });
  ASSERT_EQ(f.size(), n);
  for (int i = 0; i < n; ++i) {
    const double want = WholeArrayFloor(var, i);
    EXPECT_EQ(std::memcmp(&f(i), &want, sizeof want), 0) << "channel " << i << ": " << f(i) << " vs " << want;
  }
  if (recomputed != nullptr) *recomputed = calls;
}

TEST(NoiseFloor, ChiSquareVariancesNeedFewRecomputations) {
  std::mt19937_64 rng(15);
  std::chi_squared_distribution<double> chi2(7.0);
  const Eigen::Index W = 200001;
  Eigen::MatrixXd var(6, W);
  for (Eigen::Index k = 0; k < W; ++k) {
    for (int i = 0; i < 6; ++i) var(i, k) = chi2(rng) / 7.0 * std::pow(10.0, -6 + i);  // floors from 1e-6 to 10
  }
  Eigen::Index calls = 0;
  ExpectSameFloors(var, &calls);
  // The key of rank r spans 1/16 of an octave near the quantile: a few % of the windows per channel.
  EXPECT_LT(calls, W / 4);
  EXPECT_GT(calls, 0);
}

TEST(NoiseFloor, QuantizedVariancesWithManyTies) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> level(0, 5);
  for (const Eigen::Index W : {1, 2, 3, 4, 5, 8, 9, 1000, 4097}) {
    Eigen::MatrixXd var(3, W);
    for (Eigen::Index k = 0; k < W; ++k) {
      var(0, k) = 0.25 * level(rng);               // zeros, 0.25, 0.5, ...: equal keys within an octave
      var(1, k) = 1.0 + 1e-12 * level(rng);        // one key for all: every window a candidate
      var(2, k) = k % 7 == 0 ? 3.0 : 0.0;          // mostly zero: the smallest positive variance
    }
    ExpectSameFloors(var);
  }
}

TEST(NoiseFloor, AllZeroSubnormalAndHugeVariances) {
  Eigen::MatrixXd var(3, 64);
  for (Eigen::Index k = 0; k < 64; ++k) {
    var(0, k) = 0.0;                                                       // no positive variance: 1e-300
    var(1, k) = std::numeric_limits<double>::denorm_min() * (1 + k % 5);   // key 0 for every one of them
    var(2, k) = k % 2 == 0 ? std::numeric_limits<double>::infinity() : 1e300 * (1 + k % 3);
  }
  ExpectSameFloors(var);
}

TEST(NoiseFloor, ANanOrANegativeVarianceIsNotExact) {
  FloorSelector a(1, 2), b(1, 2);
  a.Add(0, Eigen::VectorXd::Constant(1, 1.0));
  a.Add(1, Eigen::VectorXd::Constant(1, std::numeric_limits<double>::quiet_NaN()));
  EXPECT_FALSE(a.exact());
  b.Add(0, Eigen::VectorXd::Constant(1, 1.0));
  b.Add(1, Eigen::VectorXd::Constant(1, -0.0));
  EXPECT_FALSE(b.exact());
}

}  // namespace
}  // namespace vgyro::tools
