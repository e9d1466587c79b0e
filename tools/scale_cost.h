// tools/scale_cost.h: how much work an Allan scale grid costs, and the warning for a grid that runs for minutes.
//
// The overlapping estimator at scale m is one pass over the record (N - 2m + 1 second differences of the
// cumulative sum); `--taus all` asks for every m = 1 .. N/2, so its work grows as N^2 / 4 per gyro
// (~2.5e11 differences for N = 1e6: measured 78 s of CPU on the 2-core dev machine, 87 % of it in that pass).
// The non-overlapping estimator costs N/m per scale (N log N in all). The results do not depend on this:
// the warning only says what is coming and what is cheaper.
//
// Example:
//   const std::string w = LongScaleGridWarning(n, m, AllanEstimator::kOverlapping);
//   if (!w.empty()) std::cerr << "vgyro allan: warning: " << w << "\n";
#ifndef VGYRO_TOOLS_SCALE_COST_H_
#define VGYRO_TOOLS_SCALE_COST_H_

#include <cstdint>
#include <string>
#include <vector>

#include "vgyro/allan/allan_types.h"

namespace vgyro::tools {

// Sample operations per gyro of estimating the Allan variance at scales m of a record of n rate samples.
double AllanScaleWork(std::int64_t n, const std::vector<std::int64_t>& m, AllanEstimator estimator);

// Above this many sample operations per gyro (~6 s of CPU at the dev machine's ~3.2e9 per second, all
// included) the grid is announced: N > ~2.8e5 epochs with --taus all.
inline constexpr double kLongScaleGridWork = 2e10;

// "" when the grid is cheap, else one line: the scale count, the work, its ratio to the octave grid, the
// CPU time it predicts (from the dev machine's measured rate), and the cheaper grids with the same estimator.
std::string LongScaleGridWarning(std::int64_t n, const std::vector<std::int64_t>& m, AllanEstimator estimator);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_SCALE_COST_H_
