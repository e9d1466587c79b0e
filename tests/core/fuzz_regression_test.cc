// Regression tests for inputs found by the record fuzz targets (tests/fuzz/fuzz_*_reader.cc). The CSV
// header-name case (2026-12-16) is RecordIoErrors.HeaderNameWithAQuoteOrControlCharacter in record_io_test.cc.
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "vgyro_fuzzreg_" + std::to_string(::getpid()) + "_" + name;
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary);
  f << bytes;
}

// Found 2026-12-14 by fuzz_model_json, the same parser path in the binary sidecar: a number too large
// for a double made nlohmann::json throw out_of_range through RecordReader::Open (only parse_error was
// caught) and the process aborted. Now it is a kInvalidArgument naming the sidecar.
TEST(RecordFuzzRegression, SidecarNumberOverflowIsAnErrorNotAnException) {
  const std::string bin = TempPath("overflow.bin");
  WriteBytes(bin, std::string(16, '\0'));
  WriteBytes(SidecarPath(bin), R"({"sample_period_s": 1e99999, "gyros": ["a", "b"]})");
  ReadOptions options;
  options.format = RecordFormat::kBinary;
  auto rec = ReadRecord(bin, options);
  ASSERT_FALSE(rec.ok());
  EXPECT_EQ(rec.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(rec.status().message().find(SidecarPath(bin)), std::string::npos) << rec.status().ToString();
  std::remove(bin.c_str());
  std::remove(SidecarPath(bin).c_str());
}

}  // namespace
}  // namespace vgyro
