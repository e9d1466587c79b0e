// TestWhiteNoiseCorrelation (vgyro/calib/whittle.h): a diagonal or a full white-noise matrix for the whittle fit.
#include <algorithm>
#include <cmath>

#include "vgyro/calib/whittle.h"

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

}  // namespace vgyro
