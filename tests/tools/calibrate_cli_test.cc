// `vgyro calibrate` end to end: simulate -> calibrate -> model JSON with its fit block; exit codes.
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_util.h"
#include "vgyro/models/model_io.h"

namespace {

namespace fs = std::filesystem;

int RunVgyro(const std::string& args) {
  const std::string cmd = std::string(VGYRO_EXE) + " " + args + " 2>/dev/null";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string Slurp(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

class CalibrateCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(VGYRO_TEST_TMP) /
           ("vgyro_calibrate_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(CalibrateCli, JointFitWritesModelWithFitBlock) {
  const std::string model = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
  ASSERT_TRUE(fs::exists(model)) << model;
  const fs::path rec = dir_ / "rec.bin";
  ASSERT_EQ(RunVgyro("simulate --model " + model + " --samples 262144 --seed 7 -q -o " + rec.string()), 0);
  const fs::path out = dir_ / "fit.json";
  ASSERT_EQ(RunVgyro("calibrate " + rec.string() + " -o " + out.string() + " --report " + (dir_ / "rep").string() +
                " --kalibr " + (dir_ / "imu.yaml").string()),
            0);
  const nlohmann::json j = nlohmann::json::parse(Slurp(out));
  EXPECT_EQ(j.at("format"), "vgyro-model");
  ASSERT_TRUE(j.contains("fit"));
  EXPECT_EQ(j.at("fit").at("method"), "joint");
  EXPECT_EQ(j.at("fit").at("estimator"), "overlapping");
  EXPECT_GT(j.at("fit").at("iterations").get<int>(), 0);
  EXPECT_EQ(j.at("fit").at("termination"), "converged");
  EXPECT_TRUE(j.at("fit").at("stderr").contains("Q_rad2_per_s3[0][0]"));
  EXPECT_TRUE(fs::exists(dir_ / "rep" / "calibration.txt"));
  EXPECT_NE(Slurp(dir_ / "imu.yaml").find("gyroscope_random_walk"), std::string::npos);
  // The model reads back, PSD, with the true sample period and six gyros.
  auto m = vgyro::LoadModel(out.string());
  ASSERT_TRUE(m.ok()) << m.status().message();
  EXPECT_EQ(m->num_gyros(), 6);
  EXPECT_TRUE(m->is_psd());
  EXPECT_EQ(m->fit_info().method, "joint");
}

// --extra-terms writes the selection evidence; --terms asks for named terms: one the data do not support
// is exit 4 (no model written), accepted with --allow-unidentified as a note; an unknown name is exit 2.
TEST_F(CalibrateCli, ExtraTermsSelectionAndRequiredTerms) {
  const std::string model = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
  const fs::path rec = dir_ / "rec.bin";
  ASSERT_EQ(RunVgyro("simulate --model " + model + " --samples 262144 --seed 7 -q -o " + rec.string()), 0);
  const fs::path out = dir_ / "fit.json";
  ASSERT_EQ(RunVgyro("calibrate " + rec.string() + " --extra-terms -q -o " + out.string() + " --report " +
                     (dir_ / "rep").string()),
            0);
  const nlohmann::json j = nlohmann::json::parse(Slurp(out));
  ASSERT_TRUE(j.at("fit").contains("term_selection"));
  ASSERT_EQ(j.at("fit").at("term_selection").size(), 4u);
  for (const auto& t : j.at("fit").at("term_selection")) {
    EXPECT_TRUE(t.contains("term") && t.contains("selected") && t.contains("p_value")) << t.dump();
  }
  EXPECT_NE(Slurp(dir_ / "rep" / "report.md").find("### Extra noise terms"), std::string::npos);
  // A white + random-walk record has no rate ramp (the selection's false alarm is 1 %; seed fixed).
  const fs::path out2 = dir_ / "ramp.json";
  EXPECT_EQ(RunVgyro("calibrate " + rec.string() + " --terms rate_ramp -q -o " + out2.string()), 4);
  EXPECT_FALSE(fs::exists(out2));
  EXPECT_EQ(RunVgyro("calibrate " + rec.string() + " --terms rate_ramp --allow-unidentified -q -o " + out2.string()), 0);
  const nlohmann::json j2 = nlohmann::json::parse(Slurp(out2));
  bool noted = false;
  for (const auto& n : j2.at("fit").at("notes")) {
    noted = noted || n.get<std::string>().find("rate_ramp was asked for") != std::string::npos;
  }
  EXPECT_TRUE(noted);
  EXPECT_EQ(RunVgyro("calibrate " + rec.string() + " --terms flicker -q -o " + out2.string()), 2);
  EXPECT_EQ(RunVgyro("calibrate " + rec.string() + " --method paper --extra-terms -q -o " + out2.string()), 2);
}

TEST_F(CalibrateCli, PaperModeAndExitCodes) {
  const std::string model = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
  const fs::path rec = dir_ / "rec.csv";
  ASSERT_EQ(RunVgyro("simulate --model " + model + " --samples 65536 --seed 3 -q -o " + rec.string()), 0);
  const fs::path out = dir_ / "paper.json";
  ASSERT_EQ(RunVgyro("calibrate " + rec.string() + " --method paper -q -o " + out.string()), 0);
  const nlohmann::json j = nlohmann::json::parse(Slurp(out));
  EXPECT_EQ(j.at("fit").at("method"), "paper");
  EXPECT_EQ(j.at("fit").at("estimator"), "nonoverlapping");
  // Usage error: unknown method.
  EXPECT_EQ(RunVgyro("calibrate " + rec.string() + " --method magic -o " + out.string()), 2);
  // Bad input: a non-numeric cell names the line.
  {
    std::ofstream f(dir_ / "bad.csv");
    f << "t_s,a,b\n0,1,2\n1,x,3\n";
  }
  EXPECT_EQ(RunVgyro("calibrate " + (dir_ / "bad.csv").string() + " -o " + out.string()), 3);
  // Too short to identify rate random walk: exit 4 (white noise only, 4096 samples).
  {
    std::ofstream f(dir_ / "white.json");
    f << R"({"format": "vgyro-model", "version": 1, "sample_period_s": 1.0, "gyros": ["a", "b"],
             "R_rad2_per_s": [[1e-4, 0], [0, 2e-4]], "Q_rad2_per_s3": [[0, 0], [0, 0]]})";
  }
  const fs::path white = dir_ / "white.csv";
  ASSERT_EQ(RunVgyro("simulate --model " + (dir_ / "white.json").string() + " --samples 4096 -q -o " + white.string()), 0);
  EXPECT_EQ(RunVgyro("calibrate " + white.string() + " -o " + out.string()), 4);
}

}  // namespace
