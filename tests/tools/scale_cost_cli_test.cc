// The `--taus all` cost warning (tools/scale_cost.h) in `vgyro calibrate` and `vgyro compare`: the same rule
// and wording as `vgyro allan`, printed before the work, even with -q. Each run here is made to stop right
// after the warning (a segment file outside the record, a rate unit that contradicts the model), so that the
// minutes the grid would cost are never spent: the warning must come before them.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "tool_test_util.h"

namespace {

namespace fs = std::filesystem;

using vgyro::testing::RunResult;
using vgyro::testing::RunVgyro;

class ScaleCostCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(VGYRO_TEST_TMP) /
           ("vgyro_scale_cost_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    model_ = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
    // N = 300 000: --taus all (overlapping) is sum_{m=1}^{149999} (N - 2m + 1) = 2.25e10 operations per gyro,
    // above the 2e10 threshold (kLongScaleGridWork); --taus octave is ~5e6, far below it.
    rec_ = dir_ / "rec.bin";
    const RunResult sim = RunVgyro("simulate --model " + model_ + " --samples 300000 --seed 3 -q -o " + rec_.string(), dir_.string());
    ASSERT_EQ(sim.exit_code, 0) << sim.err;
    std::ofstream(dir_ / "outside.csv") << "begin_s,end_s\n1e9,2e9\n";  // no epoch of the record
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_, rec_;
  std::string model_;
};

constexpr const char* kWording = "sample operations per gyro (each scale is a pass over the record)";

TEST_F(ScaleCostCli, CalibrateWarnsAboutTausAllBeforeTheWork) {
  const std::string seg = " --segments " + (dir_ / "outside.csv").string();
  const RunResult all = RunVgyro("calibrate -q " + rec_.string() + " --taus all" + seg + " -o " + (dir_ / "m.json").string(), dir_.string());
  EXPECT_EQ(all.exit_code, 4) << all.err;  // the segment file holds no epoch (exit 4), after the warning
  EXPECT_NE(all.err.find("vgyro calibrate: warning: " + rec_.string() + ": 149999 scales on 300000 samples"),
            std::string::npos)
      << all.err;
  EXPECT_NE(all.err.find(kWording), std::string::npos) << all.err;
  EXPECT_NE(all.err.find("--taus octave, decade or K/decade"), std::string::npos) << all.err;
  // The default grid is cheap: no warning, the same failure.
  const RunResult octave = RunVgyro("calibrate -q " + rec_.string() + seg + " -o " + (dir_ / "m.json").string(), dir_.string());
  EXPECT_EQ(octave.exit_code, 4) << octave.err;
  EXPECT_EQ(octave.err.find("sample operations"), std::string::npos) << octave.err;
  // The paper method's non-overlapping estimator costs N/m per scale: --taus all stays cheap.
  const RunResult paper = RunVgyro("calibrate -q --method paper " + rec_.string() + " --taus all" + seg + " -o " +
                                 (dir_ / "m.json").string(), dir_.string());
  EXPECT_EQ(paper.exit_code, 4) << paper.err;
  EXPECT_EQ(paper.err.find("sample operations"), std::string::npos) << paper.err;
  EXPECT_FALSE(fs::exists(dir_ / "m.json"));
}

TEST_F(ScaleCostCli, CompareWarnsAboutTausAllBeforeTheWork) {
  // deg/h read into a rad/s model: the noise-level check refuses the record right after the warning.
  const std::string args = "compare -q " + rec_.string() + " --model " + model_ + " --rate-unit deg/h";
  const RunResult all = RunVgyro(args + " --taus all", dir_.string());
  EXPECT_NE(all.exit_code, 0) << all.err;
  EXPECT_NE(all.err.find("vgyro compare: warning: " + rec_.string() + ": 149999 scales on 300000 samples"),
            std::string::npos)
      << all.err;
  EXPECT_NE(all.err.find(kWording), std::string::npos) << all.err;
  const RunResult octave = RunVgyro(args, dir_.string());
  EXPECT_EQ(octave.exit_code, all.exit_code) << octave.err;
  EXPECT_EQ(octave.err.find("sample operations"), std::string::npos) << octave.err;
}

}  // namespace
