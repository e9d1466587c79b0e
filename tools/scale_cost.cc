// The cost of an Allan scale grid (see scale_cost.h).
#include "scale_cost.h"

#include <cstdio>

#include "vgyro/allan/allan.h"

namespace vgyro::tools {
namespace {
constexpr double kMeasuredOperationsPerSecond = 3.2e9;
}  // namespace

double AllanScaleWork(std::int64_t n, const std::vector<std::int64_t>& m, AllanEstimator estimator) {
  double work = 0.0;
  for (std::int64_t mm : m) {
    if (mm <= 0) continue;
    if (estimator == AllanEstimator::kOverlapping) {
      const double d = static_cast<double>(n) - 2.0 * static_cast<double>(mm) + 1.0;
      work += d > 0.0 ? d : 0.0;
    } else {
      work += static_cast<double>(n / mm);
    }
  }
  return work;
}

std::string LongScaleGridWarning(std::int64_t n, const std::vector<std::int64_t>& m, AllanEstimator estimator) {
  const double work = AllanScaleWork(n, m, estimator);
  if (!(work > kLongScaleGridWork)) return "";
  double octave_work = 0.0;
  auto octave = MakeScales("octave", n, estimator);
  if (octave.ok()) octave_work = AllanScaleWork(n, *octave, estimator);
  // Measured: --taus all on N = 1e6 (2.5e11 operations) took 78 s of CPU on the 2-core dev machine
  // (87 % in the estimator's pass, the rest in the bounds): ~3.2e9 operations per second, all included.
  const double cpu_s = work / kMeasuredOperationsPerSecond;
  char line[640];
  std::snprintf(line, sizeof line,
                "%zu scales on %lld samples: %.2g sample operations per gyro (%s), %.0fx the octave grid's; expect "
                "roughly %.0f s of CPU per gyro (at the ~3.2e9 per second measured on a 2-core machine). The same "
                "estimator on fewer scales is far cheaper: --taus octave, decade or K/decade (e.g. 100/decade)",
                m.size(), static_cast<long long>(n), work,
                estimator == AllanEstimator::kOverlapping ? "each scale is a pass over the record" : "N/m per scale",
                octave_work > 0.0 ? work / octave_work : 0.0, cpu_s);
  return line;
}

}  // namespace vgyro::tools
