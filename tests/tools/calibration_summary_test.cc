// tools/calibration_summary.h: the text summary `vgyro calibrate` prints and the Python module's
// report() returns, on a hand-made CalibrationResult (no fit run), so that every line is known: the
// misfit warning, a gyro with and one without identified RRW, the OLC drift and weights, the notes.
// The expected lines are the text as it was printed from calib/ before the function moved to tools/.
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "calibration_summary.h"
#include "vgyro/calib/calibrate.h"

namespace vgyro {
namespace {

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) out.push_back(line);
  return out;
}

CalibrationResult HandMadeResult(bool adequate) {
  CalibrationResult r;
  r.summary.method = "joint";
  r.acov.gyro_names = {"g0", "g1"};
  AdequacyResult a;
  a.chi2 = 50.0;
  a.dof = 10;
  a.p_value = 1e-6;
  a.significance = 0.01;
  a.adequate = adequate;
  a.se_inflation = adequate ? 1.0 : 2.0;
  a.tau_s = {1.0, 2.0};
  a.gyro_mean_z2 = Eigen::Vector2d(6.0, 4.0);
  a.scale_mean_z2 = Eigen::Vector2d(3.0, 7.0);
  a.worst_gyros = {0};
  a.worst_scales = {1};
  r.adequacy = a;
  GyroCalibration g0;
  g0.name = "g0";
  g0.arw_deg_per_sqrt_h = 0.25;
  g0.arw_stderr_deg_per_sqrt_h = 0.01;
  g0.rrw_deg_per_h_per_sqrt_h = 3.5;
  g0.rrw_stderr_deg_per_h_per_sqrt_h = 0.5;
  GyroCalibration g1;
  g1.name = "g1";
  g1.arw_deg_per_sqrt_h = 0.3;
  g1.q_identified = false;
  g1.rrw_upper_bound_deg_per_h_per_sqrt_h = 1.5;
  r.gyros = {g0, g1};
  r.olc_available = true;
  r.olc_drift_rad2_per_s3 = 2e-12;
  r.olc_weights = Eigen::Vector2d(0.75, 0.25);
  r.notes = {"first note"};
  return r;
}

TEST(CalibrationSummary, MisfitWarnsAndEveryLineIsAsPrinted) {
  const CalibrationResult r = HandMadeResult(/*adequate=*/false);
  const std::vector<std::string> lines = Lines(tools::FormatCalibrationSummary(r));
  ASSERT_EQ(lines.size(), 8u) << tools::FormatCalibrationSummary(r);
  EXPECT_EQ(lines[0], r.summary.BriefReport());
  EXPECT_EQ(lines[1], "WARNING: " + r.adequacy->Summary(r.acov.gyro_names));
  EXPECT_EQ(lines[1].rfind("WARNING: model adequacy: misfit", 0), 0u) << lines[1];
  EXPECT_EQ(lines[2], "gyro        ARW [deg/sqrt(h)]          RRW [deg/h/sqrt(h)]");
  EXPECT_EQ(lines[3], "  g0  0.25 +- 0.01    3.5 +- 0.5");
  EXPECT_EQ(lines[4], "  g1  0.3    not identified (<= 1.5)");
  // RRW of Q = 2e-12 rad^2/s^3: sqrt(Q) 180/pi 3600^1.5 = 17.5 deg/h/sqrt(h) (4 significant digits).
  EXPECT_EQ(lines[5], "OLC drift 1/(1'Q^-1 1) = 2e-12 rad^2/s^3 (RRW 17.5 deg/h/sqrt(h))");
  EXPECT_EQ(lines[6], "OLC weights: 0.75 0.25");
  EXPECT_EQ(lines[7], "note: first note");
}

// With the prediction (PredictOlcDrift), a line after the in-sample value: the drift the weights will have.
TEST(CalibrationSummary, PredictedOlcDriftFollowsTheInSampleValue) {
  CalibrationResult r = HandMadeResult(/*adequate=*/true);
  r.olc_drift_stderr_rad2_per_s3 = 1e-13;
  r.olc_drift_predicted_rad2_per_s3 = 8e-12;  // RRW 2 x 17.5
  r.olc_drift_predicted_stderr_rad2_per_s3 = 5e-13;
  const std::string text = tools::FormatCalibrationSummary(r);
  EXPECT_NE(text.find("OLC drift 1/(1'Q^-1 1) = 2e-12 rad^2/s^3 +- 1e-13 (RRW 17.5 deg/h/sqrt(h))\n"
                      "OLC drift predicted for these weights under the true Q = 8e-12 +- 5e-13 rad^2/s^3 (RRW 35 "
                      "deg/h/sqrt(h); 1/(1'Q^-1 1) above is the in-sample minimum, biased low)\n"
                      "OLC weights: 0.75 0.25\n"),
            std::string::npos)
      << text;
}

TEST(CalibrationSummary, UnidentifiedArwPrintsItsBoundNotTheValue) {
  CalibrationResult r = HandMadeResult(/*adequate=*/true);
  r.gyros[0].r_identified = false;
  r.gyros[0].arw_deg_per_sqrt_h = 6.8e-8;
  r.gyros[0].arw_stderr_deg_per_sqrt_h = 1.6e7;
  r.gyros[0].arw_upper_bound_deg_per_sqrt_h = 2.75;
  const std::string text = tools::FormatCalibrationSummary(r);
  EXPECT_NE(text.find("  g0  not identified (<= 2.75)    3.5 +- 0.5\n"), std::string::npos) << text;
  EXPECT_EQ(text.find("6.8e-08"), std::string::npos) << text;
}

TEST(CalibrationSummary, AdequateFitHasNoWarning) {
  const CalibrationResult r = HandMadeResult(/*adequate=*/true);
  const std::string text = tools::FormatCalibrationSummary(r);
  EXPECT_EQ(text.find("WARNING"), std::string::npos) << text;
  EXPECT_NE(text.find("\nmodel adequacy: adequate (chi2 = 50 for 10 dof"), std::string::npos) << text;
}

}  // namespace
}  // namespace vgyro
