// tests/simulator_allan_check.h: the Allan covariance of simulated data against its theory: E[AC(m)] = R_d/m + Q_d m/3 for interval-
// averaged samples (and + Q_d/(6m) more for point samples), checked with calib's non-overlapping
// estimator on the simulator's output at every octave scale, entry by entry, within 4.5 standard errors.
//
// Standard error, derived here independently of calib's kernels. Non-overlapping estimator at scale m,
// n = M - 1 terms: AC_ij = 1/(2n) sum_c d_{c,i} d_{c,j}, d_c = ybar_{c+1} - ybar_c (cluster means).
// d_c is a stationary Gaussian vector sequence that is 1-dependent (d_c and d_{c+1} share a cluster):
//   white part  (R_d per sample): G0 = 2 R_d/m,      G1 = Cov(d_c, d_{c+1}) = -R_d/m
//   random walk, interval average: d_c = integral of a triangle kernel (rising over one cluster, falling
//     over the next) against the Brownian motion, so G0 = Q_d m (2/3), G1 = Q_d m int_0^1 x(1-x)dx = Q_d m/6
//   random walk, point samples: d_c = sum_l a_l u_l with a_l the discrete triangle (below), G_h = Q_d sum a_l a_{l+hm}
// Isserlis: Var(AC_ij) = 1/(4n^2) sum_{c,c'} [G_ii(c-c') G_jj(c-c') + G_ij(c-c')^2]
//                      = 1/(4n^2) [n (G0_ii G0_jj + G0_ij^2) + 2 (n-1) (G1_ii G1_jj + G1_ij^2)],
// and E[AC] = G0/2. With n as low as 7 the estimate is skewed (a scaled chi-square), so scales with
// fewer than 15 terms are checked at 6 SE rather than 4.5.
#ifndef VGYRO_TESTS_SIMULATOR_ALLAN_CHECK_H_
#define VGYRO_TESTS_SIMULATOR_ALLAN_CHECK_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/allan/allan_types.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro::testing {

struct Lags {
  Eigen::MatrixXd g0, g1;
};

inline Lags TheoryLags(const ArrayNoiseModel& model, std::int64_t m, RandomWalkSampling sampling) {
  const double dm = static_cast<double>(m);
  const Eigen::MatrixXd r = model.R_per_sample(), q = model.Q_per_sample();
  Lags l{2.0 * r / dm, -r / dm};
  if (sampling == RandomWalkSampling::kIntervalAverage) {
    l.g0 += q * dm * 2.0 / 3.0;
    l.g1 += q * dm / 6.0;
    return l;
  }
  // Point samples y_k = b_k = sum_{l<k} u_l. Sum_{j<m} b_{s+j} has u_l with weight clamp(m + s - 1 - l, 0, m),
  // so d_0 = (1/m)[S(m) - S(0)] weighs u_l by a_l = (clamp(2m-1-l, 0, m) - clamp(m-1-l, 0, m)) / m, l = 0..2m-2.
  std::vector<double> a(static_cast<size_t>(3 * m), 0.0);
  auto clamp = [m](std::int64_t v) { return std::max<std::int64_t>(0, std::min<std::int64_t>(m, v)); };
  for (std::int64_t i = 0; i < 2 * m; ++i) {
    a[static_cast<size_t>(i)] = static_cast<double>(clamp(2 * m - 1 - i) - clamp(m - 1 - i)) / dm;
  }
  double s0 = 0, s1 = 0;
  for (std::int64_t i = 0; i < 2 * m; ++i) {
    s0 += a[static_cast<size_t>(i)] * a[static_cast<size_t>(i)];
    s1 += a[static_cast<size_t>(i)] * a[static_cast<size_t>(i + m)];
  }
  l.g0 += q * s0;
  l.g1 += q * s1;
  return l;
}

// set: a non-overlapping Allan covariance set of a record simulated from `model` with `sampling`.
inline void ExpectAllanFollowsModel(const AllanCovarianceSet& set, const ArrayNoiseModel& model,
                                    RandomWalkSampling sampling) {
  ASSERT_EQ(set.estimator, AllanEstimator::kNonOverlapping);
  const int g = model.num_gyros();
  ASSERT_EQ(set.num_gyros(), g);
  for (size_t k = 0; k < set.m.size(); ++k) {
    const std::int64_t m = set.m[k];
    const double n = static_cast<double>(set.count[k]);
    const Lags l = TheoryLags(model, m, sampling);
    const Eigen::MatrixXd mean = l.g0 / 2.0;
    if (sampling == RandomWalkSampling::kIntervalAverage) {  // the closed form of the file comment
      EXPECT_EIGEN_NEAR(mean, Eigen::MatrixXd(model.R_per_sample() / static_cast<double>(m) + model.Q_per_sample() * (m / 3.0)), 1e-12,
                        0.0);
    } else {
      EXPECT_EIGEN_NEAR(mean,
                        Eigen::MatrixXd(model.R_per_sample() / static_cast<double>(m) + model.Q_per_sample() * (m / 3.0 + 1.0 / (6.0 * m))),
                        1e-12, 0.0);
    }
    const double z = n >= 15 ? 4.5 : 6.0;
    for (int i = 0; i < g; ++i) {
      for (int j = 0; j <= i; ++j) {
        const double var = (n * (l.g0(i, i) * l.g0(j, j) + l.g0(i, j) * l.g0(i, j)) +
                            2.0 * (n - 1.0) * (l.g1(i, i) * l.g1(j, j) + l.g1(i, j) * l.g1(i, j))) /
                           (4.0 * n * n);
        EXPECT_NEAR(set.ac[k](i, j), mean(i, j), z * std::sqrt(var))
            << "m = " << m << " (" << n << " terms), entry (" << i << "," << j << "), SE " << std::sqrt(var);
      }
    }
  }
}

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_SIMULATOR_ALLAN_CHECK_H_
