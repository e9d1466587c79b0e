// tools/scale_cost.h: the work of an Allan scale grid and the warning of `vgyro allan` for a grid that runs
// for minutes. Counted exactly on small cases; the warning's threshold checked on the grids of a record of
// 1e6 samples (every scale: warned) and 1e5 (every scale: ~2.5e9 operations, not warned), without running them.
#include "scale_cost.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"

namespace vgyro::tools {
namespace {

TEST(ScaleCost, WorkIsCountedPerScale) {
  // Overlapping: N - 2m + 1 second differences at scale m; non-overlapping: floor(N/m) clusters.
  EXPECT_EQ(AllanScaleWork(10, {1, 2}, AllanEstimator::kOverlapping), 9.0 + 7.0);
  EXPECT_EQ(AllanScaleWork(10, {6}, AllanEstimator::kOverlapping), 0.0);  // no difference fits
  EXPECT_EQ(AllanScaleWork(10, {1, 3}, AllanEstimator::kNonOverlapping), 10.0 + 3.0);
}

TEST(ScaleCost, AllScalesOnALongRecordAreAnnounced) {
  const std::int64_t n = 1000000;
  auto all = MakeScales("all", n, AllanEstimator::kOverlapping);
  ASSERT_TRUE(all.ok()) << all.status().message();
  // Every m = 1 .. M (M = N/2 - 1, the largest with at least two differences' worth of clusters):
  // sum_{m=1}^{M} (N - 2m + 1) = M (N + 1) - M (M + 1), exact in double (< 2^53).
  const double M = static_cast<double>(all->size());
  ASSERT_EQ(all->front(), 1);
  ASSERT_EQ(all->back(), static_cast<std::int64_t>(all->size()));
  EXPECT_EQ(AllanScaleWork(n, *all, AllanEstimator::kOverlapping), M * (n + 1.0) - M * (M + 1.0));
  const std::string w = LongScaleGridWarning(n, *all, AllanEstimator::kOverlapping);
  EXPECT_NE(w.find(std::to_string(all->size()) + " scales on 1000000 samples"), std::string::npos) << w;
  EXPECT_NE(w.find("--taus octave"), std::string::npos) << w;
  // Cheap grids say nothing: octave on the same record, every scale on 1e5 samples (2.5e9 operations),
  // and every scale with the non-overlapping estimator (sum N/m ~ N ln N).
  auto octave = MakeScales("octave", n, AllanEstimator::kOverlapping);
  ASSERT_TRUE(octave.ok());
  EXPECT_EQ(LongScaleGridWarning(n, *octave, AllanEstimator::kOverlapping), "");
  auto all_short = MakeScales("all", 100000, AllanEstimator::kOverlapping);
  ASSERT_TRUE(all_short.ok());
  EXPECT_EQ(LongScaleGridWarning(100000, *all_short, AllanEstimator::kOverlapping), "");
  auto all_non = MakeScales("all", n, AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(all_non.ok());
  EXPECT_EQ(LongScaleGridWarning(n, *all_non, AllanEstimator::kNonOverlapping), "");
}

}  // namespace
}  // namespace vgyro::tools
