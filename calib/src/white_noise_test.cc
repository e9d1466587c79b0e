// Tests of a diagonal white-noise matrix: TestWhiteNoiseCorrelation (vgyro/calib/whittle.h), which chooses the whittle
// fit's R, and the joint fit's hint WhiteNoiseCorrelationHint (calibrate_internal.h).
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "calibrate_internal.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro {

StatusOr<WhiteNoiseCorrelationTest> TestWhiteNoiseCorrelation(const WhittleSpectrum& sp, double alpha) {
  if (!(alpha > 0.0 && alpha < 1.0)) return InvalidArgumentError("white-noise correlation test: alpha must be in (0, 1)");
  const int g = sp.num_gyros();
  WhiteNoiseCorrelationTest out;
  if (g < 2) return out;
  constexpr double kPi = 3.14159265358979323846;
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(g, g);
  double n = 0.0;
  for (size_t b = 0; b < sp.periodogram.size(); ++b) {
    if (sp.omega[b] < 0.5 * kPi || !(sp.a[b] > 0.0)) continue;
    c += (sp.count[b] / sp.a[b]) * sp.periodogram[b];
    n += sp.count[b];
  }
  out.frequencies = static_cast<std::int64_t>(n);
  if (n < 2.0) return out;  // too short a record to test: the diagonal R stands
  const double z_scale = std::sqrt(2.0 * n / std::max(sp.variance_inflation, 1.0));
  for (int j = 0; j < g; ++j) {
    for (int i = j + 1; i < g; ++i) {
      const double den = std::sqrt(c(i, i) * c(j, j));
      if (!(den > 0.0)) continue;  // a constant gyro: nothing to correlate
      const double r = c(i, j) / den, z = std::abs(r) * z_scale;
      if (z > out.max_abs_z) {
        out.max_abs_z = z;
        out.correlation = r;
        out.gyro_a = j;
        out.gyro_b = i;
      }
    }
  }
  const double pairs = 0.5 * g * (g - 1.0);
  out.p_value = std::min(1.0, pairs * std::erfc(out.max_abs_z / std::sqrt(2.0)));
  out.diagonal_rejected = out.p_value < alpha;
  return out;
}

namespace calib_internal {

std::string WhiteNoiseCorrelationHint(const AllanCovarianceSet& set, double alpha) {
  const int g = set.num_gyros();
  if (g < 2 || set.diagonal_only || set.m.empty() || set.count.empty() || !(set.count[0] > 2)) return "";
  // At the shortest scale m the Allan covariances are white-noise dominated: r_ij = AC_ij / sqrt(AC_ii AC_jj) is the
  // correlation of the cluster differences d_k. Under a diagonal R, d_i and d_j are independent, and r_ij is about
  // N(0, S / n) (Bartlett), n the terms averaged and S = sum_h rho(h)^2 over the lags between those terms: the
  // overlapping estimator's d_k are a moving average of white noise with rho(h) = (2 t(h) - t(h - m) - t(h + m)) /
  // (2 m), t(h) = max(0, m - |h|) (S = 1.5 at m = 1); the non-overlapping estimator's adjacent d_k share one
  // cluster: rho(1) = -1/2, S = 1.5.
  const std::int64_t m = set.m[0];
  double sum_rho2 = 1.5;
  if (set.estimator == AllanEstimator::kOverlapping) {
    auto t = [m](std::int64_t h) { return static_cast<double>(std::max<std::int64_t>(0, m - (h < 0 ? -h : h))); };
    sum_rho2 = 0.0;
    for (std::int64_t h = -2 * m; h <= 2 * m; ++h) {
      const double rho = (2.0 * t(h) - t(h - m) - t(h + m)) / (2.0 * static_cast<double>(m));
      sum_rho2 += rho * rho;
    }
  }
  const Eigen::MatrixXd& a = set.ac[0];
  const double n = static_cast<double>(set.count[0]);
  const double z_scale = std::sqrt(n / sum_rho2);
  double best = 0.0, r_best = 0.0;
  int bi = -1, bj = -1;
  for (int j = 0; j < g; ++j) {
    for (int i = j + 1; i < g; ++i) {
      const double den = std::sqrt(a(i, i) * a(j, j));
      if (!(den > 0.0)) continue;
      const double r = a(i, j) / den, z = std::abs(r) * z_scale;
      if (z > best) {
        best = z;
        r_best = r;
        bi = i;
        bj = j;
      }
    }
  }
  const double p = std::min(1.0, 0.5 * g * (g - 1.0) * std::erfc(best / std::sqrt(2.0)));
  if (bi < 0 || !(p < alpha)) return "";
  std::ostringstream os;
  os.precision(3);
  os << "white noise: at tau = " << set.tau_s(0) << " s the Allan covariance of " << GyroNameOr(set.gyro_names, bj)
     << " and " << GyroNameOr(set.gyro_names, bi) << " is a correlation of r = " << r_best
     << " (|z| = " << best << ", Bonferroni p = " << p << " over " << g * (g - 1) / 2
     << " pairs): the white noise looks correlated, which a diagonal R cannot fit; consider a full R "
        "(JointFitOptions::full_r)";
  return os.str();
}

}  // namespace calib_internal
}  // namespace vgyro
