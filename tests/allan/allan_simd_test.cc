// The AVX2 + FMA and the portable versions of the Allan engine's hot loops on the same input
// (allan/src/allan_simd.h, issue 15 item 2). The kernels that the contract says give the same bits
// (LevelStep, FusedStep01, CenteredKahanCumsum: exact IEEE additions in the same order) must agree bit for
// bit, outputs and state; ZeroProbe must flag the same inputs. The kernels that use fused multiply-adds
// (SyrkLower, SecondDiffSumSq, SecondDiffFlat) or another summation order (ColumnSums) round differently by
// design: they are held to the rounding bound derived at the check. The whole-estimator comparison (every output of the library built both ways)
// is tests/allan/kernels/compare_kernels.py. Skipped on a machine without AVX2 + FMA (nothing to compare).
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "allan_simd.h"

namespace vgyro::allan_simd {
namespace {

#if VGYRO_ALLAN_AVX2

std::vector<double> Random(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> v(n);
  for (double& x : v) x = normal(rng) * 3.0 + 0.25;
  return v;
}

// Bit-equal (memcmp: also tells -0 from +0 and NaN payloads apart).
::testing::AssertionResult SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  if (a.size() != b.size()) return ::testing::AssertionFailure() << "sizes " << a.size() << " vs " << b.size();
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::memcmp(&a[i], &b[i], sizeof(double)) != 0) {
      return ::testing::AssertionFailure() << "element " << i << ": " << a[i] << " vs " << b[i];
    }
  }
  return ::testing::AssertionSuccess();
}

// Both 0, or both NaN: the probe's contract.
void ExpectSameProbe(double a, double b) {
  EXPECT_EQ(std::isnan(a), std::isnan(b)) << a << " vs " << b;
  if (!std::isnan(a)) {
    EXPECT_EQ(a, 0.0);
    EXPECT_EQ(b, 0.0);
  }
}

class AllanSimdTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!HasAvx2()) GTEST_SKIP() << "no AVX2 + FMA on this machine: only the portable versions run";
  }
};

TEST_F(AllanSimdTest, LevelStepSameBits) {
  for (int g : {1, 3, 4, 5, 8, 9, 13, 28}) {
    for (std::int64_t n : {1, 2, 3, 7, 64, 129}) {
      for (bool with_d : {false, true}) {
        for (bool with_pend : {false, true}) {
          for (bool with_probe : {false, true}) {
            const std::int64_t ldx = g + 2;  // a column stride larger than g
            const std::vector<double> x = Random(static_cast<std::size_t>(ldx * n), 7 + g * 131 + n);
            const std::vector<double> prev0 = Random(static_cast<std::size_t>(g), 11 + g);
            const std::vector<double> carried = Random(static_cast<std::size_t>(g), 13 + g);
            std::vector<double> d[2], out[2];
            const double* pend[2];
            double probe[2];
            std::int64_t np[2];
            for (int v = 0; v < 2; ++v) {
              d[v].assign(static_cast<std::size_t>(g * n), -1.0);
              out[v].assign(static_cast<std::size_t>(g * (n + 1) / 2 + g), -1.0);
              pend[v] = with_pend ? carried.data() : nullptr;
              probe[v] = 0.0;
              auto step = v == 0 ? &portable::LevelStep : &avx2::LevelStep;
              np[v] = step(x.data(), ldx, g, n, prev0.data(), with_d ? d[v].data() : nullptr, &pend[v], out[v].data(),
                           with_probe ? &probe[v] : nullptr);
            }
            SCOPED_TRACE(::testing::Message() << "g=" << g << " n=" << n << " d=" << with_d << " pend=" << with_pend);
            EXPECT_EQ(np[0], np[1]);
            EXPECT_EQ(pend[0], pend[1]);
            EXPECT_TRUE(SameBits(d[0], d[1]));
            EXPECT_TRUE(SameBits(out[0], out[1]));
            ExpectSameProbe(probe[0], probe[1]);
          }
        }
      }
    }
  }
}

TEST_F(AllanSimdTest, FusedStep01SameBits) {
  for (int g : {1, 3, 4, 6, 8, 13, 28}) {
    for (std::int64_t n : {1, 2, 5, 64, 127}) {
      for (bool with_pend : {false, true}) {
        const std::int64_t ldx = g;
        const std::vector<double> x = Random(static_cast<std::size_t>(ldx * 2 * n), 17 + g * 31 + n);
        const std::vector<double> prev_in = Random(static_cast<std::size_t>(g), 19 + g);
        const std::vector<double> pend_in = Random(static_cast<std::size_t>(g), 23 + g);
        std::vector<double> prev[2], d[2], out[2], pend_out[2];
        bool left[2];
        double probe[2];
        std::int64_t np[2];
        for (int v = 0; v < 2; ++v) {
          prev[v] = prev_in;
          d[v].assign(static_cast<std::size_t>(g * n), -1.0);
          out[v].assign(static_cast<std::size_t>(g * (n + 1) / 2 + g), -1.0);
          pend_out[v].assign(static_cast<std::size_t>(g), -1.0);
          probe[v] = 0.0;
          auto step = v == 0 ? &portable::FusedStep01 : &avx2::FusedStep01;
          np[v] = step(x.data(), ldx, g, n, prev[v].data(), d[v].data(), with_pend ? pend_in.data() : nullptr,
                       pend_out[v].data(), &left[v], out[v].data(), &probe[v]);
        }
        SCOPED_TRACE(::testing::Message() << "g=" << g << " n=" << n << " pend=" << with_pend);
        EXPECT_EQ(np[0], np[1]);
        EXPECT_EQ(left[0], left[1]);
        EXPECT_TRUE(SameBits(prev[0], prev[1]));
        EXPECT_TRUE(SameBits(d[0], d[1]));
        EXPECT_TRUE(SameBits(out[0], out[1]));
        EXPECT_TRUE(SameBits(pend_out[0], pend_out[1]));
        ExpectSameProbe(probe[0], probe[1]);
      }
    }
  }
}

TEST_F(AllanSimdTest, ProbesFlagTheSameNonFiniteValues) {
  const double kInf = std::numeric_limits<double>::infinity();
  const double kNaN = std::numeric_limits<double>::quiet_NaN();
  for (std::int64_t len : {1, 5, 16, 17, 100}) {
    std::vector<double> x = Random(static_cast<std::size_t>(len), 29 + len);
    ExpectSameProbe(portable::ZeroProbe(x.data(), len), avx2::ZeroProbe(x.data(), len));
    EXPECT_EQ(avx2::ZeroProbe(x.data(), len), 0.0);
    for (std::int64_t pos : {std::int64_t{0}, len / 2, len - 1}) {
      for (double bad : {kNaN, kInf, -kInf}) {
        std::vector<double> y = x;
        y[static_cast<std::size_t>(pos)] = bad;
        EXPECT_TRUE(std::isnan(portable::ZeroProbe(y.data(), len))) << "len " << len << " pos " << pos;
        EXPECT_TRUE(std::isnan(avx2::ZeroProbe(y.data(), len))) << "len " << len << " pos " << pos;
      }
    }
  }
  // A pair sum that overflows is flagged by LevelStep's probe in both versions.
  const int g = 5;
  std::vector<double> x(static_cast<std::size_t>(2 * g), 1.0);
  x[3] = x[g + 3] = std::numeric_limits<double>::max();
  for (auto step : {&portable::LevelStep, &avx2::LevelStep}) {
    std::vector<double> out(static_cast<std::size_t>(g));
    const double* pend = nullptr;
    double probe = 0.0;
    step(x.data(), g, g, 2, nullptr, nullptr, &pend, out.data(), &probe);
    EXPECT_TRUE(std::isnan(probe));
  }
}

TEST_F(AllanSimdTest, KahanCumsumSameBits) {
  for (int g = 2; g <= 8; ++g) {
    for (std::int64_t n : {1, 2, 3, 1001}) {
      const std::int64_t ld = g + 1;
      const std::vector<double> in = Random(static_cast<std::size_t>(ld * n), 37 + g * 7 + n);
      const std::vector<double> mu = Random(static_cast<std::size_t>(g), 39 + g);
      std::vector<double> out[2];
      for (int v = 0; v < 2; ++v) {
        out[v].assign(static_cast<std::size_t>(g * n), -1.0);
        (v == 0 ? portable::CenteredKahanCumsum : avx2::CenteredKahanCumsum)(in.data(), ld, g, n, mu.data(),
                                                                              out[v].data());
      }
      SCOPED_TRACE(::testing::Message() << "g=" << g << " n=" << n);
      EXPECT_TRUE(SameBits(out[0], out[1]));
    }
  }
}

// Fused multiply-adds round once where the portable code rounds twice, so these agree to a rounding bound,
// not bit for bit. u = 2^-53, gamma_n = n u / (1 - n u) (Higham, Accuracy and Stability, Lemma 3.1).
//   SyrkLower: C0 + sum_k D_ik D_jk is a sum of b + 1 terms; computed in any order, with or without FMA,
//     it is within gamma_{b+1} sum|terms| of the exact value, so the versions differ by <= 2 gamma_{b+1} sum|terms|.
//   SecondDiffFlat: (a - 2 mid) + c and fma(-2, mid, a + c) both round twice (2 mid is exact): each within
//     gamma_2 mag of the exact d, mag = |a| + 2|mid| + |c|; they differ by <= 2 gamma_2 mag.
//   SecondDiffSumSq: each d within e = gamma_2 mag, so d^2 within e (2|d| + e) (d the double value here, itself
//     within e of the exact one: 2e and 4e below); the two sums of b squares each within gamma_b sum d^2.
double Gamma(double n) {
  const double u = std::ldexp(1.0, -53);
  return n * u / (1.0 - n * u);
}

TEST_F(AllanSimdTest, FusedKernelsWithinTheRoundingBound) {
  for (int g : {1, 3, 4, 7, 13, 28}) {
    const std::int64_t b = 128;
    const int gp = PadRows(g);
    std::vector<double> D = Random(static_cast<std::size_t>(g * b + gp), 41 + g);
    const std::vector<double> C0 = Random(static_cast<std::size_t>(gp * gp), 43 + g);
    std::vector<double> Cp = C0, Ca = C0;
    portable::SyrkLower(D.data(), g, g, b, Cp.data(), gp);
    PrefetchCursor none;
    avx2::SyrkLower(D.data(), g, g, b, Ca.data(), gp, &none);
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) {
        const auto at = static_cast<std::size_t>(j * gp + i);
        double abs_sum = std::fabs(C0[at]);
        for (std::int64_t k = 0; k < b; ++k) {
          abs_sum += std::fabs(D[static_cast<std::size_t>(k * g + i)] * D[static_cast<std::size_t>(k * g + j)]);
        }
        EXPECT_LE(std::fabs(Cp[at] - Ca[at]), 2.0 * Gamma(static_cast<double>(b + 2)) * abs_sum)
            << "g=" << g << " (" << i << "," << j << ")";
      }
    }
  }
  // ColumnSums: the AVX2 version sums even and odd epochs in two accumulators, the portable one in epoch
  // order: both within gamma_n sum|x| of the exact sum, so they differ by <= 2 gamma_n sum|x|.
  for (int g = 2; g <= 8; ++g) {
    for (std::int64_t n : {1, 2, 3, 1001}) {
      const std::int64_t ld = g + 1;
      const std::vector<double> in = Random(static_cast<std::size_t>(ld * n), 37 + g * 7 + n);
      std::vector<double> sp(static_cast<std::size_t>(g)), sa(static_cast<std::size_t>(g));
      portable::ColumnSums(in.data(), ld, g, n, sp.data());
      avx2::ColumnSums(in.data(), ld, g, n, sa.data());
      for (int i = 0; i < g; ++i) {
        double abs_sum = 0.0;
        for (std::int64_t k = 0; k < n; ++k) abs_sum += std::fabs(in[static_cast<std::size_t>(k * ld + i)]);
        EXPECT_LE(std::fabs(sp[static_cast<std::size_t>(i)] - sa[static_cast<std::size_t>(i)]),
                  2.0 * Gamma(static_cast<double>(n)) * abs_sum)
            << "g=" << g << " n=" << n << " row " << i;
      }
    }
  }
  const std::int64_t m = 5, k0 = 3, b = 203;
  const std::vector<double> s = Random(static_cast<std::size_t>(k0 + b + 2 * m), 47);
  auto mag = [&](std::int64_t k) {
    return std::fabs(s[static_cast<std::size_t>(k + 2 * m)]) + 2.0 * std::fabs(s[static_cast<std::size_t>(k + m)]) +
           std::fabs(s[static_cast<std::size_t>(k)]);
  };
  auto diff = [&](std::int64_t k) {
    return s[static_cast<std::size_t>(k + 2 * m)] - 2.0 * s[static_cast<std::size_t>(k + m)] + s[static_cast<std::size_t>(k)];
  };
  double squares_bound = 0.0, sum_sq_bound = 0.0;
  for (std::int64_t k = k0; k < k0 + b; ++k) {
    const double e = Gamma(2.0) * mag(k), d = std::fabs(diff(k));
    squares_bound += 4.0 * e * (2.0 * d + 4.0 * e);
    sum_sq_bound += (d + 2.0 * e) * (d + 2.0 * e);
  }
  EXPECT_LE(std::fabs(portable::SecondDiffSumSq(s.data(), m, k0, b) - avx2::SecondDiffSumSq(s.data(), m, k0, b)),
            squares_bound + 2.0 * Gamma(static_cast<double>(b)) * sum_sq_bound);
  const std::int64_t len = 37;
  std::vector<double> Dp(static_cast<std::size_t>(len)), Da(static_cast<std::size_t>(len));
  portable::SecondDiffFlat(s.data() + 2 * m, s.data() + m, s.data(), len, Dp.data());
  avx2::SecondDiffFlat(s.data() + 2 * m, s.data() + m, s.data(), len, Da.data());
  for (std::int64_t t = 0; t < len; ++t) {
    EXPECT_LE(std::fabs(Dp[static_cast<std::size_t>(t)] - Da[static_cast<std::size_t>(t)]), 2.0 * Gamma(2.0) * mag(t))
        << t;
  }
}

#else

TEST(AllanSimdTest, PortableOnlyBuild) { GTEST_SKIP() << "built without the AVX2 versions"; }

#endif

}  // namespace
}  // namespace vgyro::allan_simd
