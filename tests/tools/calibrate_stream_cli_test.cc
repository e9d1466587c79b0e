// `vgyro calibrate --method whittle --streaming` (tools/calibrate_stream.h): the record streamed from its file, its
// samples held in single precision, gives the whole-record model up to rounding (the spectra are single precision
// either way; the estimates move by ~1e-8 relative, and the bound 1e-6 of each matrix's largest entry is two orders
// above that and far below any standard error); a record that needs the whole-record path (a time gap, motion,
// gzip) is read whole, with its model or error byte for byte that of --streaming off; --max-memory counts the
// streamed samples. Each test fails on a stream that drops or shifts samples, and on a fallback that is not taken.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tool_test_util.h"

namespace {

namespace fs = std::filesystem;

using vgyro::testing::ReadFile;
using vgyro::testing::RunResult;
using vgyro::testing::RunVgyro;
using vgyro::testing::TempDir;

class CalibrateStreamCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir("s");
    model_ = (fs::path(VGYRO_SOURCE_DIR) / "docs/examples/six_gyro_model.json").string();
  }
  // A simulated record of the 6-gyro model (T = 1 s), `n` epochs, at dir_/name.
  std::string Simulate(const std::string& name, int n) {
    const std::string p = dir_ + "/" + name;
    const RunResult sim =
        RunVgyro("simulate --model " + model_ + " --samples " + std::to_string(n) + " --seed 5 -q -o " + p, dir_);
    EXPECT_EQ(sim.exit_code, 0) << sim.err;
    return p;
  }
  RunResult Calibrate(const std::string& in, const std::string& mode, const std::string& out,
                      const std::string& extra = "") {
    return RunVgyro("calibrate " + in + " --method whittle --streaming " + mode + " " + extra + " -o " + out, dir_);
  }
  std::string dir_, model_;
};

// Every entry of matrix `key` in a and b within 1e-6 of the largest |entry| of a's.
void ExpectMatricesClose(const nlohmann::json& a, const nlohmann::json& b, const std::string& key) {
  double scale = 0.0;
  for (const auto& row : a.at(key)) {
    for (const auto& v : row) scale = std::max(scale, std::abs(v.get<double>()));
  }
  ASSERT_GT(scale, 0.0);
  for (size_t i = 0; i < a.at(key).size(); ++i) {
    for (size_t j = 0; j < a.at(key)[i].size(); ++j) {
      EXPECT_NEAR(a.at(key)[i][j].get<double>(), b.at(key)[i][j].get<double>(), 1e-6 * scale) << key << " " << i << "," << j;
    }
  }
}

void ExpectSameModelToRounding(const std::string& a_path, const std::string& b_path) {
  const nlohmann::json a = nlohmann::json::parse(ReadFile(a_path)), b = nlohmann::json::parse(ReadFile(b_path));
  ExpectMatricesClose(a, b, "R_rad2_per_s");
  ExpectMatricesClose(a, b, "Q_rad2_per_s3");
  EXPECT_EQ(a.at("fit").at("adequacy").at("verdict"), b.at("fit").at("adequacy").at("verdict"));
  EXPECT_EQ(a.at("fit").at("q_structure"), b.at("fit").at("q_structure"));
}

TEST_F(CalibrateStreamCli, BinaryAndCsvStreamedGiveTheWholeRecordsModel) {
  for (const std::string name : {"rec.bin", "rec.csv"}) {
    const std::string rec = Simulate(name, 1 << 17);
    const RunResult on = Calibrate(rec, "on", dir_ + "/on.json");
    ASSERT_EQ(on.exit_code, 0) << on.err;
    EXPECT_NE(on.err.find(": streamed (131072 epochs; the samples held in single precision"), std::string::npos)
        << on.err;
    const RunResult off = Calibrate(rec, "off", dir_ + "/off.json");
    ASSERT_EQ(off.exit_code, 0) << off.err;
    EXPECT_EQ(off.err.find("streamed"), std::string::npos) << off.err;
    ExpectSameModelToRounding(dir_ + "/off.json", dir_ + "/on.json");
    // auto: streamed from 16 MiB on (the CSV, 17 MB), else read whole (the binary file, 6 MiB: the same model
    // file as off).
    const RunResult aut = Calibrate(rec, "auto", dir_ + "/auto.json");
    ASSERT_EQ(aut.exit_code, 0) << aut.err;
    const bool large = fs::file_size(rec) >= (std::uintmax_t{16} << 20);
    EXPECT_EQ(large, name == "rec.csv") << fs::file_size(rec);
    EXPECT_EQ(aut.err.find(": streamed (") != std::string::npos, large) << aut.err;
    if (!large) EXPECT_EQ(ReadFile(dir_ + "/auto.json"), ReadFile(dir_ + "/off.json")) << name;
  }
}

// Lines of a CSV record (header first).
std::vector<std::string> Lines(const std::string& path) {
  std::istringstream in(ReadFile(path));
  std::vector<std::string> v;
  for (std::string l; std::getline(in, l);) v.push_back(l);
  return v;
}

void WriteLines(const std::string& path, const std::vector<std::string>& lines) {
  std::ofstream out(path);
  for (const auto& l : lines) out << l << "\n";
}

// A gap splits the record into segments: the streamed attempt gives up, and the whole-record path calibrates the
// segments (the whittle likelihood summed over them), the same model file as --streaming off.
TEST_F(CalibrateStreamCli, AGapIsReadWholeAndCalibratedInSegments) {
  std::vector<std::string> lines = Lines(Simulate("rec.csv", 1 << 17));
  lines.erase(lines.begin() + 70001, lines.begin() + 70101);  // 100 epochs missing: a gap of 101 s
  const std::string gap = dir_ + "/gap.csv";
  WriteLines(gap, lines);
  const RunResult on = Calibrate(gap, "on", dir_ + "/on.json");
  const RunResult off = Calibrate(gap, "off", dir_ + "/off.json");
  ASSERT_EQ(off.exit_code, 0) << off.err;
  ASSERT_EQ(on.exit_code, 0) << on.err;
  EXPECT_NE(on.err.find("read whole: a time gap at epoch 70000 splits the record into segments"), std::string::npos)
      << on.err;
  EXPECT_NE(on.err.find("segments: 2 segments"), std::string::npos) << on.err;
  EXPECT_NE(on.err.find("whittle likelihood summed over 2 segments"), std::string::npos) << on.err;
  EXPECT_EQ(on.err.substr(on.err.find("read whole") + 1).find(": streamed ("), std::string::npos);
  EXPECT_EQ(ReadFile(dir_ + "/on.json"), ReadFile(dir_ + "/off.json"));
}

TEST_F(CalibrateStreamCli, MotionIsReadWholeAndRefusedAsTheWholeRecordPathDoes) {
  std::vector<std::string> lines = Lines(Simulate("rec.csv", 1 << 17));
  // 200 s of oscillation, 0.5 rad/s amplitude, on every gyro (the noise sd is ~1e-3 rad/s).
  for (size_t k = 50001; k < 50201; ++k) {
    std::istringstream in(lines[k]);
    std::string t, v, row;
    std::getline(in, t, ',');
    row = t;
    while (std::getline(in, v, ',')) row += "," + std::to_string(std::stod(v) + 0.5 * std::sin(0.7 * static_cast<double>(k)));
    lines[k] = row;
  }
  const std::string moved = dir_ + "/moved.csv";
  WriteLines(moved, lines);
  const RunResult on = Calibrate(moved, "on", dir_ + "/on.json");
  const RunResult off = Calibrate(moved, "off", dir_ + "/off.json");
  EXPECT_EQ(off.exit_code, 4) << off.err;
  EXPECT_EQ(on.exit_code, 4) << on.err;
  EXPECT_NE(on.err.find("read whole: a window's variance is near or above 100 times the noise floor"), std::string::npos)
      << on.err;
  EXPECT_NE(off.err.find("not static"), std::string::npos) << off.err;
  EXPECT_NE(on.err.find("not static"), std::string::npos) << on.err;
  EXPECT_FALSE(fs::exists(dir_ + "/on.json"));
}

TEST_F(CalibrateStreamCli, CompressedInputIsReadWhole) {
  const std::string rec = Simulate("rec.csv.gz", 1 << 16);
  const RunResult on = Calibrate(rec, "on", dir_ + "/on.json");
  ASSERT_EQ(on.exit_code, 0) << on.err;
  EXPECT_NE(on.err.find("read whole: a compressed file does not say how many epochs it holds"), std::string::npos)
      << on.err;
}

TEST_F(CalibrateStreamCli, TheMemoryLimitCountsTheStreamedSamples) {
  // 2^18 epochs x 6 gyros: 12 MiB in doubles, 6 MiB streamed in single precision.
  const std::string rec = Simulate("rec.bin", 1 << 18);
  const RunResult whole = Calibrate(rec, "off", dir_ + "/off.json", "--max-memory 10");
  EXPECT_EQ(whole.exit_code, 4) << whole.err;
  const RunResult on = Calibrate(rec, "on", dir_ + "/on.json", "--max-memory 10");
  EXPECT_EQ(on.exit_code, 0) << on.err;
  const RunResult tight = Calibrate(rec, "on", dir_ + "/tight.json", "--max-memory 3");
  EXPECT_EQ(tight.exit_code, 4) << tight.err;
  EXPECT_NE(tight.err.find("(streamed) needs more than"), std::string::npos) << tight.err;
  EXPECT_NE(tight.err.find("--max-memory MIB raises it"), std::string::npos) << tight.err;
  EXPECT_FALSE(fs::exists(dir_ + "/tight.json"));
}

}  // namespace
