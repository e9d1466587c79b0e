// `vgyro calibrate` on records as they come (tools/segments.h): rotations between static poses (not static,
// exit 4; --segments auto finds the poses; --segments FILE), saturation, gaps, --map / --scale, and the real
// 8-IMU record's static segments against docs/examples/mimu4444_static.awk's (tests/data reference).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "test_util.h"
#include "tool_test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::RunVgyro;
using testing::TempDir;

std::vector<std::pair<double, double>> ReadIntervals(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::pair<double, double>> out;
  std::string line;
  while (std::getline(f, line)) {
    if (line.empty() || line[0] == '#' || line[0] == 'b') continue;
    const size_t c = line.find(',');
    out.emplace_back(std::stod(line.substr(0, c)), std::stod(line.substr(c + 1)));
  }
  return out;
}

// Epoch-count overlap of two interval lists on the grid k T.
struct Overlap {
  double inter = 0, a = 0, b = 0, uni = 0;
};
Overlap Compare(const std::vector<std::pair<double, double>>& a, const std::vector<std::pair<double, double>>& b,
                double T, std::int64_t n) {
  std::vector<int> in(static_cast<size_t>(n), 0);
  auto mark = [&](const std::vector<std::pair<double, double>>& v, int bit) {
    for (const auto& [s, e] : v) {
      for (std::int64_t k = static_cast<std::int64_t>(std::ceil(s / T - 1e-6)); k < n && k * T < e - 1e-9; ++k) {
        in[static_cast<size_t>(k)] |= bit;
      }
    }
  };
  mark(a, 1);
  mark(b, 2);
  Overlap o;
  for (int v : in) {
    o.a += (v & 1) ? 1 : 0;
    o.b += (v & 2) ? 1 : 0;
    o.inter += v == 3 ? 1 : 0;
    o.uni += v != 0 ? 1 : 0;
  }
  return o;
}

constexpr double kT = 0.01;

ArrayNoiseModel Model() {
  Eigen::MatrixXd rd(3, 3), qd(3, 3);
  rd << 1.0, 0.2, 0.0, 0.2, 2.0, 0.1, 0.0, 0.1, 1.5;
  qd = Eigen::Vector3d(1.0, 1.5, 2.0).asDiagonal();
  rd *= 1e-6;
  qd *= 3e-10;  // tau0 = sqrt(3 R_d/Q_d) = 100 samples = 1 s
  auto m = ArrayNoiseModel::Create(kT, rd * kT, qd / kT, {"a", "b", "c"});
  EXPECT_TRUE(m.ok());
  return *m;
}

// Six static poses of 30 s, each followed by a 3 s rotation (a common rate bump peaking at 2 rad/s), with
// a bias offset per pose. Writes CSV with a t_s column; returns the static intervals.
std::vector<std::pair<double, double>> WritePoses(const std::string& path, double gap_after_s = -1.0) {
  const ArrayNoiseModel model = Model();
  SimulatorOptions so;
  so.seed = 11;
  auto sim = ArraySimulator::Create(model, so);
  const std::int64_t pose = 3000, rot = 300;
  const int poses = 6;
  GyroRecord rec;
  rec.samples.resize(3, poses * (pose + rot));
  sim->Generate(rec.samples);
  rec.sample_period_s = kT;
  rec.gyro_names = model.gyro_names();
  rec.time_s.resize(rec.samples.cols());
  std::mt19937_64 rng(3);
  std::normal_distribution<double> nd(0.0, 0.02);
  std::vector<std::pair<double, double>> truth;
  for (int p = 0; p < poses; ++p) {
    const std::int64_t b = p * (pose + rot);
    for (int i = 0; i < 3; ++i) rec.samples.row(i).segment(b, pose + rot).array() += nd(rng);
    truth.emplace_back(b * kT, (b + pose) * kT);
    for (std::int64_t k = 0; k < rot; ++k) {
      const double w = 2.0 * std::sin(M_PI * static_cast<double>(k) / rot);
      rec.samples.col(b + pose + k).array() += w;
    }
  }
  for (Eigen::Index k = 0; k < rec.samples.cols(); ++k) rec.time_s(k) = k * kT;
  if (gap_after_s > 0) {
    for (Eigen::Index k = 0; k < rec.samples.cols(); ++k) {
      if (rec.time_s(k) >= gap_after_s) rec.time_s(k) += 5.0;
    }
  }
  EXPECT_TRUE(WriteRecord(rec, path, {}).ok());
  return truth;
}

nlohmann::json ReadJson(const std::string& p) { return nlohmann::json::parse(testing::ReadFile(p)); }

TEST(SegmentsCli, RotationsAreNotStaticAndAutoFindsThePoses) {
  const std::string dir = TempDir("poses");
  const std::string rec = dir + "/poses.csv";
  const auto truth = WritePoses(rec);
  // Without segments: a clear "not static" diagnosis with the intervals, exit 4, no model.
  auto r = RunVgyro("calibrate " + rec + " -o " + dir + "/m0.json", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("not static"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("30."), std::string::npos) << r.err;  // the first rotation, 30-33 s
  EXPECT_NE(r.err.find("--segments auto"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/m0.json"));

  r = RunVgyro("calibrate " + rec + " --segments auto --segments-out " + dir + "/segs.csv -o " + dir + "/m.json", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto found = ReadIntervals(dir + "/segs.csv");
  ASSERT_EQ(found.size(), truth.size()) << r.err;
  const Overlap o = Compare(found, truth, kT, 6 * 3300);
  // Every found epoch is static (inside a pose), and the guard (1 s) plus the window (0.5 s) next to each
  // rotation lose at most ~1.5 s of 30 s per pose: >= 90 % of the static epochs are kept.
  EXPECT_EQ(o.inter, o.a);
  EXPECT_GE(o.inter / o.b, 0.90);
  // The fitted ARW agrees with the truth within 4 of its standard errors... the model file has no SEs, so
  // compare with the relative SE of a white-noise variance from ~17000 samples pooled (~0.5 %): 3 %.
  const auto m = ReadJson(dir + "/m.json");
  const ArrayNoiseModel model = Model();
  for (int i = 0; i < 3; ++i) {
    const double arw = m["datasheet"]["arw_deg_per_sqrt_h"][i].get<double>();
    EXPECT_NEAR(arw / PsdToArwDegPerSqrtH(model.R_rad2_per_s()(i, i)), 1.0, 0.03) << i;
  }

  // Given segments (the truth): the same kind of result; a file interval covering a rotation is refused.
  {
    std::ofstream f(dir + "/given.csv");
    f << "begin_s,end_s\n";
    for (const auto& [b, e] : truth) f << b + 0.5 << "," << e - 0.5 << "\n";
  }
  r = RunVgyro("calibrate " + rec + " --segments " + dir + "/given.csv -q -o " + dir + "/m2.json", dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  {
    std::ofstream f(dir + "/bad.csv");
    f << "0,40\n";
  }
  r = RunVgyro("calibrate " + rec + " --segments " + dir + "/bad.csv -q -o " + dir + "/m3.json", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("not static"), std::string::npos) << r.err;
  {
    std::ofstream f(dir + "/malformed.csv");
    f << "0,40\nten,20\n";
  }
  r = RunVgyro("calibrate " + rec + " --segments " + dir + "/malformed.csv -q -o " + dir + "/m4.json", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("malformed.csv:2"), std::string::npos) << r.err;
}

TEST(SegmentsCli, SaturationAndGapsEndSegments) {
  const std::string dir = TempDir("sat");
  const std::string rec = dir + "/poses.csv";
  WritePoses(rec, 115.0);  // a 5 s timestamp gap at t = 115 s (inside pose 4, 99-129 s)
  // Full scale 1.5 rad/s: the rotation peaks (2 rad/s) saturate; they are counted and end segments.
  auto r = RunVgyro("calibrate " + rec + " --segments auto --full-scale 1.5 --segments-out " + dir +
                        "/segs.csv -o " + dir + "/m.json",
                    dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("at full scale (saturated)"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("1 timestamp gaps split the record"), std::string::npos) << r.err;
  const auto found = ReadIntervals(dir + "/segs.csv");
  ASSERT_EQ(found.size(), 7u) << r.err;  // pose 4 cut in two by the gap
  for (const auto& [b, e] : found) EXPECT_FALSE(b < 115.0 && e > 115.0) << b << " " << e;
  // On the record's own time axis (the CSV's column, held compactly by calibrate: the gap's 5 s included), not
  // k T: the last pose ends at 200 s, not 195 s (its segment ~1.3 s earlier: the guard and the window).
  EXPECT_GT(found.back().second, 197.0) << r.err;
  // Without --segments a clean static piece with a gap is split at it and pooled.
  r = RunVgyro("calibrate " + rec + " --full-scale 1.5 --segments auto --min-segment 2 -q -o " + dir + "/m2.json", dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST(SegmentsCli, MapAndScaleReadRawCountsOfFlippedBoards) {
  const std::string dir = TempDir("counts");
  const ArrayNoiseModel model = Model();
  SimulatorOptions so;
  so.seed = 5;
  auto sim = ArraySimulator::Create(model, so);
  GyroRecord rec;
  rec.samples.resize(3, 60000);
  sim->Generate(rec.samples);
  rec.sample_period_s = kT;
  rec.gyro_names = {"a", "b", "c"};
  ASSERT_TRUE(WriteRecord(rec, dir + "/rad.csv", {}).ok());
  // Raw counts of 1e-6 rad/s, gyro b mounted upside down, in columns named by chip.
  GyroRecord counts = rec;
  counts.gyro_names = {"chip_a", "chip_b", "chip_c"};
  counts.samples = (rec.samples / 1e-6).array().round();
  counts.samples.row(1) *= -1.0;
  ASSERT_TRUE(WriteRecord(counts, dir + "/counts.csv", {}).ok());
  auto r = RunVgyro("calibrate " + dir + "/rad.csv --full-r -q -o " + dir + "/ref.json", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunVgyro("calibrate " + dir + "/counts.csv --map a=chip_a,b=-chip_b,c=chip_c --scale 1e-6 --full-r -q -o " + dir +
                   "/m.json",
               dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto ref = ReadJson(dir + "/ref.json"), m = ReadJson(dir + "/m.json");
  EXPECT_EQ(m["gyros"], ref["gyros"]);
  // Quantization of 1e-6 rad/s against a white sd of 1e-3: the figures agree to 1e-4 relative; the sign flip
  // is undone (the a-b white-noise correlation keeps its sign).
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(m["datasheet"]["arw_deg_per_sqrt_h"][i].get<double>() /
                    ref["datasheet"]["arw_deg_per_sqrt_h"][i].get<double>(),
                1.0, 1e-4);
  }
  EXPECT_NEAR(m["R_rad2_per_s"][0][1].get<double>() / ref["R_rad2_per_s"][0][1].get<double>(), 1.0, 1e-3);
  r = RunVgyro("calibrate " + dir + "/counts.csv --map a=chip_a,b=-nosuch -q -o " + dir + "/x.json", dir);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("nosuch"), std::string::npos) << r.err;
}

TEST(SegmentsCli, RealRecordStaticSegmentsMatchTheAwkScript) {
  const std::string data = testing::SharedPath("data/mimu4444_exp1/exp_1_counts.csv.gz");
  ASSERT_TRUE(std::filesystem::exists(data)) << data << " is missing from tests/data";
  const std::string dir = TempDir("mimu");
  std::string map;
  for (int k = 1; k <= 8; ++k) {
    map += (k > 1 ? "," : "") + std::string("imu") + std::to_string(k) + "_z=" + (k % 2 == 0 ? "-" : "") + "imu" +
           std::to_string(k) + "_gyro_z";
  }
  auto r = RunVgyro("calibrate " + data + " --sample-rate 62.5 --map " + map +
                        " --scale 0.06097560975609756 --rate-unit deg/s --full-scale 1997.98 --segments auto"
                        " --segments-out " + dir + "/segs.csv --full-r --allow-unidentified -q -o " + dir + "/z.json",
                    dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto found = ReadIntervals(dir + "/segs.csv");
  const auto awk = ReadIntervals(std::string(VGYRO_SOURCE_DIR) + "/tests/data/mimu4444_exp1_awk_segments.csv");
  ASSERT_EQ(awk.size(), 20u);
  EXPECT_EQ(found.size(), awk.size());
  const Overlap o = Compare(found, awk, 0.016, 37439);
  // Measured: all 26993 detected epochs inside the script's 27464 (IoU 0.983).
  EXPECT_GE(o.inter / o.uni, 0.95) << o.inter << " of " << o.uni;
  EXPECT_GE(o.inter / o.a, 0.99);
  // The scale screen runs on the pooled statistics (docs/segments.md): the 17.5 Hz line and the other lines
  // bias 7 of the 9 octave scales, so the scales are re-chosen at 10 per decade and tau = 0.016 .. 2.53 s
  // (20 of 27) are left out. The fit is then adequate and the ARW is near each gyro's broadband level
  // (docs/segments.md has the table); measured 0.644 ... 0.760 deg/sqrt(h), checked within 3 %. (Before the
  // screen ran on segments: 0.91, 2.05, 1.40, 0.82, 0.84, 0.72, 1.16, 0.83, the shortest scales' level.)
  const auto m = ReadJson(dir + "/z.json");
  const double want[8] = {0.644, 0.888, 0.764, 0.789, 0.719, 0.765, 0.717, 0.760};
  for (int i = 0; i < 8; ++i) EXPECT_NEAR(m["datasheet"]["arw_deg_per_sqrt_h"][i].get<double>(), want[i], 0.03 * want[i]);
  EXPECT_EQ(m["fit"]["adequacy"]["verdict"].get<std::string>(), "adequate");
  const auto& ex = m["fit"]["adequacy"]["excluded_scales"];
  ASSERT_EQ(ex.size(), 20u);
  EXPECT_NEAR(ex[0]["tau_s"].get<double>(), 0.016, 1e-9);
  EXPECT_NEAR(ex[19]["tau_s"].get<double>(), 2.528, 1e-9);
  EXPECT_NE(ex[0]["reason"].get<std::string>().find("17.52 Hz"), std::string::npos);
  // The script's segments given as a file give the same picture.
  r = RunVgyro("calibrate " + data + " --sample-rate 62.5 --map " + map +
                   " --scale 0.06097560975609756 --rate-unit deg/s --segments " + VGYRO_SOURCE_DIR +
                   "/tests/data/mimu4444_exp1_awk_segments.csv --full-r --allow-unidentified -q -o " + dir + "/z2.json",
               dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  // Without segments: the rotations are diagnosed, exit 4.
  r = RunVgyro("calibrate " + data + " --sample-rate 62.5 --map " + map +
                   " --scale 0.06097560975609756 --rate-unit deg/s -q -o " + dir + "/z3.json",
               dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("not static"), std::string::npos) << r.err;
}

// The board-x array of the same record (docs/segments.md, "Board x and y"): every x gyro carries many spectral
// lines (0.6-31 Hz, up to ~500x the broadband level) and coloured noise, so the screen finds every scale biased
// and keeps them all. The tool must say so rather than present the shortest scales' level as the ARW: a
// warning on stderr even with -q, the misfit verdict with inflated standard errors, a note for every gyro whose
// RRW is reported as not identified (also those only the inflation made so), and no colour note claiming a
// bias of 0 where it cannot be estimated.
TEST(SegmentsCli, RealRecordBoardXSaysItsScalesAreBiased) {
  const std::string data = testing::SharedPath("data/mimu4444_exp1/exp_1_counts.csv.gz");
  ASSERT_TRUE(std::filesystem::exists(data)) << data << " is missing from tests/data";
  const std::string dir = TempDir("mimux");
  // Board x = chip x on IMUs 1, 3, 5, 7; -chip y on the upside-down IMUs 2, 4, 6, 8.
  std::string map;
  for (int k = 1; k <= 8; ++k) {
    map += (k > 1 ? "," : "") + std::string("imu") + std::to_string(k) + "_x=" + (k % 2 == 0 ? "-" : "") + "imu" +
           std::to_string(k) + (k % 2 == 0 ? "_gyro_y" : "_gyro_x");
  }
  auto r = RunVgyro("calibrate " + data + " --sample-rate 62.5 --map " + map +
                        " --scale 0.06097560975609756 --rate-unit deg/s --full-scale 1997.98 --segments auto"
                        " --full-r --allow-unidentified -q -o " + dir + "/x.json",
                    dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("warning: the scale screen found"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("kept them all"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("warning: model adequacy: misfit"), std::string::npos) << r.err;
  const auto m = ReadJson(dir + "/x.json");
  EXPECT_EQ(m["fit"]["adequacy"]["verdict"].get<std::string>(), "misfit");
  EXPECT_GT(m["fit"]["adequacy"]["se_inflation"].get<double>(), 1.0);
  // Machine-readable too: how many of the fitted scales the screen found biased.
  EXPECT_GT(m["fit"]["adequacy"]["biased_scales_kept"].get<int>(), 0);
  std::string notes;
  for (const auto& n : m["fit"]["notes"]) notes += n.get<std::string>() + "\n";
  EXPECT_EQ(notes.find("relative AV bias 0)"), std::string::npos);
  const auto& id = m["fit"]["identified"];
  ASSERT_EQ(id.size(), 8u);
  // Each x gyro has lines of its own, so each estimated ARW is flagged as carrying the bias, in the file and
  // in the summary beside the number.
  for (const auto& gi : id) {
    if (!gi["arw"].get<bool>()) continue;
    EXPECT_TRUE(gi.value("arw_biased", false)) << gi.dump();
    EXPECT_NE(gi.value("arw_bias_reason", std::string()).find("a line at"), std::string::npos) << gi.dump();
  }
  for (const auto& gi : id) {
    if (gi["rrw"].get<bool>()) continue;
    const std::string gname = gi["gyro"].get<std::string>();
    EXPECT_NE(notes.find("gyro " + gname + ": rate random walk not identified"), std::string::npos) << gname;
  }
}

// --segments-out goes through the shared atomic writer (tools/text_table.h WriteTextFile ->
// vgyro/core/atomic_file.h): a failed write is a non-zero exit before any model is written, nothing is
// left under the final name, and a file of the user's named "<segments-out>.tmp" (the old writer's own
// temporary name) is never touched.
TEST(SegmentsCli, FailedSegmentsOutWriteLeavesNoOutput) {
  namespace fs = std::filesystem;
  const std::string dir = TempDir("segout");
  const std::string rec = dir + "/poses.csv";
  WritePoses(rec);
  const std::string cmd = "calibrate " + rec + " --segments auto -q -o " + dir + "/m.json --segments-out ";
  // A missing folder: exit 3 naming the file; no model either.
  auto r = RunVgyro(cmd + dir + "/nosuch/segs.csv", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("nosuch/segs.csv"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/nosuch"));
  EXPECT_FALSE(fs::exists(dir + "/m.json"));
  // Standard output on a full device: the write error is reported (exit 3), no model.
  const std::string full = std::string(VGYRO_EXE) + " " + cmd + "- >/dev/full 2>" + dir + "/err.txt";
  const int raw = std::system(full.c_str());
  EXPECT_TRUE(WIFEXITED(raw) && WEXITSTATUS(raw) == 3) << testing::ReadFile(dir + "/err.txt");
  EXPECT_NE(testing::ReadFile(dir + "/err.txt").find("write failed"), std::string::npos)
      << testing::ReadFile(dir + "/err.txt");
  EXPECT_FALSE(fs::exists(dir + "/m.json"));
  // A good run next to a user's file "segs.csv.tmp": written, and the user's file is left alone.
  std::ofstream(dir + "/segs.csv.tmp") << "the user's own file\n";
  r = RunVgyro(cmd + dir + "/segs.csv", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(ReadIntervals(dir + "/segs.csv").size(), 6u);
  EXPECT_EQ(testing::ReadFile(dir + "/segs.csv.tmp"), "the user's own file\n");
  for (const auto& e : fs::directory_iterator(dir)) {
    EXPECT_EQ(e.path().filename().string().find("vgyro-tmp"), std::string::npos) << "left behind: " << e.path();
  }
}

}  // namespace
}  // namespace vgyro
