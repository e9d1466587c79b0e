// --max-memory of `vgyro allan`, `vgyro calibrate` and `vgyro compare` (docs/bad_input.md, "Exceptions and
// allocations sized by the input"): a record, or a record plus the command's workspace, beyond the limit is
// refused with exit 4 before the allocation, saying how much it needs and naming the option; no output is written.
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

class MemoryLimitCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(VGYRO_TEST_TMP) /
           ("vgyro_memory_limit_cli_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    const std::string model = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
    // 100 000 epochs x 6 gyros x 8 bytes = 4.58 MiB of samples.
    rec_ = dir_ / "rec.bin";
    const RunResult sim =
        RunVgyro("simulate --model " + model + " --samples 100000 --seed 2 -q -o " + rec_.string(), dir_.string());
    ASSERT_EQ(sim.exit_code, 0) << sim.err;
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_, rec_;
};

TEST_F(MemoryLimitCli, AllanRefusesARecordBeyondTheLimit) {
  const fs::path out = dir_ / "a.csv";
  const RunResult small = RunVgyro("allan -q " + rec_.string() + " --max-memory 1 -o " + out.string(), dir_.string());
  EXPECT_EQ(small.exit_code, 4) << small.err;
  EXPECT_NE(small.err.find("reading the whole record needs at least 100000 epochs x 48 bytes = 5 MiB of memory"), std::string::npos)
      << small.err;
  EXPECT_NE(small.err.find("more than the limit of 1 MiB (--max-memory MIB raises it)"), std::string::npos)
      << small.err;
  EXPECT_FALSE(fs::exists(out));
  const RunResult enough = RunVgyro("allan -q " + rec_.string() + " --max-memory 5 -o " + out.string(), dir_.string());
  EXPECT_EQ(enough.exit_code, 0) << enough.err;  // in place: the record (4.58 MiB) is all it needs
  EXPECT_TRUE(fs::exists(out));
  EXPECT_EQ(RunVgyro("allan -q " + rec_.string() + " --max-memory 0 -o " + out.string(), dir_.string()).exit_code, 2);
}

// The record: 100 000 epochs x 6 gyros x 8 bytes = 4.58 MiB. The whole-record joint fit works in place
// (CalibrateRecordConsuming): its workspace is one gyro row, 0.76 MiB, larger than the static detector's, 12 501
// windows of 8 epochs (T = 1 s) x (1 + 2 x 6 + 8) bytes + 256 KiB of key counts + 2 bits an epoch = 0.52 MiB
// (0.98 MiB with 24-byte windows and their g x W variances before session 13, 1.17 MiB with 48-byte windows before
// issue 15 step 7); 5.34 MiB in all, so 5 MiB is refused and 6 MiB is enough. Before the reordering it needed
// 2 x 4.58 + 0.76 MiB and was refused at 8 MiB.
TEST_F(MemoryLimitCli, CalibrateSaysWhatItNeedsBeforeTheWorkspace) {
  const fs::path out = dir_ / "m.json";
  const RunResult r = RunVgyro("calibrate -q " + rec_.string() + " --max-memory 5 -o " + out.string(), dir_.string());
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("calibrating this record needs about 6 MiB (the record, 5 MiB, and the static detector's "
                       "workspace, 1 MiB)"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("more than the limit of 5 MiB (--max-memory MIB raises it)"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
  const RunResult ok =
      RunVgyro("calibrate -q --allow-unidentified " + rec_.string() + " --max-memory 6 -o " + out.string(),
               dir_.string());
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_TRUE(fs::exists(out));
}

// --segments pools per-segment cumulative sums: one more record-sized array (2 x 4.58 + 0.76 = 9.92 MiB).
TEST_F(MemoryLimitCli, SegmentedCalibrationCountsItsSecondArray) {
  const fs::path out = dir_ / "m.json";
  const RunResult r = RunVgyro(
      "calibrate -q " + rec_.string() + " --segments auto --max-memory 9 -o " + out.string(), dir_.string());
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("needs about 10 MiB (the record, 5 MiB, and one more array of its size for the Allan "
                       "statistics, 6 MiB)"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(out));
}

// --accel-columns and a --map with no more gyros than columns read work in the record's storage (PrepareRecord):
// the workspace is one gyro row (0.76 MiB) plus the two accelerometer rows (1.53 MiB), 6.87 MiB in all, so 6 MiB
// is refused and 7 MiB is enough (9.92 MiB with one more record-sized array before session 16).
TEST_F(MemoryLimitCli, AccelerometerColumnsCountTheirRowsNotACopy) {
  const fs::path out = dir_ / "m.json";
  const std::string base = "calibrate -q --allow-unidentified --allow-misfit " + rec_.string() +
                           " --map a=g1,b=-g0,c=g2,d=-g3 --accel-columns g4,g5 -o " + out.string();
  const RunResult r = RunVgyro(base + " --max-memory 6", dir_.string());
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("needs about 7 MiB (the record, 5 MiB, and the static detector's workspace, 3 MiB)"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(out));
  const RunResult ok = RunVgyro(base + " --max-memory 7", dir_.string());
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_TRUE(fs::exists(out));
}

// compare holds the record and one fused output (N + 1 doubles: 0.76 MiB; its Allan statistics and then the
// gyros' reuse their own storage): 5.34 MiB in all, so 5 MiB is refused and 6 MiB is enough.
TEST_F(MemoryLimitCli, CompareRefusesTheRecordOrItsWorkspaceBeyondTheLimit) {
  const fs::path model = dir_ / "m.json", json = dir_ / "c.json";
  ASSERT_EQ(RunVgyro("calibrate -q --allow-unidentified " + rec_.string() + " -o " + model.string(), dir_.string())
                .exit_code,
            0);
  const std::string base = "compare -q " + rec_.string() + " --model " + model.string() + " --allow-misfit --json " +
                           json.string() + " --fusers average,olc";
  const RunResult tiny = RunVgyro(base + " --max-memory 1", dir_.string());
  EXPECT_EQ(tiny.exit_code, 4) << tiny.err;
  EXPECT_NE(tiny.err.find("reading the whole record needs at least 100000 epochs x 48 bytes = 5 MiB of memory"),
            std::string::npos)
      << tiny.err;
  EXPECT_NE(tiny.err.find("(--max-memory MIB raises it)"), std::string::npos) << tiny.err;
  const RunResult r = RunVgyro(base + " --max-memory 5", dir_.string());
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("comparing the fusers on this record needs about 6 MiB (the record, 5 MiB, and one fused "
                       "output of 1 MiB), more than the limit of 5 MiB (--max-memory MIB raises it)"),
            std::string::npos)
      << r.err;
  EXPECT_FALSE(fs::exists(json));
  const RunResult ok = RunVgyro(base + " --max-memory 6", dir_.string());
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_TRUE(fs::exists(json));
  EXPECT_EQ(RunVgyro(base + " --max-memory 0", dir_.string()).exit_code, 2);
}

}  // namespace
