// Report folders: the Allan plot is written as valid SVG and PNG, report.md holds the tables.
#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "calibration_report.h"
#include "report.h"
#include "tool_test_util.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::ReadFile;
using testing::TempDir;

bool IsPng(const std::string& bytes) {
  return bytes.size() > 8 && bytes.compare(0, 8, std::string("\x89PNG\r\n\x1a\n", 8)) == 0;
}
bool IsSvg(const std::string& text) {
  return text.find("<svg") != std::string::npos && text.find("</svg>") != std::string::npos;
}

TEST(Report, CalibrationReportFiles) {
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  SimulatorOptions so;
  so.seed = 5;
  auto sim = ArraySimulator::Create(m, so);
  ASSERT_TRUE(sim.ok());
  Eigen::MatrixXd y(6, 1 << 14);
  sim->Generate(y);
  auto scales = MakeScales("octave", y.cols(), AllanEstimator::kOverlapping);
  ASSERT_TRUE(scales.ok());
  auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, *scales, true);
  ASSERT_TRUE(set.ok()) << set.status().message();
  const tools::AllanPlotData plot = tools::CalibrationPlot(*set, m, "test");
  EXPECT_EQ(plot.gyros.size(), 6u);
  EXPECT_EQ(plot.gyro_models.size(), 6u);
  ASSERT_EQ(plot.virtual_measured.size(), 2u);  // average and OLC
  // The virtual series is c' AC c of the set: at the first scale for the average (c = 1/6).
  const Eigen::VectorXd c = Eigen::VectorXd::Constant(6, 1.0 / 6);
  EXPECT_NEAR(plot.virtual_measured[0].adev_rad_s[0], std::sqrt(c.dot(set->ac[0] * c)), 1e-15);
  ASSERT_EQ(plot.virtual_measured[0].lo_rad_s.size(), plot.virtual_measured[0].tau_s.size());
  for (size_t k = 0; k < plot.virtual_measured[0].tau_s.size(); ++k) {
    EXPECT_LT(plot.virtual_measured[0].lo_rad_s[k], plot.virtual_measured[0].hi_rad_s[k]);
  }

  const std::string dir = TempDir("out") + "/nested/report";
  ASSERT_TRUE(tools::WriteReport(dir, "Test report", tools::ModelMarkdown(m), plot, {"model.json"}).ok());
  const std::string png = ReadFile(dir + "/allan.png");
  const std::string svg = ReadFile(dir + "/allan.svg");
  const std::string md = ReadFile(dir + "/report.md");
  EXPECT_TRUE(IsPng(png)) << png.size() << " bytes";
  EXPECT_GT(png.size(), 10000u);
  EXPECT_TRUE(IsSvg(svg));
  EXPECT_NE(md.find("# Test report"), std::string::npos);
  EXPECT_NE(md.find("allan.png"), std::string::npos);
  EXPECT_NE(md.find("| olc |"), std::string::npos) << md;
  EXPECT_NE(md.find("model.json"), std::string::npos);
}

TEST(Report, CalibrateReportFolder) {
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  SimulatorOptions so;
  so.seed = 9;
  auto sim = ArraySimulator::Create(m, so);
  ASSERT_TRUE(sim.ok());
  GyroRecord rec;
  rec.sample_period_s = 1.0;
  rec.gyro_names = m.gyro_names();
  rec.samples.resize(6, 1 << 16);
  sim->Generate(rec.samples);
  CalibrationOptions co;
  auto cal = CalibrateRecord(rec, co);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  const std::string dir = TempDir("cal");
  ASSERT_TRUE(tools::WriteCalibrationReport(*cal, dir, "sim").ok());
  EXPECT_TRUE(IsPng(ReadFile(dir + "/allan.png")));
  EXPECT_TRUE(IsSvg(ReadFile(dir + "/allan.svg")));
  const std::string md = ReadFile(dir + "/report.md");
  EXPECT_NE(md.find("ARW [deg/"), std::string::npos) << md;
  EXPECT_NE(md.find("White-noise correlation"), std::string::npos);
  // allow_misfit: this short record's RRW need not be identified; the guard itself is tested with the CLI.
  ASSERT_TRUE(tools::WriteCalibrationKalibr(cal->model, "olc", dir + "/imu.yaml", "sim", true).ok());
  EXPECT_NE(ReadFile(dir + "/imu.yaml").find("gyroscope_random_walk:"), std::string::npos);
  EXPECT_FALSE(tools::WriteCalibrationKalibr(cal->model, "bogus", dir + "/x.yaml", "sim").ok());
}

TEST(Report, BadPlotPathIsAnError) {
  tools::AllanPlotData plot;
  EXPECT_FALSE(tools::WriteAllanPlot(plot, "/nonexistent-dir/x.png").ok());
  plot.gyros.push_back({"g", {1, 2}, {1e-3, 1e-3}, {}, {}});
  EXPECT_EQ(tools::WriteAllanPlot(plot, TempDir("bad") + "/x.jpg").code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(tools::WriteAllanPlot(plot, "/nonexistent-dir/x.png").ok());
}

TEST(Report, CorrelationMatrix) {
  Eigen::MatrixXd m(2, 2);
  m << 4, 1, 1, 9;
  const Eigen::MatrixXd c = tools::CorrelationMatrix(m);
  EXPECT_DOUBLE_EQ(c(0, 0), 1.0);
  EXPECT_DOUBLE_EQ(c(0, 1), 1.0 / 6.0);
}

}  // namespace
}  // namespace vgyro
