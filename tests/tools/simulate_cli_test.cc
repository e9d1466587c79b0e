// `vgyro simulate` end to end (issue 2 acceptance): the 6-gyro model of MATH.md §8, 10^6 samples, binary
// output with its sidecar; the record read back is the simulator's stream for that seed, bit for bit,
// and its Allan covariance follows R_d/m + Q_d m/3 within the standard errors derived in
// tests/simulator_allan_check.h (which also covers white-part R_d at small m and random-walk Q_d at large m).
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "simulator_allan_check.h"
#include "vgyro/calib/allan.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

std::string TempDir() {
  const auto d = std::filesystem::path(VGYRO_TEST_TMP) /
                 ("vgyro_simulate_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
                  std::to_string(static_cast<long>(std::hash<std::string>{}(
                      ::testing::UnitTest::GetInstance()->current_test_info()->name()))));
  std::filesystem::create_directories(d);
  return d.string();
}

int RunVgyro(const std::string& args) {
  const std::string cmd = std::string(VGYRO_EXE) + " " + args;
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

const std::string kModel = std::string(VGYRO_SOURCE_DIR) + "/docs/examples/six_gyro_model.json";

TEST(SimulateCli, MillionSamplesBinaryPassesTheStatisticalChecks) {
  const std::string dir = TempDir();
  const std::string out = dir + "/x.bin";
  ASSERT_EQ(RunVgyro("simulate --model " + kModel + " --samples 1000000 --seed 3 -q -o " + out), 0);
  ASSERT_TRUE(std::filesystem::exists(out + ".json"));
  EXPECT_EQ(std::filesystem::file_size(out), 1000000u * 6u * 8u);
  std::ifstream sc(out + ".json");
  const nlohmann::json j = nlohmann::json::parse(sc);
  EXPECT_EQ(j.at("sample_period_s").get<double>(), 1.0);
  EXPECT_EQ(j.at("gyros").size(), 6u);

  auto model = LoadModel(kModel);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  // The example file is MATH.md §8's model.
  EXPECT_EIGEN_NEAR(model->Q_per_sample(), ReferenceSixGyroModel().Q_per_sample(), 1e-12, 0.0);
  EXPECT_EIGEN_NEAR(model->R_per_sample(), ReferenceSixGyroModel().R_per_sample(), 1e-12, 0.0);

  TimingReport timing;
  auto rec = ReadRecord(out, {}, &timing);
  ASSERT_TRUE(rec.ok()) << rec.status().ToString();
  ASSERT_EQ(rec->num_gyros(), 6);
  ASSERT_EQ(rec->num_epochs(), 1000000);
  EXPECT_EQ(rec->gyro_names, model->gyro_names());

  SimulatorOptions opt;
  opt.seed = 3;
  auto sim = ArraySimulator::Create(*model, opt);
  Eigen::MatrixXd expect(6, 1000000);
  sim->Generate(expect);
  EXPECT_TRUE(rec->samples == expect) << "the file is not the simulator's stream for seed 3";

  auto scales = MakeScales("octave", rec->num_epochs(), AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(scales.ok());
  auto set = ComputeAllanCovariance(*rec, AllanEstimator::kNonOverlapping, *scales);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  vgyro::testing::ExpectAllanFollowsModel(*set, *model, RandomWalkSampling::kIntervalAverage);
  std::filesystem::remove_all(dir);
}

TEST(SimulateCli, CsvGzipAndErrors) {
  const std::string dir = TempDir();
  const std::string out = dir + "/y.csv.gz";
  ASSERT_EQ(RunVgyro("simulate --model " + kModel + " --samples 1000 --rate const:0.5 -q -o " + out), 0);
  auto rec = ReadRecord(out, {});
  ASSERT_TRUE(rec.ok()) << rec.status().ToString();
  EXPECT_EQ(rec->num_epochs(), 1000);
  // SE of the mean of g = 6 gyros x n = 1000 samples of y = w + b_k + v_k (b_0 = 0): the white part
  // 1'R_d 1 / n and the random walk's 1'Q_d 1 (n-1)(2n-1)/(6n) (the mean of b_k = sum_{j<k} u_j),
  // over g^2: 6.2e-6 rad/s; checked at 4 SE (it was 1e-3, about 160 SE).
  auto model = LoadModel(kModel);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  const double n = 1000.0, g = 6.0;
  const double var_mean = (model->R_per_sample().sum() / n + model->Q_per_sample().sum() * (n - 1) * (2 * n - 1) / (6 * n)) / (g * g);
  EXPECT_NEAR(rec->samples.mean(), 0.5, 4.0 * std::sqrt(var_mean)) << "SE " << std::sqrt(var_mean);
  EXPECT_LT(std::sqrt(var_mean), 1e-5);
  // Usage errors exit 2, a bad model file 3.
  EXPECT_EQ(RunVgyro("simulate --model " + kModel + " --samples 10 --rate wobble -q -o " + dir + "/z.csv 2>/dev/null"), 2);
  EXPECT_EQ(RunVgyro("simulate --model " + kModel + " -o " + dir + "/z.csv 2>/dev/null"), 2);
  std::ofstream(dir + "/bad.json") << "{not json";
  EXPECT_EQ(RunVgyro("simulate --model " + dir + "/bad.json --samples 10 -q -o " + dir + "/z.csv 2>/dev/null"), 3);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vgyro
