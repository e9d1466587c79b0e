// The delta-method standard error of a square root (vgyro/core/delta_method.h).
#include "vgyro/core/delta_method.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace vgyro {

double SqrtStderr(double x, double se_x, double factor, SqrtStderrAtZero at_zero) {
  if (x > 0.0) return factor * se_x / (2.0 * std::sqrt(x));
  switch (at_zero) {
    case SqrtStderrAtZero::kZero: return 0.0;
    case SqrtStderrAtZero::kBound: return factor * std::sqrt(std::max(se_x, 0.0));
    case SqrtStderrAtZero::kNaN: break;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

}  // namespace vgyro
