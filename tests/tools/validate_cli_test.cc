// `vgyro validate`: calibrate on the first part, fuse the held-out part (tools/cmd_validate.cc).
#include <string>

#include <gtest/gtest.h>

#include "tool_test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

Eigen::MatrixXd Simulate(const Eigen::Matrix3d& qd, std::int64_t n, std::uint64_t seed) {
  const double T = 0.01;
  Eigen::Matrix3d rd = Eigen::Vector3d(1.0, 1.5, 2.0).asDiagonal();
  rd *= 1e-6;
  auto model = ArrayNoiseModel::Create(T, rd * T, qd / T, {"a", "b", "c"});
  EXPECT_TRUE(model.ok()) << model.status().ToString();
  SimulatorOptions so;
  so.seed = seed;
  auto sim = ArraySimulator::Create(*model, so);
  Eigen::MatrixXd y(3, n);
  sim->Generate(y);
  return y;
}

std::string Write(const std::string& dir, const Eigen::MatrixXd& y) {
  GyroRecord rec;
  rec.samples = y;
  rec.sample_period_s = 0.01;
  rec.gyro_names = {"a", "b", "c"};
  const std::string p = dir + "/r.bin";
  EXPECT_TRUE(WriteRecord(rec, p, {}).ok());
  return p;
}

TEST(ValidateCli, HeldOutGainAndEmpiricalBaseline) {
  const std::string dir = testing::TempDir("gain");
  Eigen::Matrix3d qd;
  qd << 1.0, -0.6, 0.0, -0.6, 2.0, 0.0, 0.0, 0.0, 4.0;
  qd *= 1e-10;
  const std::string rec = Write(dir, Simulate(qd, 200000, 7));
  auto r = testing::RunVgyro("validate " + rec + " -q --report " + dir + "/v.md", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("olc"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("svo (empirical"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("warning: olc"), std::string::npos) << r.out;
  EXPECT_NE(testing::ReadFile(dir + "/v.md").find("| olc"), std::string::npos);
}

TEST(ValidateCli, WarnsWhenAFuserDriftsMoreThanTheAverageOnHeldOutData) {
  // The array changes between the halves: gyro c drifts least in the calibration half (OLC leans on it) and
  // most in the held-out half.
  const std::string dir = testing::TempDir("worse");
  Eigen::Matrix3d q1 = Eigen::Vector3d(4.0, 4.0, 0.1).asDiagonal(), q2 = Eigen::Vector3d(0.5, 0.5, 40.0).asDiagonal();
  q1 *= 1e-10;
  q2 *= 1e-10;
  Eigen::MatrixXd y(3, 200000);
  y.leftCols(100000) = Simulate(q1, 100000, 1);
  y.rightCols(100000) = Simulate(q2, 100000, 2);
  const std::string rec = Write(dir, y);
  auto r = testing::RunVgyro("validate " + rec + " -q --report " + dir + "/v.md", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("warning: olc drifts more than the plain average"), std::string::npos) << r.out;
  EXPECT_NE(testing::ReadFile(dir + "/v.md").find("olc drifts more than the plain average"), std::string::npos);
}

}  // namespace
}  // namespace vgyro
