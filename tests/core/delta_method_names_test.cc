// vgyro/core/delta_method.h (the delta-method SE of a square root, its rules at zero) and
// vgyro/core/gyro_names.h (the default gyro name).
#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/core/delta_method.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/core/units.h"

namespace vgyro {
namespace {

TEST(SqrtStderr, DeltaMethodAwayFromZero) {
  // y = f sqrt(x): dy/dx = f / (2 sqrt x); x = 4, se_x = 0.2, f = 3 -> 3 * 0.2 / 4 = 0.15.
  EXPECT_DOUBLE_EQ(SqrtStderr(4.0, 0.2, 3.0), 0.15);
  EXPECT_DOUBLE_EQ(SqrtStderr(4.0, 0.2), 0.05);
  // Against a numerical derivative of the ARW conversion (central difference, step h = 1e-6 x: truncation
  // error ~ (h/x)^2 = 1e-12 relative, rounding ~ 2 u x / h = 2e-10 relative; tolerance 1e-8).
  const double r = 2.5e-7, se = 1e-8, h = r * 1e-6;
  const double slope = (PsdToArwDegPerSqrtH(r + h) - PsdToArwDegPerSqrtH(r - h)) / (2.0 * h);
  EXPECT_NEAR(SqrtStderr(r, se, ArwPerSqrtPsdFactor()) / (slope * se), 1.0, 1e-8);
  EXPECT_NEAR(PsdToRrwDegPerHPerSqrtH(r) / std::sqrt(r), RrwPerSqrtPsdFactor(), 1e-12 * RrwPerSqrtPsdFactor());
}

TEST(SqrtStderr, RulesAtZero) {
  for (double x : {0.0, -1e-9}) {
    EXPECT_TRUE(std::isnan(SqrtStderr(x, 0.04, 2.0)));
    EXPECT_TRUE(std::isnan(SqrtStderr(x, 0.04, 2.0, SqrtStderrAtZero::kNaN)));
    EXPECT_EQ(SqrtStderr(x, 0.04, 2.0, SqrtStderrAtZero::kZero), 0.0);
    EXPECT_DOUBLE_EQ(SqrtStderr(x, 0.04, 2.0, SqrtStderrAtZero::kBound), 0.4);  // 2 sqrt(0.04)
    EXPECT_EQ(SqrtStderr(x, -0.04, 2.0, SqrtStderrAtZero::kBound), 0.0);        // negative se clamped
  }
}

TEST(GyroNames, DefaultAndFallback) {
  EXPECT_EQ(DefaultGyroName(0), "g0");
  EXPECT_EQ(DefaultGyroName(27), "g27");
  EXPECT_EQ(DefaultGyroNames(3), (std::vector<std::string>{"g0", "g1", "g2"}));
  EXPECT_TRUE(DefaultGyroNames(0).empty());
  const std::vector<std::string> names = {"x", "y"};
  EXPECT_EQ(GyroNameOr(names, 1), "y");
  EXPECT_EQ(GyroNameOr(names, 2), "g2");
  EXPECT_EQ(GyroNameOr({}, 0), "g0");
}

}  // namespace
}  // namespace vgyro
