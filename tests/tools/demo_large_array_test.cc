// `vgyro demo`'s large-array section end to end (28 gyros, ReferenceLargeArrayModel): one row per calibration
// method, the plain average and the true model's gain, and the model files it writes. Labelled slow: four
// calibrations of 28 gyros (about a minute in Release).
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <gtest/gtest.h>

#include "tool_test_util.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/large_reference_array.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

using testing::RunVgyro;
using testing::TempDir;

// The large-array section (28 gyros, two common drift factors): one row per calibration method, the plain average
// and the true model's gain. The possible gain is recomputed here from the library's model with an independent
// solve, and no calibration's weights can beat the true model's (efficiency <= 1, gain <= possible).
TEST(Demo, LargeArraySectionShowsTheGainOfEachMethodAgainstThePossibleOne) {
  const std::string dir = TempDir("large");
  const auto r = RunVgyro("demo --samples 1048576 --large-array-samples 200000 --seed 5 -q --out-dir " + dir + "/d", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const ArrayNoiseModel truth = ReferenceLargeArrayModel(28);
  const Eigen::MatrixXd& q = truth.Q_rad2_per_s3();
  const Eigen::VectorXd one = Eigen::VectorXd::Ones(28);
  const double possible = (one.dot(q * one) / (28.0 * 28.0)) * one.dot(q.ldlt().solve(one));
  const size_t at = r.out.find("Large array: 28 gyros");
  ASSERT_NE(at, std::string::npos) << r.out;
  std::istringstream lines(r.out.substr(at));
  std::string line;
  int methods = 0;
  bool saw_possible = false, saw_average = false;
  while (std::getline(lines, line)) {
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string x; words >> x;) w.push_back(x);
    if (line.rfind("true model (possible)", 0) == 0) {
      // "true model (possible)  -  -  1.000  GAIN ...": the gain is the 7th word.
      ASSERT_GE(w.size(), 7u) << line;
      EXPECT_EQ(w[5], "1.000") << line;
      EXPECT_NEAR(std::stod(w[6]), possible, 0.051) << line;  // printed with one decimal
      saw_possible = true;
    } else if (line.rfind("plain average", 0) == 0) {
      saw_average = true;
    } else if (line.rfind("joint", 0) == 0 || line.rfind("whittle", 0) == 0) {
      ++methods;
      if (line.find("failed") != std::string::npos) continue;  // a row that says why (printed below the table)
      // ... | time "x.y s" | efficiency | drift gain | ...: find the "s" token, then the two numbers.
      size_t k = 0;
      while (k < w.size() && w[k] != "s") ++k;
      ASSERT_LT(k + 2, w.size()) << line;
      if (w[k + 1] == "-") continue;  // no OLC weights (said below the table)
      EXPECT_LE(std::stod(w[k + 1]), 1.0005) << line;
      EXPECT_GT(std::stod(w[k + 1]), 0.0) << line;
      EXPECT_LE(std::stod(w[k + 2]), possible + 0.051) << line;
    }
  }
  EXPECT_EQ(methods, 4) << r.out;
  EXPECT_TRUE(saw_possible && saw_average) << r.out;
  EXPECT_NE(r.out.find("verdict"), std::string::npos);
  // The true model and each calibration's model are written for `simulate` / `calibrate` / `compare --truth`.
  auto written = LoadModel(dir + "/d/large_model_true.json");
  ASSERT_TRUE(written.ok()) << written.status().message();
  EXPECT_LE((written->Q_rad2_per_s3() - q).norm(), 1e-12 * q.norm());
  for (const char* f : {"large_model_joint.json", "large_model_joint_full_r.json", "large_model_joint_full_r_auto.json",
                        "large_model_whittle.json"}) {
    EXPECT_TRUE(LoadModel(dir + "/d/" + f).ok()) << f;
  }
}

}  // namespace
}  // namespace vgyro
