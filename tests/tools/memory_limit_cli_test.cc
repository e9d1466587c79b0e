// --max-memory of `vgyro allan` and `vgyro calibrate` (docs/bad_input.md, "Exceptions and allocations sized by
// the input"): a record, or a record plus the calibration's workspace, beyond the limit is refused with exit 4
// before the allocation, saying how much it needs and naming the option; no output is written.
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

TEST_F(MemoryLimitCli, CalibrateSaysWhatItNeedsBeforeTheWorkspace) {
  const fs::path out = dir_ / "m.json";
  // The record fits in 8 MiB, the record and the Allan workspace (2 x 4.58 MiB) do not.
  const RunResult r = RunVgyro("calibrate -q " + rec_.string() + " --max-memory 8 -o " + out.string(), dir_.string());
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("calibrating this record needs about 9 MiB (the record, 4 MiB, and one more array"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("more than the limit of 8 MiB (--max-memory MIB raises it)"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
