// tools/cli_messages.h: the library names API fields in its messages, the command line the flags.
// The end-to-end messages are checked in bad_input_test.cc (e.g. "--sample-rate 50" for a rate that
// disagrees with the time column) and below on a headerless CSV.
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "cli_messages.h"
#include "tool_test_util.h"
#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

TEST(CliMessages, FieldsBecomeFlags) {
  EXPECT_EQ(tools::CliMessage("r.csv: no header, so the sample rate must be given (ReadOptions::sample_rate_hz)"),
            "r.csv: no header, so the sample rate must be given (--sample-rate)");
  EXPECT_EQ(tools::CliMessage("r.csv: ReadOptions::sample_rate_hz = 50 Hz (T = 0.02 s) disagrees"),
            "r.csv: --sample-rate 50 Hz (T = 0.02 s) disagrees");
  EXPECT_EQ(tools::CliMessage("ReadOptions::columns: 'a' given twice; ReadOptions::columns: again"),
            "--columns: 'a' given twice; --columns: again");
  EXPECT_EQ(tools::CliMessage("x; ReadOptions::allow_missing reads NaN cells"), "x; `vgyro fuse --allow-missing` reads NaN cells");
  EXPECT_EQ(tools::CliMessage("no field here: max_record_bytes >= 1"), "no field here: max_record_bytes >= 1");
}

// The library message names the field; `vgyro allan` on the same file prints the flag (exit 3).
TEST(CliMessages, TheCommandLineShowsTheFlag) {
  const std::string dir = testing::TempDir("cli_messages");
  const std::string path = dir + "/noheader.csv";
  {
    std::ofstream f(path);
    for (int i = 0; i < 10; ++i) f << 0.001 * i << "," << -0.002 * i << "\n";
  }
  auto rec = ReadRecord(path, {});
  ASSERT_FALSE(rec.ok());
  EXPECT_NE(rec.status().message().find("(ReadOptions::sample_rate_hz)"), std::string::npos) << rec.status().message();
  const testing::RunResult r = testing::RunVgyro("allan " + path + " -q -o " + dir + "/a.csv", dir);
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("(--sample-rate)"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("ReadOptions::"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vgyro
