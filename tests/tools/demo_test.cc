// `vgyro demo` end to end: it runs, prints its tables and writes its files; the OLC virtual gyro's
// drift gain over the average is the 4.26 of MATH.md §8 within the Monte-Carlo error of one record.
#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tool_test_util.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {
namespace {

using testing::ReadFile;
using testing::RunVgyro;
using testing::TempDir;

// MATH.md §8: drift of the average over the OLC bound, 2.465444e-14 / 5.793185e-15.
constexpr double kOptimalGain = 2.465444e-14 / 5.793185e-15;  // 4.2558

const nlohmann::json* FindFuser(const nlohmann::json& j, const std::string& name) {
  for (const auto& f : j["fusers"]) {
    if (f["name"] == name) return &f;
  }
  return nullptr;
}

TEST(Demo, RunsAndWritesItsFiles) {
  const std::string dir = TempDir("out");
  // The default record length, 2^20 epochs (the calibration's accuracy targets are stated for it).
  // The large-array section has its own test below.
  const auto r =
      RunVgyro("demo --samples 1048576 --seed 11 --large-array-samples 0 -q --out-dir " + dir + "/demo", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  for (const char* f : {"model_true.json", "model_paper.json", "model_joint.json", "comparison.json", "imu_olc.yaml",
                        "report.md", "allan.png", "allan.svg"}) {
    EXPECT_TRUE(std::filesystem::exists(dir + "/demo/" + f)) << f;
    EXPECT_GT(std::filesystem::file_size(dir + "/demo/" + f), 100u) << f;
  }
  for (const char* text : {"average", "diagonal", "olc", "kalman", "paper", "joint", "drift gain", "deg/\u221ah"}) {
    EXPECT_NE(r.out.find(text), std::string::npos) << text << "\n" << r.out;
  }
  EXPECT_TRUE(r.err.empty()) << r.err;  // -q: nothing on stderr

  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir + "/demo/comparison.json"));
  const nlohmann::json* avg = FindFuser(j, "average");
  const nlohmann::json* olc = FindFuser(j, "olc");
  ASSERT_NE(avg, nullptr);
  ASSERT_NE(olc, nullptr);
  // Theory, exact: the true average drift over the true OLC bound.
  EXPECT_NEAR((*avg)["true"]["Q_rad2_per_s3"].get<double>() / j["true_bounds"]["Q_rad2_per_s3"].get<double>(),
              kOptimalGain, 1e-5);
  // The OLC weights come from the fitted Q, so their true gain is kOptimalGain * efficiency: never above
  // the optimum (the OLC of the true Q is optimal) and, by the calibration's accuracy target (joint fit
  // efficiency >= 0.85 on every seed at 2^20), not far below it.
  const double g_true = olc->at("drift_gain_over_average")["true"].get<double>();
  EXPECT_LE(g_true, kOptimalGain * (1 + 1e-9));
  EXPECT_GE(g_true, 0.85 * kOptimalGain);
  // The measured gain is the ratio of the two Allan-fitted drifts of the fused outputs. Its relative
  // standard error is at most sqrt(rse_avg^2 + rse_olc^2) (the two estimates come from the same record
  // and are positively correlated, which only lowers the variance of the ratio); 3 sigma.
  const auto& ma = (*avg)["measured"];
  const auto& mo = (*olc)["measured"];
  ASSERT_TRUE(ma["Q_identified"].get<bool>());
  ASSERT_TRUE(mo["Q_identified"].get<bool>());
  const double rse = std::hypot(ma["Q_stderr"].get<double>() / ma["Q_rad2_per_s3"].get<double>(),
                                mo["Q_stderr"].get<double>() / mo["Q_rad2_per_s3"].get<double>());
  const double g_meas = olc->at("drift_gain_over_average")["measured"].get<double>();
  EXPECT_GT(rse, 0.0);
  EXPECT_LT(rse, 0.3);  // the record is long enough to measure drift at all
  EXPECT_NEAR(g_meas, g_true, 3 * rse * g_true) << "rse " << rse;
}

TEST(Demo, UnwritableOutDirIsAnError) {
  const std::string dir = TempDir("bad");
  { std::ofstream(dir + "/file") << "x"; }
  const auto r = RunVgyro("demo --samples 4096 --large-array-samples 0 -q --out-dir " + dir + "/file/sub", dir);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("file/sub"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vgyro
