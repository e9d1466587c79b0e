// `--target-tau` of `vgyro fuse` and `vgyro compare` (the olc-tau fuser, docs/fusion.md): the fused rows
// are the library's target-tau weights applied to the record; olc-tau without --target-tau (or
// --target-tau with another fuser) is a usage error, exit 2.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "vgyro/core/record_io.h"
#include "vgyro/filters/target_tau_weights.h"
#include "vgyro/models/model_io.h"

namespace {

namespace fs = std::filesystem;

int RunVgyro(const std::string& args) {
  const std::string cmd = std::string(VGYRO_EXE) + " " + args + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

class TargetTauCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(VGYRO_TEST_TMP) / ("vgyro_target_tau_cli_" +
                                       std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    fs::create_directories(dir_);
    model_ = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
    rec_ = (dir_ / "rec.csv").string();
    ASSERT_EQ(RunVgyro("simulate --model " + model_ + " --samples 3000 --seed 5 -q -o " + rec_), 0);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
  std::string model_, rec_;
};

TEST_F(TargetTauCli, FuseAppliesTheTargetTauWeights) {
  const std::string out = (dir_ / "f.csv").string();
  ASSERT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser olc-tau --target-tau 300 -q -o " + out), 0);
  auto model = vgyro::LoadModel(model_);
  ASSERT_TRUE(model.ok());
  auto w = vgyro::TargetTauWeights(*model, 300.0);
  ASSERT_TRUE(w.ok());
  vgyro::ReadOptions ro;
  auto rec = vgyro::ReadRecord(rec_, ro);
  ASSERT_TRUE(rec.ok()) << rec.status().ToString();
  std::ifstream f(out);
  std::string line;
  std::getline(f, line);
  Eigen::Index k = 0;
  while (std::getline(f, line)) {
    std::stringstream ss(line);
    double t, rate;
    char c;
    ss >> t >> c >> rate;
    const double expect = w->weights.dot(rec->samples.col(k));
    ASSERT_NEAR(rate, expect, 1e-13 * (std::abs(expect) + 1e-6)) << "row " << k;
    ++k;
  }
  EXPECT_EQ(k, rec->num_epochs());
}

TEST_F(TargetTauCli, UsageErrors) {
  const std::string out = (dir_ / "f.csv").string();
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser olc-tau -q -o " + out), 2);
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser olc --target-tau 10 -q -o " + out), 2);
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser olc-tau --target-tau -1 -q -o " + out), 2);
  EXPECT_EQ(RunVgyro("compare " + rec_ + " --model " + model_ + " --fusers olc,olc-tau -q"), 2);
  // Below the sample period (1 s): bad input for the weights, exit 3, no output.
  EXPECT_EQ(RunVgyro("fuse " + rec_ + " --model " + model_ + " --fuser olc-tau --target-tau 0.5 -q -o " + out), 3);
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(TargetTauCli, CompareAddsOlcTauWithTargetTau) {
  const std::string js = (dir_ / "c.json").string();
  ASSERT_EQ(RunVgyro("compare " + rec_ + " --model " + model_ + " --target-tau 300 --fusers average,olc,olc-tau -q " +
                     "--json " + js),
            0);
  std::ifstream f(js);
  const nlohmann::json j = nlohmann::json::parse(f);
  bool found = false;
  for (const auto& fu : j["fusers"]) {
    if (fu["name"] == "olc-tau") {
      found = true;
      EXPECT_EQ(fu["weights"].size(), 6u);
    }
  }
  EXPECT_TRUE(found);
  // Without --fusers, --target-tau adds olc-tau to the default set.
  ASSERT_EQ(RunVgyro("compare " + rec_ + " --model " + model_ + " --target-tau 300 -q --json " + js), 0);
  std::ifstream f2(js);
  const nlohmann::json j2 = nlohmann::json::parse(f2);
  found = false;
  for (const auto& fu : j2["fusers"]) found = found || fu["name"] == "olc-tau";
  EXPECT_TRUE(found);
}

}  // namespace
