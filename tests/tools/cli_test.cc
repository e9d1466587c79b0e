// The command line contract of INTERFACES.md: --help for every subcommand, exit 2 for usage errors,
// exit 3 for bad input data, exit 4 when the data cannot support the result.
#include <string>

#include <gtest/gtest.h>

#include "tool_test_util.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

using testing::RunVgyro;
using testing::TempDir;

TEST(Cli, HelpForEverySubcommand) {
  const std::string dir = TempDir("help");
  for (const char* sub : {"demo", "compare", "simulate", "allan", "calibrate"}) {
    const auto r = RunVgyro(std::string(sub) + " --help", dir);
    EXPECT_EQ(r.exit_code, 0) << sub;
    EXPECT_NE(r.out.find("Usage"), std::string::npos) << sub << ": " << r.out;
  }
  const auto r = RunVgyro("--help", dir);
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.out.find("demo"), std::string::npos);
  EXPECT_NE(r.out.find("compare"), std::string::npos);
}

TEST(Cli, UsageErrorsExit2) {
  const std::string dir = TempDir("usage");
  for (const char* args : {"", "nosuchcommand", "demo --samples abc", "demo --samples 10", "demo --bogus",
                           "compare", "compare x.csv", "compare x.csv --model m.json --fusers olc,bogus",
                           "compare x.csv --model m.json --rate-unit furlong/s",
                           "compare x.csv --model m.json --sample-rate -5"}) {
    const auto r = RunVgyro(args, dir);
    EXPECT_EQ(r.exit_code, 2) << "vgyro " << args << "\n" << r.err;
  }
}

TEST(Cli, BadInputExit3) {
  const std::string dir = TempDir("badinput");
  ASSERT_TRUE(SaveModel(ReferenceSixGyroModel(), dir + "/m.json").ok());
  // Missing record file.
  auto r = RunVgyro("compare " + dir + "/missing.csv --model " + dir + "/m.json -q", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("missing.csv"), std::string::npos) << r.err;
  // A non-numeric cell: the message names the file and line.
  {
    std::ofstream f(dir + "/bad.csv");
    f << "t_s,g0,g1,g2,g3,g4,g5\n0,0,0,0,0,0,0\n1,0,0,x,0,0,0\n";
  }
  r = RunVgyro("compare " + dir + "/bad.csv --model " + dir + "/m.json -q", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("bad.csv:3"), std::string::npos) << r.err;
  // A model file that is not JSON.
  {
    std::ofstream f(dir + "/notjson.json");
    f << "{ nope";
  }
  r = RunVgyro("compare " + dir + "/bad.csv --model " + dir + "/notjson.json -q", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
}

TEST(Cli, TooShortRecordExit4) {
  const std::string dir = TempDir("short");
  ASSERT_TRUE(SaveModel(ReferenceSixGyroModel(), dir + "/m.json").ok());
  // 3 epochs cannot give a single Allan scale (needs N >= 2m + 1 for m = 1 overlapping... and a fit).
  {
    std::ofstream f(dir + "/short.csv");
    f << "t_s,g0,g1,g2,g3,g4,g5\n0,0,0,0,0,0,0\n1,1e-4,0,0,0,0,0\n2,0,0,1e-4,0,0,0\n";
  }
  const auto r = RunVgyro("compare " + dir + "/short.csv --model " + dir + "/m.json -q", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
}

}  // namespace
}  // namespace vgyro
