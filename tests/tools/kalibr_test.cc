// Kalibr imu.yaml: the values equal the ones derived from the model (independently here), per-sample
// values at the update rate, bad input rejected; and the file written by `vgyro compare --kalibr`.
#include <cmath>
#include <map>
#include <sstream>
#include <string>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "kalibr_export.h"
#include "tool_test_util.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

using testing::ReadFile;
using testing::RunVgyro;
using testing::TempDir;

// key: value pairs of a flat YAML file (comments stripped).
std::map<std::string, std::string> ParseFlatYaml(const std::string& text) {
  std::map<std::string, std::string> kv;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line = line.substr(0, hash);
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::string k = line.substr(0, colon), v = line.substr(colon + 1);
    auto trim = [](std::string s) {
      s.erase(0, s.find_first_not_of(" \t"));
      s.erase(s.find_last_not_of(" \t") + 1);
      return s;
    };
    kv[trim(k)] = trim(v);
  }
  return kv;
}

TEST(Kalibr, ValuesFromPsds) {
  tools::KalibrGyro k;
  k.fuser = "olc";
  k.r_rad2_per_s = 4e-8;
  k.q_rad2_per_s3 = 9e-14;
  k.sample_period_s = 0.01;
  auto text = tools::KalibrYaml(k);
  ASSERT_TRUE(text.ok()) << text.status().message();
  const auto kv = ParseFlatYaml(*text);
  EXPECT_NEAR(std::stod(kv.at("update_rate")), 100.0, 1e-9);
  EXPECT_NEAR(std::stod(kv.at("gyroscope_noise_density")), 2e-4, 1e-13);
  EXPECT_NEAR(std::stod(kv.at("gyroscope_random_walk")), 3e-7, 1e-16);
  EXPECT_NEAR(std::stod(kv.at("gyroscope_sigma_d")), 2e-3, 1e-12);     // sqrt(R/T) = 2e-4 / 0.1
  EXPECT_NEAR(std::stod(kv.at("gyroscope_sigma_bd")), 3e-8, 1e-17);    // sqrt(Q T) = 3e-7 * 0.1
  EXPECT_EQ(kv.at("rostopic"), "/imu0");
  EXPECT_EQ(kv.count("accelerometer_noise_density"), 0u);  // nothing invented
}

TEST(Kalibr, RejectsBadValues) {
  tools::KalibrGyro k;
  k.sample_period_s = 0.0;
  EXPECT_FALSE(tools::KalibrYaml(k).ok());
  k.sample_period_s = 1.0;
  k.r_rad2_per_s = -1.0;
  EXPECT_FALSE(tools::KalibrYaml(k).ok());
  k.r_rad2_per_s = NAN;
  EXPECT_FALSE(tools::KalibrYaml(k).ok());
}

TEST(Kalibr, ForFuserIsModelDerived) {
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  FuserOptions fo;
  fo.kind = FuserKind::kOlc;
  auto k = tools::KalibrForFuser(m, fo, "ref");
  ASSERT_TRUE(k.ok()) << k.status().message();
  // Independent: OLC weights Q^-1 1 / (1'Q^-1 1), drift 1/(1'Q^-1 1) = 5.793185e-15 (MATH.md §8, T = 1).
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(6);
  const Eigen::VectorXd qi1 = m.Q_rad2_per_s3().ldlt().solve(ones);
  const Eigen::VectorXd c = qi1 / ones.dot(qi1);
  EXPECT_NEAR(k->q_rad2_per_s3, 1.0 / ones.dot(qi1), 1e-12 / ones.dot(qi1));
  // MATH.md §8 prints 7 significant digits: half a unit in the last one (was 10 times 1e-6 relative).
  EXPECT_NEAR(k->q_rad2_per_s3, 5.793185e-15, 0.5e-21);
  EXPECT_NEAR(k->r_rad2_per_s, c.dot(m.R_rad2_per_s() * c), 1e-12 * k->r_rad2_per_s);
  EXPECT_NEAR(k->r_rad2_per_s, 1.038312e-07, 0.5e-13);
  EXPECT_EQ(k->sample_period_s, 1.0);
}

TEST(Kalibr, WrittenByCompare) {
  const std::string dir = TempDir("cmp");
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  ASSERT_TRUE(SaveModel(m, dir + "/m.json").ok());
  auto r = RunVgyro("simulate --model " + dir + "/m.json --samples 4096 -q -o " + dir + "/rec.csv", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunVgyro("compare " + dir + "/rec.csv --model " + dir + "/m.json --fusers average -q --kalibr " + dir +
                   "/imu.yaml --kalibr-fuser average",
               dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto kv = ParseFlatYaml(ReadFile(dir + "/imu.yaml"));
  // Average: c'Rc = 3.004630e-08, c'Qc = 2.465444e-14 (MATH.md §8).
  EXPECT_NEAR(std::stod(kv.at("gyroscope_noise_density")), std::sqrt(3.004630e-08), 1e-6 * std::sqrt(3.004630e-08));
  EXPECT_NEAR(std::stod(kv.at("gyroscope_random_walk")), std::sqrt(2.465444e-14), 1e-6 * std::sqrt(2.465444e-14));
  EXPECT_NEAR(std::stod(kv.at("update_rate")), 1.0, 1e-12);
}

}  // namespace
}  // namespace vgyro
