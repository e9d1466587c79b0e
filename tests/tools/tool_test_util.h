// Helpers of the tools tests: run the built `vgyro` executable (VGYRO_EXE) and read its files.
#ifndef VGYRO_TESTS_TOOLS_TOOL_TEST_UTIL_H_
#define VGYRO_TESTS_TOOLS_TOOL_TEST_UTIL_H_

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

namespace vgyro::testing {

struct RunResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

// A fresh directory under the system temp dir, unique per test.
inline std::string TempDir(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::filesystem::path p = std::filesystem::path(VGYRO_TEST_TMP) /
                                  ("vgyro_tools_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

// Runs `vgyro ARGS` through the shell (ARGS may contain redirections and pipes), capturing stdout and stderr.
inline RunResult RunVgyro(const std::string& args, const std::string& dir) {
  const std::string out = dir + "/stdout.txt", err = dir + "/stderr.txt";
  const std::string cmd = std::string(VGYRO_EXE) + " " + args + " >" + out + " 2>" + err;
  const int status = std::system(cmd.c_str());
  RunResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = ReadFile(out);
  r.err = ReadFile(err);
  return r;
}

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_TOOLS_TOOL_TEST_UTIL_H_
