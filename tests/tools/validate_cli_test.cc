// `vgyro validate` end to end (tools/cmd_validate.cc, docs/validate.md): calibrate on the first half of a
// simulated record, fuse the held-out half, realized against predicted noise; the "worse than average" and
// "prediction failed" flags when the array changes between the halves; bad input and its exit codes.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tool_test_util.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::ReadFile;
using testing::RunVgyro;
using testing::TempDir;

constexpr double kT = 0.01;

// r_d, q_d per sample ((rad/s)^2).
ArrayNoiseModel MakeModel(const Eigen::Matrix3d& rd, const Eigen::Matrix3d& qd) {
  auto model = ArrayNoiseModel::Create(kT, rd * kT, qd / kT, {"a", "b", "c"});
  EXPECT_TRUE(model.ok()) << model.status().ToString();
  return *model;
}

Eigen::MatrixXd Simulate(const ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed) {
  SimulatorOptions so;
  so.seed = seed;
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok()) << sim.status().ToString();
  Eigen::MatrixXd y(3, n);
  sim->Generate(y);
  return y;
}

std::string Write(const std::string& dir, const Eigen::MatrixXd& y, const std::string& name = "r.bin") {
  GyroRecord rec;
  rec.samples = y;
  rec.sample_period_s = kT;
  rec.gyro_names = {"a", "b", "c"};
  const std::string p = dir + "/" + name;
  EXPECT_TRUE(WriteRecord(rec, p, {}).ok());
  return p;
}

Eigen::Matrix3d Rd() { return Eigen::Vector3d(1.0, 1.5, 2.0).asDiagonal() * 1e-6; }

const nlohmann::json* FindFuser(const nlohmann::json& j, const std::string& name) {
  for (const auto& f : j["fusers"]) {
    if (f["name"] == name) return &f;
  }
  return nullptr;
}

// A correct model: both halves from the same array. For every static fuser (weights c in the JSON):
//  (1) the held-out measure estimates the TRUE noise of those weights: |R_meas - c'R c| <= k SE_meas and the
//      same for Q (c'Q c recomputed here from the weights and the true matrices);
//  (2) the tool's claim: |R_meas - R_pred| <= k sqrt(SE_meas^2 + SE_pred^2), and the same for Q.
// The SEs are the GLS standard errors of the Allan fit (exact estimator covariance) and of the calibration's
// fit; treating the estimates as Gaussian, k = 4 gives a two-sided tail 6.3e-5 per check, 20 checks: a
// family-wise false-alarm probability ~1.3e-3 (fixed seed, so the outcome is reproducible anyway). Also no
// fuser is flagged, and the OLC realized drift gain over the average is > 1 (true gain 2.1 here; with its SE
// ~0.4 the chance of <= 1 is ~ 3e-3 under the normal approximation).
TEST(ValidateCli, CorrectModelRealizedWithinStandardErrorsOfPredicted) {
  const std::string dir = TempDir("ok");
  Eigen::Matrix3d qd;
  qd << 1.0, -0.6, 0.0, -0.6, 2.0, 0.0, 0.0, 0.0, 4.0;
  qd *= 1e-10;
  const ArrayNoiseModel truth = MakeModel(Rd(), qd);
  // Seed 1. (Of `vgyro simulate` records of this array, seeds 1-16, 2 gave a calibration half that the adequacy test calls a misfit,
  // p = 5e-4 and 1e-3, and 1 an unidentified RRW: validate then stops at exit 4 by design, the model guard.)
  const std::string rec = Write(dir, Simulate(truth, 200000, 1));
  const auto r = RunVgyro("validate " + rec + " -q --json " + dir + "/v.json --report " + dir + "/rep", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.out.find("drift gain held-out"), std::string::npos) << r.out;
  // The only warning: olc-pinv (below), matched by its quoted name.
  EXPECT_EQ(r.err.find("warning: fuser 'olc'"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find("warning: fuser 'average'"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("warning: fuser 'olc-pinv' drifts more"), std::string::npos) << r.err;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir + "/v.json"));
  EXPECT_EQ(j["calibration_epochs"], 100000);
  EXPECT_EQ(j["held_out_epochs"], 100000);
  EXPECT_EQ(j["model_override"], "");
  const double k = 4.0;
  int checked = 0;
  for (const char* name : {"average", "diagonal", "olc", "olc-pinv", "olc-reg"}) {
    SCOPED_TRACE(name);
    const nlohmann::json* f = FindFuser(j, name);
    ASSERT_NE(f, nullptr) << name;
    const auto w = (*f)["weights"].get<std::vector<double>>();
    ASSERT_EQ(w.size(), 3u);
    const Eigen::Vector3d c(w[0], w[1], w[2]);
    const double r_true = c.dot(truth.R_rad2_per_s() * c), q_true = c.dot(truth.Q_rad2_per_s3() * c);
    const auto& re = (*f)["realized"];
    const auto& pr = (*f)["predicted"];
    ASSERT_TRUE(re["q_identified"].get<bool>());
    const double rm = re["R_rad2_per_s"], rse = re["R_stderr_rad2_per_s"];
    const double qm = re["Q_rad2_per_s3"], qse = re["Q_stderr_rad2_per_s3"];
    const double rp = pr["R_rad2_per_s"], rpse = pr["R_stderr_rad2_per_s"];
    const double qp = pr["Q_rad2_per_s3"], qpse = pr["Q_stderr_rad2_per_s3"];
    EXPECT_GT(rse, 0.0);
    EXPECT_GT(qse, 0.0);
    EXPECT_GT(qpse, 0.0);
    EXPECT_LE(std::abs(rm - r_true), k * rse) << rm << " vs true " << r_true;
    EXPECT_LE(std::abs(qm - q_true), k * qse) << qm << " vs true " << q_true;
    EXPECT_LE(std::abs(rm - rp), k * std::hypot(rse, rpse)) << rm << " vs predicted " << rp;
    EXPECT_LE(std::abs(qm - qp), k * std::hypot(qse, qpse)) << qm << " vs predicted " << qp;
    EXPECT_FALSE((*f)["prediction_failed"].get<bool>());
    // olc-pinv drops Q's smallest singular direction: on 3 gyros that costs drift, and the model says so
    // (predicted gain ~0.23), so its "worse than average" flag is a true finding. The others are not worse.
    if (std::string(name) == "olc-pinv") {
      EXPECT_LT((*f)["drift_gain_predicted"].get<double>(), 0.5);
      EXPECT_TRUE((*f)["worse_than_average"].get<bool>());
    } else {
      EXPECT_FALSE((*f)["worse_than_average"].get<bool>());
    }
    ++checked;
  }
  EXPECT_EQ(checked, 5);
  const nlohmann::json* olc = FindFuser(j, "olc");
  EXPECT_GT((*olc)["drift_gain_realized"].get<double>(), 1.0);
  EXPECT_GT((*olc)["drift_gain_predicted"].get<double>(), 1.0);
  // The empirical baseline is there, without a prediction.
  const nlohmann::json* svo = FindFuser(j, "svo");
  ASSERT_NE(svo, nullptr);
  EXPECT_TRUE((*svo)["predicted"].is_null());
  const std::string md = ReadFile(dir + "/rep/report.md");
  EXPECT_NE(md.find("| olc "), std::string::npos) << md;
  EXPECT_EQ(md.find("fuser 'olc' "), std::string::npos) << md;
}

// The array changes between the halves (same white noise, so the noise check passes): gyro c drifts least in
// the calibration half (OLC leans on it, weight ~0.8) and most in the held-out half. True held-out drift per
// sample: OLC c'Q2 c ~ 26e-10 against the average's 41/9 e-10 ~ 4.6e-10, 5.6x: the held-out SEs (~30 %)
// cannot hide that, so OLC must be flagged worse than average and its prediction (~0.4e-10) as failed.
// Matched by exact fuser name (JSON "name"; quoted in the message), so 'olc-pinv' is not taken for 'olc'.
TEST(ValidateCli, WarnsWhenAFuserDriftsMoreThanTheAverageOnHeldOutData) {
  const std::string dir = TempDir("worse");
  const ArrayNoiseModel m1 = MakeModel(Rd(), Eigen::Vector3d(4.0, 4.0, 0.5).asDiagonal() * 1e-10);
  const ArrayNoiseModel m2 = MakeModel(Rd(), Eigen::Vector3d(0.5, 0.5, 40.0).asDiagonal() * 1e-10);
  Eigen::MatrixXd y(3, 200000);
  y.leftCols(100000) = Simulate(m1, 100000, 1);
  y.rightCols(100000) = Simulate(m2, 100000, 2);
  const std::string rec = Write(dir, y);
  const auto r = RunVgyro("validate " + rec + " -q --json " + dir + "/v.json --report " + dir + "/rep", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  EXPECT_NE(r.err.find("warning: fuser 'olc' drifts more than the plain average"), std::string::npos) << r.err;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir + "/v.json"));
  const nlohmann::json* olc = FindFuser(j, "olc");
  ASSERT_NE(olc, nullptr);
  EXPECT_TRUE((*olc)["worse_than_average"].get<bool>());
  EXPECT_TRUE((*olc)["prediction_failed"].get<bool>());
  EXPECT_LT((*olc)["drift_gain_realized"].get<double>(), 1.0);
  EXPECT_FALSE((*FindFuser(j, "average"))["worse_than_average"].get<bool>());
  const std::string md = ReadFile(dir + "/rep/report.md");
  EXPECT_NE(md.find("## Warnings"), std::string::npos) << md;
  EXPECT_NE(md.find("fuser 'olc' drifts more than the plain average"), std::string::npos) << md;
}

// A calibration experiment: 4 static poses of 500 s with rotations (20 s, 0.5 rad/s) and a turn-on offset per pose
// between them. Without --segments the record is not static (exit 4). With the poses given (--segments FILE) the
// first two calibrate (pooled) and the last two are held out; each fused output is analysed pooled over them,
// so neither the rotations nor the offsets enter. The realized R, Q of the static fusers estimate the true
// c'R c, c'Q c within k = 4 SE (same derivation as above: two-sided Gaussian tail 6.3e-5 per check; 6 checks).
TEST(ValidateCli, SplitsBySegmentsWhenGiven) {
  const std::string dir = TempDir("segs");
  Eigen::Matrix3d qd;
  qd << 1.0, -0.6, 0.0, -0.6, 2.0, 0.0, 0.0, 0.0, 4.0;
  qd *= 1e-10;
  const ArrayNoiseModel truth = MakeModel(Rd(), qd);
  const std::int64_t pose = 50000, turn = 2000;
  Eigen::MatrixXd y = Simulate(truth, 4 * pose + 3 * turn, 11);
  std::ofstream segs(dir + "/segs.csv");
  segs.precision(12);
  segs << "begin_s,end_s\n";
  for (int p = 0; p < 4; ++p) {
    const std::int64_t b = p * (pose + turn);
    y.middleCols(b, pose).colwise() += Eigen::Vector3d(0.01 * p, -0.02 * p, 0.005 * p);
    // Half a sample before the first and after the last epoch: no rounding of k T can move an epoch across.
    segs << (b == 0 ? 0.0 : (static_cast<double>(b) - 0.5) * kT) << "," << (static_cast<double>(b + pose) - 0.5) * kT << "\n";
    if (p < 3) {
      for (std::int64_t k = b + pose; k < b + pose + turn; ++k) {
        y.col(k).array() += 0.5 * std::sin(3.14159265358979 * static_cast<double>(k - b - pose) / turn);
      }
    }
  }
  segs.close();
  const std::string rec = Write(dir, y);
  auto r = RunVgyro("validate " + rec + " -q", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("not static"), std::string::npos) << r.err;

  r = RunVgyro("validate " + rec + " -q --segments " + dir + "/segs.csv --json " + dir + "/v.json", dir);
  ASSERT_EQ(r.exit_code, 0) << r.err << r.out;
  const nlohmann::json j = nlohmann::json::parse(ReadFile(dir + "/v.json"));
  EXPECT_EQ(j["split"], "segments");
  ASSERT_EQ(j["calibration_segments"].size(), 2u);
  ASSERT_EQ(j["held_out_segments"].size(), 2u);
  EXPECT_EQ(j["held_out_segments"][0][0], 2 * (pose + turn));
  EXPECT_EQ(j["calibration_epochs"], 2 * pose);
  EXPECT_EQ(j["held_out_epochs"], 2 * pose);
  EXPECT_EQ(FindFuser(j, "kalman"), nullptr);  // not run across segments (a note says so)
  const double k = 4.0;
  for (const char* name : {"average", "diagonal", "olc"}) {
    SCOPED_TRACE(name);
    const nlohmann::json* f = FindFuser(j, name);
    ASSERT_NE(f, nullptr);
    const auto w = (*f)["weights"].get<std::vector<double>>();
    ASSERT_EQ(w.size(), 3u);
    const Eigen::Vector3d c(w[0], w[1], w[2]);
    const auto& re = (*f)["realized"];
    ASSERT_TRUE(re["q_identified"].get<bool>());
    EXPECT_LE(std::abs(re["R_rad2_per_s"].get<double>() - c.dot(truth.R_rad2_per_s() * c)),
              k * re["R_stderr_rad2_per_s"].get<double>());
    EXPECT_LE(std::abs(re["Q_rad2_per_s3"].get<double>() - c.dot(truth.Q_rad2_per_s3() * c)),
              k * re["Q_stderr_rad2_per_s3"].get<double>());
    EXPECT_FALSE((*f)["worse_than_average"].get<bool>());
    EXPECT_FALSE((*f)["prediction_failed"].get<bool>());
  }
}

// Bad input: usage errors exit 2, unreadable data 3, data that cannot support a validation 4, each with a
// message naming the problem; no output file is left behind.
TEST(ValidateCli, BadInputExitCodes) {
  const std::string dir = TempDir("bad");
  auto r = RunVgyro("validate " + dir + "/nope.bin -q", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("nope.bin"), std::string::npos) << r.err;

  const ArrayNoiseModel truth = MakeModel(Rd(), Eigen::Vector3d(1.0, 2.0, 4.0).asDiagonal() * 1e-10);
  const std::string rec = Write(dir, Simulate(truth, 2000, 3));
  r = RunVgyro("validate " + rec + " -q --holdout 1.5", dir);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--holdout"), std::string::npos) << r.err;

  r = RunVgyro("validate " + rec + " -q --json " + rec, dir);
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("--json"), std::string::npos) << r.err;

  // 2000 epochs, 5 % held out: 100, enough; the 1900-epoch calibration part cannot identify RRW: exit 4.
  r = RunVgyro("validate " + rec + " -q --holdout 0.95 --json " + dir + "/v.json", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("too short"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/v.json"));
  // 1000 epochs, 5 % held out: 50 < 64.
  const std::string tiny = Write(dir, Simulate(truth, 1000, 3), "tiny.bin");
  r = RunVgyro("validate " + tiny + " -q --holdout 0.05 --json " + dir + "/v.json", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("held-out epochs"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/v.json"));

  // White noise only (Q 1e-8 of the others: no identifiable rate random walk in the calibration half): exit 4.
  const ArrayNoiseModel white = MakeModel(Rd(), Eigen::Vector3d(1.0, 2.0, 4.0).asDiagonal() * 1e-18);
  const std::string wrec = Write(dir, Simulate(white, 20000, 5), "white.bin");
  r = RunVgyro("validate " + wrec + " -q --json " + dir + "/v.json", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir + "/v.json"));

  // A rotation in the middle: not static, exit 4, no fit.
  Eigen::MatrixXd y = Simulate(truth, 20000, 4);
  for (Eigen::Index k = 9000; k < 11000; ++k) y.col(k).array() += 0.5 * std::sin(0.01 * static_cast<double>(k));
  const std::string rot = Write(dir, y, "rot.bin");
  r = RunVgyro("validate " + rot + " -q", dir);
  EXPECT_EQ(r.exit_code, 4) << r.err;
  EXPECT_NE(r.err.find("not static"), std::string::npos) << r.err;

  // A malformed CSV line: exit 3 naming file and line.
  {
    std::ofstream f(dir + "/r.csv");
    f << "t_s,a,b,c\n0,0.1,0.2,0.3\n0.01,0.1,x,0.3\n";
  }
  r = RunVgyro("validate " + dir + "/r.csv -q", dir);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_NE(r.err.find("r.csv:3"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vgyro
