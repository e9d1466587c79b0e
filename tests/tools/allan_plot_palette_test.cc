// The Allan plot's palette holds any number of series: no PLplot colour-map errors (cmap0 has 16 slots by
// default; 8 gyros and 6 fusers used to overflow it) and distinct colours for every series.
#include <cmath>
#include <regex>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "allan_plot.h"
#include "tool_test_util.h"

namespace vgyro::tools {
namespace {

AdevSeries Series(const std::string& label, double scale) {
  AdevSeries s;
  s.label = label;
  for (int k = 0; k < 8; ++k) {
    const double tau = std::pow(2.0, k);
    s.tau_s.push_back(tau);
    s.adev_rad_s.push_back(scale * 1e-3 / std::sqrt(tau));
  }
  return s;
}

TEST(AllanPlotPalette, TenGyrosAndNineFusersWithoutColourMapErrors) {
  const std::string dir = vgyro::testing::TempDir("palette");
  AllanPlotData d;
  d.title = "palette";
  for (int i = 0; i < 10; ++i) {
    d.gyros.push_back(Series("g" + std::to_string(i), 1.0 + 0.1 * i));
    d.gyro_models.push_back({"fit", 1e-6 * (1.0 + 0.1 * i), 0.0});
  }
  for (int i = 0; i < 9; ++i) {
    d.virtual_measured.push_back(Series("v" + std::to_string(i), 0.5 + 0.01 * i));
    d.virtual_models.push_back({"pred", 0.25e-6, 0.0});
  }
  ::testing::internal::CaptureStderr();
  const Status s = WriteAllanPlot(d, dir + "/p.svg");
  const std::string err = ::testing::internal::GetCapturedStderr();
  ASSERT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(err.find("PLPLOT"), std::string::npos) << err;
  EXPECT_EQ(err.find("Illegal"), std::string::npos) << err;
  // Distinct stroke colours: 10 gyros + 9 fusers + black/grid at least.
  const std::string svg = vgyro::testing::ReadFile(dir + "/p.svg");
  std::set<std::string> colours;
  const std::regex re("#[0-9a-fA-F]{6}");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), re); it != std::sregex_iterator(); ++it) {
    colours.insert(it->str());
  }
  EXPECT_GE(colours.size(), 19u);
}

}  // namespace
}  // namespace vgyro::tools
