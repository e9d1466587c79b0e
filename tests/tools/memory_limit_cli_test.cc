// --max-memory of `vgyro allan` and `vgyro calibrate` (docs/bad_input.md, "Exceptions and allocations sized by
// the input"): a record, or a record plus the calibration's workspace, beyond the limit is refused with exit 4
// before the allocation, saying how much it needs and naming the option; no output is written.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

namespace {

namespace fs = std::filesystem;

struct CliRun {
  int rc = -1;
  std::string err;
};

CliRun RunVgyro(const std::string& args, const fs::path& err_file) {
  const std::string cmd = std::string(VGYRO_EXE) + " " + args + " >/dev/null 2>" + err_file.string();
  const int rc = std::system(cmd.c_str());
  CliRun r;
  r.rc = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  std::ifstream f(err_file);
  std::stringstream ss;
  ss << f.rdbuf();
  r.err = ss.str();
  return r;
}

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
    const CliRun sim =
        RunVgyro("simulate --model " + model + " --samples 100000 --seed 2 -q -o " + rec_.string(), dir_ / "sim.err");
    ASSERT_EQ(sim.rc, 0) << sim.err;
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_, rec_;
};

TEST_F(MemoryLimitCli, AllanRefusesARecordBeyondTheLimit) {
  const fs::path out = dir_ / "a.csv";
  const CliRun small = RunVgyro("allan -q " + rec_.string() + " --max-memory 1 -o " + out.string(), dir_ / "1.err");
  EXPECT_EQ(small.rc, 4) << small.err;
  EXPECT_NE(small.err.find("reading the whole record needs at least 100000 epochs x 48 bytes = 5 MiB of memory"), std::string::npos)
      << small.err;
  EXPECT_NE(small.err.find("more than the limit of 1 MiB (--max-memory MIB raises it)"), std::string::npos)
      << small.err;
  EXPECT_FALSE(fs::exists(out));
  const CliRun enough = RunVgyro("allan -q " + rec_.string() + " --max-memory 5 -o " + out.string(), dir_ / "5.err");
  EXPECT_EQ(enough.rc, 0) << enough.err;  // in place: the record (4.58 MiB) is all it needs
  EXPECT_TRUE(fs::exists(out));
  EXPECT_EQ(RunVgyro("allan -q " + rec_.string() + " --max-memory 0 -o " + out.string(), dir_ / "0.err").rc, 2);
}

TEST_F(MemoryLimitCli, CalibrateSaysWhatItNeedsBeforeTheWorkspace) {
  const fs::path out = dir_ / "m.json";
  // The record fits in 8 MiB, the record and the Allan workspace (2 x 4.58 MiB) do not.
  const CliRun r = RunVgyro("calibrate -q " + rec_.string() + " --max-memory 8 -o " + out.string(), dir_ / "8.err");
  EXPECT_EQ(r.rc, 4) << r.err;
  EXPECT_NE(r.err.find("calibrating this record needs about 9 MiB (the record, 4 MiB, and one more array"),
            std::string::npos)
      << r.err;
  EXPECT_NE(r.err.find("more than the limit of 8 MiB (--max-memory MIB raises it)"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
