// The Whittle spectrum (ComputeWhittleSpectrum, vgyro/calib/whittle.h) against a direct DFT: binned
// cross-periodograms of the tapered differenced record, for an even length L (FFT of half the length and its
// split, also past the split's first 2048-entry twiddle table) and an odd one (the real-input FFT), rate and
// angle input, and the consuming variant bit-identical to the plain one.
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/calib/whittle.h"

namespace vgyro {
namespace {

GyroRecord Noise(int g, std::int64_t n, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  GyroRecord r;
  r.sample_period_s = 0.01;
  r.samples.resize(g, n);
  double walk = 0.0;
  for (std::int64_t k = 0; k < n; ++k) {
    walk += 0.05 * nd(gen);  // a common random walk: correlated gyros, a red spectrum
    for (int i = 0; i < g; ++i) r.samples(i, k) = (i + 1) * 1e-3 * nd(gen) + walk * 1e-3;
  }
  for (int i = 0; i < g; ++i) r.gyro_names.push_back("g" + std::to_string(i));
  return r;
}

// The binned periodograms by the definition: z_t = h_t (y_{t+1} - y_t), t < L (h the Tukey taper of
// whittle.h), Z_k = sum_t z_t e^{-2 pi i k t / L}, I_ij(k) = Re(Z_i conj Z_j) / sum h^2, averaged over each bin
// of the spectrum's counts (consecutive from k = 1). Long double sums, the twiddles from exact k t mod L.
std::vector<Eigen::MatrixXd> DirectPeriodograms(const GyroRecord& rec, std::int64_t L, double taper,
                                                const std::vector<double>& count) {
  const int g = rec.num_gyros();
  const auto w = static_cast<std::int64_t>(std::floor(taper * static_cast<double>(L) / 2.0));
  std::vector<double> h(static_cast<size_t>(L), 1.0);
  for (std::int64_t t = 0; t < w; ++t) {
    const double s = std::sin(M_PI * (static_cast<double>(t) + 0.5) / (2.0 * static_cast<double>(w)));
    h[static_cast<size_t>(t)] = h[static_cast<size_t>(L - 1 - t)] = s * s;
  }
  double s2 = 0.0;
  for (double v : h) s2 += v * v;
  std::vector<long double> c(static_cast<size_t>(L)), s(static_cast<size_t>(L));
  for (std::int64_t m = 0; m < L; ++m) {
    const long double th = -2.0L * 3.141592653589793238462643383279502884L * m / L;
    c[static_cast<size_t>(m)] = std::cos(th);
    s[static_cast<size_t>(m)] = std::sin(th);
  }
  const bool angle = rec.kind == InputKind::kAngle;
  const double T = rec.sample_period_s;
  Eigen::MatrixXd z(g, L);
  for (int i = 0; i < g; ++i) {
    for (std::int64_t t = 0; t < L; ++t) {
      const auto& y = rec.samples;
      const double d = angle ? ((y(i, t + 2) - y(i, t + 1)) - (y(i, t + 1) - y(i, t))) / T : y(i, t + 1) - y(i, t);
      z(i, t) = h[static_cast<size_t>(t)] * d;
    }
  }
  std::vector<Eigen::MatrixXd> out;
  std::int64_t k = 1;
  for (double nb : count) {
    Eigen::MatrixXd acc = Eigen::MatrixXd::Zero(g, g);
    for (std::int64_t e = k + static_cast<std::int64_t>(nb); k < e; ++k) {
      std::vector<long double> re(static_cast<size_t>(g), 0.0L), im(static_cast<size_t>(g), 0.0L);
      for (std::int64_t t = 0; t < L; ++t) {
        const std::int64_t m = (k * t) % L;
        for (int i = 0; i < g; ++i) {
          re[static_cast<size_t>(i)] += z(i, t) * c[static_cast<size_t>(m)];
          im[static_cast<size_t>(i)] += z(i, t) * s[static_cast<size_t>(m)];
        }
      }
      for (int i = 0; i < g; ++i) {
        for (int j = 0; j < g; ++j) {
          acc(i, j) += static_cast<double>(re[static_cast<size_t>(i)] * re[static_cast<size_t>(j)] +
                                           im[static_cast<size_t>(i)] * im[static_cast<size_t>(j)]) / s2;
        }
      }
    }
    out.push_back(acc / nb);
  }
  return out;
}

// The FFT's spectra are kept in single precision (whittle.h): each product Re_i Re_j + Im_i Im_j carries a
// relative rounding of ~2^-23 of |Z_i| |Z_j|, so a bin's mean is within a few 1e-7 of sqrt(I_ii I_jj); 1e-5 of it.
void ExpectMatchesDirect(const GyroRecord& rec, std::int64_t want_L) {
  WhittleOptions opt;
  auto sp = ComputeWhittleSpectrum(rec, opt);
  ASSERT_TRUE(sp.ok()) << sp.status().message();
  const std::int64_t L = sp->num_samples - 1;
  ASSERT_EQ(L, want_L);
  ASSERT_EQ(sp->num_frequencies, (L - 1) / 2);
  const std::vector<Eigen::MatrixXd> direct = DirectPeriodograms(rec, L, opt.taper_fraction, sp->count);
  ASSERT_EQ(direct.size(), sp->periodogram.size());
  for (size_t b = 0; b < direct.size(); ++b) {
    for (int i = 0; i < rec.num_gyros(); ++i) {
      for (int j = 0; j < rec.num_gyros(); ++j) {
        const double scale = std::sqrt(direct[b](i, i) * direct[b](j, j));
        ASSERT_NEAR(sp->periodogram[b](i, j), direct[b](i, j), 1e-5 * scale)
            << "L " << L << " bin " << b << " (" << sp->count[b] << " frequencies) gyros " << i << "," << j;
      }
    }
  }
  // The consuming variant: the same values.
  GyroRecord copy = rec;
  auto sc = ComputeWhittleSpectrumConsuming(&copy, opt);
  ASSERT_TRUE(sc.ok());
  for (size_t b = 0; b < direct.size(); ++b) ASSERT_EQ(sc->periodogram[b], sp->periodogram[b]) << "bin " << b;
}

TEST(WhittleSpectrum, EvenLengthMatchesTheDirectDft) {
  ExpectMatchesDirect(Noise(3, 257, 1), 256);  // n - 1 = 256 differences
}

TEST(WhittleSpectrum, EvenLengthPastTheFirstTwiddleTableMatchesTheDirectDft) {
  ExpectMatchesDirect(Noise(2, 10001, 2), 10000);  // 2^4 5^4: frequencies up to 4999, the split's k up to 2500
}

TEST(WhittleSpectrum, OddLengthMatchesTheDirectDft) {
  ExpectMatchesDirect(Noise(3, 3126, 3), 3125);  // 5^5
}

TEST(WhittleSpectrum, AngleInputMatchesTheDirectDft) {
  GyroRecord rate = Noise(2, 1000, 4);
  GyroRecord angle = rate;
  angle.kind = InputKind::kAngle;
  angle.samples.resize(2, 1001);
  angle.samples.col(0).setZero();
  for (Eigen::Index k = 0; k < 1000; ++k) {
    angle.samples.col(k + 1) = angle.samples.col(k) + rate.samples.col(k) * rate.sample_period_s;
  }
  ExpectMatchesDirect(angle, 980);  // 999 rate differences; 980 = 2^2 5 7^2
}

}  // namespace
}  // namespace vgyro
