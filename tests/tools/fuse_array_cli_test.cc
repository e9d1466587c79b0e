// `vgyro fuse --array` (the virtual IMU) end to end: the checks plain `fuse` makes before any output is
// written also hold for the 3-axis path: the model guard (misfit refused unless --allow-misfit), the model's
// gyros matched to the array file's by name (a model saved in another gyro order gives the same output as
// one in the array's order), and the record's noise level against the model's (a unit mistake refused);
// `--kalman-gm` reaches the 3-axis Kalman filter; `--fuser olc-tau --target-tau S` with --array is the library's 3-axis olc-tau applied to the record.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tool_test_util.h"
#include "vgyro/filters/imu_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::ReadFile;
using testing::RunVgyro;
using testing::TempDir;

const std::vector<std::string> kNames = {"a_x", "a_y", "a_z", "b_x", "b_y", "b_z"};
constexpr double kT = 0.01;

// Two 3-axis IMUs, the second turned over about its x axis (y -> -y, z -> -z).
void WriteArray(const std::string& path) {
  std::ofstream f(path);
  f << R"({"format": "vgyro-array", "version": 1, "imus": [
  {"name": "a", "columns": ["a_x", "a_y", "a_z"], "axes": ["x", "y", "z"]},
  {"name": "b", "columns": ["b_x", "b_y", "b_z"], "axes": ["x", "-y", "-z"]}]})";
}

ArrayNoiseModel TrueModel() {
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(6, 6), Q = Eigen::MatrixXd::Zero(6, 6);
  for (int i = 0; i < 6; ++i) {
    R(i, i) = (1.0 + 0.4 * i) * 1e-6;
    Q(i, i) = (1.0 + 0.2 * i) * 1e-8;
  }
  auto m = ArrayNoiseModel::Create(kT, R, Q, kNames);
  EXPECT_TRUE(m.ok()) << m.status().message();
  return *m;
}

// The record: t_s and the six gyros in rad/s, times `scale`.
// The six gyros' rates (rad/s) the record holds: 4000 epochs simulated from `model`, seed 5.
Eigen::MatrixXd SimulatedRates(const ArrayNoiseModel& model) {
  SimulatorOptions so;
  so.seed = 5;
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok());
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(6, 4000);
  if (sim.ok()) sim->Generate(y);
  return y;
}

// The array file's H: IMU a as is, IMU b turned over about x.
Eigen::MatrixXd ArrayH() {
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(6, 3);
  H.topRows(3) = Eigen::Matrix3d::Identity();
  H.bottomRows(3) = Eigen::Vector3d(1, -1, -1).asDiagonal();
  return H;
}

void WriteRecord(const ArrayNoiseModel& model, double scale, const std::string& path) {
  const Eigen::MatrixXd y = SimulatedRates(model);
  std::ofstream f(path);
  f << "t_s";
  for (const auto& n : kNames) f << "," << n;
  f << "\n" << std::setprecision(17);
  for (Eigen::Index k = 0; k < y.cols(); ++k) {
    f << k * kT;
    for (int i = 0; i < 6; ++i) f << "," << scale * y(i, k);
    f << "\n";
  }
}

// The model with its gyros in `order` (indices into kNames).
void SaveReordered(const ArrayNoiseModel& model, const std::vector<int>& order, const std::string& path) {
  auto sub = model.Subset(order);
  ASSERT_TRUE(sub.ok()) << sub.status().message();
  ASSERT_TRUE(SaveModel(*sub, path).ok());
}

// Every number of a CSV after its header line, row by row (non-numeric fields such as the status are 0).
std::vector<double> Numbers(const std::string& csv) {
  std::vector<double> v;
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::istringstream row(line);
    std::string field;
    while (std::getline(row, field, ',')) v.push_back(std::strtod(field.c_str(), nullptr));
  }
  return v;
}

class FuseArrayCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir("fa");
    WriteArray(dir_ + "/array.json");
    WriteRecord(TrueModel(), 1.0, dir_ + "/rec.csv");
    ASSERT_TRUE(SaveModel(TrueModel(), dir_ + "/model.json").ok());
  }
  std::string Fuse(const std::string& model, const std::string& extra = "") const {
    return "fuse " + dir_ + "/rec.csv --model " + model + " --array " + dir_ + "/array.json -o " + dir_ +
           "/out.csv --fuser olc " + extra;
  }
  std::string dir_;
};

TEST_F(FuseArrayCli, ModelGyrosAreMatchedByName) {
  const auto base = RunVgyro(Fuse(dir_ + "/model.json"), dir_);
  ASSERT_EQ(base.exit_code, 0) << base.err;
  const std::string expected = ReadFile(dir_ + "/out.csv");
  ASSERT_GT(expected.size(), 4000u * 10) << "the fused output is too short";
  // The same model saved with its gyros in another order: the same fused output (the weights are computed
  // from the same matrices, permuted back; only the summation order of the linear algebra differs, so the
  // numbers agree to a few ulp: relative 1e-12).
  SaveReordered(TrueModel(), {3, 0, 5, 1, 4, 2}, dir_ + "/perm.json");
  std::filesystem::remove(dir_ + "/out.csv");
  const auto perm = RunVgyro(Fuse(dir_ + "/perm.json"), dir_);
  ASSERT_EQ(perm.exit_code, 0) << perm.err;
  const std::vector<double> a = Numbers(expected), b = Numbers(ReadFile(dir_ + "/out.csv"));
  ASSERT_EQ(a.size(), b.size());
  size_t differ = 0;
  for (size_t i = 0; i < a.size(); ++i) differ += std::abs(a[i] - b[i]) > 1e-12 * std::max(std::abs(a[i]), 1e-300);
  EXPECT_EQ(differ, 0u) << "of " << a.size() << " numbers";
  // A model calibrated on other columns: exit 3, naming the missing gyro; no output.
  auto other = TrueModel();
  auto renamed = ArrayNoiseModel::Create(kT, other.R_rad2_per_s(), other.Q_rad2_per_s3(), {"a_x", "a_y", "a_z", "b_x", "b_y", "c_z"});
  ASSERT_TRUE(renamed.ok());
  ASSERT_TRUE(SaveModel(*renamed, dir_ + "/other.json").ok());
  std::filesystem::remove(dir_ + "/out.csv");
  const auto bad = RunVgyro(Fuse(dir_ + "/other.json"), dir_);
  EXPECT_EQ(bad.exit_code, 3) << bad.err;
  EXPECT_NE(bad.err.find("gyro 'b_z' is not in the model"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/out.csv"));
}

TEST_F(FuseArrayCli, OlcTauIsTheLibrarysThreeAxisTargetTauCombiner) {
  const std::string base = "fuse " + dir_ + "/rec.csv --model " + dir_ + "/model.json --array " + dir_ +
                           "/array.json -o " + dir_ + "/out.csv --precision 17 --fuser olc-tau";
  const auto run = RunVgyro(base + " --target-tau 0.5", dir_);
  ASSERT_EQ(run.exit_code, 0) << run.err;
  EXPECT_NE(run.err.find("predicted ADEV at tau = 0.5 s per axis"), std::string::npos) << run.err;
  // The expected rows: W y with W from StaticImuFuser.
  const Eigen::MatrixXd H = ArrayH();
  FuserOptions opt;
  opt.kind = FuserKind::kOlcTau;
  opt.target_tau_s = 0.5;
  auto f = StaticImuFuser::Create(opt, TrueModel(), H);
  ASSERT_TRUE(f.ok()) << f.status().message();
  const Eigen::MatrixXd y = SimulatedRates(TrueModel());
  const Eigen::MatrixXd w = (*f)->weights() * y;
  const std::vector<double> v = Numbers(ReadFile(dir_ + "/out.csv"));
  ASSERT_EQ(v.size() % 4000, 0u);
  const size_t cols = v.size() / 4000;
  double worst = 0.0;
  for (Eigen::Index k = 0; k < 4000; ++k) {
    for (int a = 0; a < 3; ++a) {
      worst = std::max(worst, std::abs(v[static_cast<size_t>(k) * cols + 1 + a] - w(a, k)) / (std::abs(w(a, k)) + 1e-6));
    }
  }
  EXPECT_LT(worst, 1e-9);
  // The weights are not OLC's on this array (the target tau matters).
  opt.kind = FuserKind::kOlc;
  auto olc = StaticImuFuser::Create(opt, TrueModel(), H);
  ASSERT_TRUE(olc.ok());
  EXPECT_GT(((*olc)->weights() - (*f)->weights()).norm(), 1e-3 * (*f)->weights().norm());
  // olc-tau without --target-tau is a usage error (2); a target below the sample period is exit 3.
  EXPECT_EQ(RunVgyro(base, dir_).exit_code, 2);
  EXPECT_EQ(RunVgyro(base + " --target-tau 0.001", dir_).exit_code, 3);
}

// --fuser kalman --array on a model with Gauss-Markov terms: the 3-axis filter carries them as states by
// default (the rows are the library's kStates KalmanImuFuser on the record), --kalman-gm off gives the plain
// filter (the library's kOff), and the two differ.
TEST_F(FuseArrayCli, KalmanGaussMarkovStatesReachTheThreeAxisFilter) {
  ArrayNoiseModel m = TrueModel();
  std::vector<ExtraNoiseTerms> terms(6);
  terms[1].gauss_markov_sigma_rad_s = 0.01;  // about the white noise's per-sample SD (0.012 rad/s)
  terms[1].gauss_markov_tau_s = 0.5;
  terms[4].gauss_markov_sigma_rad_s = 0.005;
  terms[4].gauss_markov_tau_s = 2.0;
  m.set_extra_terms(terms);
  ASSERT_TRUE(SaveModel(m, dir_ + "/gm.json").ok());
  const Eigen::MatrixXd H = ArrayH();
  const Eigen::MatrixXd y = SimulatedRates(TrueModel());
  Eigen::VectorXd ts(4000);
  for (Eigen::Index k = 0; k < 4000; ++k) ts(k) = static_cast<double>(k) * kT;
  std::vector<std::vector<double>> cli;
  for (const std::string mode : {"states", "off"}) {
    std::filesystem::remove(dir_ + "/out.csv");
    const auto run = RunVgyro("fuse " + dir_ + "/rec.csv --model " + dir_ + "/gm.json --array " + dir_ +
                                  "/array.json -o " + dir_ + "/out.csv --precision 17 --fuser kalman" +
                                  (mode == "off" ? " --kalman-gm off" : ""),
                              dir_);
    ASSERT_EQ(run.exit_code, 0) << mode << ": " << run.err;
    cli.push_back(Numbers(ReadFile(dir_ + "/out.csv")));
    FuserOptions opt;
    opt.kind = FuserKind::kKalman;
    opt.kalman_gauss_markov = *ParseKalmanGaussMarkov(mode);
    auto f = MakeImuFuser(opt, m, H);
    ASSERT_TRUE(f.ok()) << f.status().message();
    ImuFuseBatch lib;
    ASSERT_TRUE((*f)->UpdateBatch(ts, y, &lib).ok());
    const std::vector<double>& v = cli.back();
    ASSERT_EQ(v.size() % 4000, 0u);
    const size_t cols = v.size() / 4000;
    double worst = 0.0;
    for (Eigen::Index k = 0; k < 4000; ++k) {
      for (int a = 0; a < 3; ++a) {
        const double w = lib.rate_rad_s(a, k);
        worst = std::max(worst, std::abs(v[static_cast<size_t>(k) * cols + 1 + a] - w) / (std::abs(w) + 1e-6));
      }
    }
    EXPECT_LT(worst, 1e-9) << mode;
  }
  // The states change the output (else the flag would not reach the filter).
  ASSERT_EQ(cli[0].size(), cli[1].size());
  const size_t cols = cli[0].size() / 4000;
  double diff = 0.0, scale = 0.0;
  for (size_t k = 0; k < 4000; ++k) {
    for (size_t a = 1; a <= 3; ++a) {
      diff = std::max(diff, std::abs(cli[0][k * cols + a] - cli[1][k * cols + a]));
      scale = std::max(scale, std::abs(cli[1][k * cols + a]));
    }
  }
  EXPECT_GT(diff, 1e-3 * scale) << "largest rate difference " << diff << " of " << scale;
}

TEST_F(FuseArrayCli, MisfitModelIsRefusedUnlessAllowed) {
  ArrayNoiseModel m = TrueModel();
  ModelFitInfo fit;
  fit.method = "joint";
  fit.adequacy.computed = true;
  fit.adequacy.verdict = "misfit";
  fit.adequacy.chi2 = 900.0;
  fit.adequacy.dof = 30;
  fit.adequacy.p_value = 1e-12;
  m.set_fit_info(fit);
  ASSERT_TRUE(SaveModel(m, dir_ + "/misfit.json").ok());
  const auto refused = RunVgyro(Fuse(dir_ + "/misfit.json"), dir_);
  EXPECT_EQ(refused.exit_code, 4) << refused.err;
  EXPECT_NE(refused.err.find("misfit"), std::string::npos) << refused.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/out.csv"));
  const auto allowed = RunVgyro(Fuse(dir_ + "/misfit.json", "--allow-misfit --kalibr " + dir_ + "/imu.yaml"), dir_);
  ASSERT_EQ(allowed.exit_code, 0) << allowed.err;
  EXPECT_NE(allowed.err.find("model_override = misfit"), std::string::npos) << allowed.err;
  EXPECT_NE(ReadFile(dir_ + "/imu.yaml").find("model_override = misfit"), std::string::npos);
}

TEST_F(FuseArrayCli, RecordInTheWrongUnitIsRefused) {
  // deg/s written where rad/s is declared: the white-noise level is 57x the model's (exit 3, no output).
  WriteRecord(TrueModel(), 180.0 / M_PI, dir_ + "/rec.csv");
  const auto r = RunVgyro(Fuse(dir_ + "/model.json"), dir_);
  EXPECT_EQ(r.exit_code, 3) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/out.csv"));
  const auto skipped = RunVgyro(Fuse(dir_ + "/model.json", "--skip-noise-check"), dir_);
  EXPECT_EQ(skipped.exit_code, 0) << skipped.err;
}

// The output goes through the shared atomic writer (vgyro/core/output_file.h): a temporary file in the
// output's folder, every write checked, renamed into place. A failed write is a non-zero exit and leaves
// nothing under the final name (the previous file, if any, as it was), and a file of the user's next to
// the output ("out.csv.tmp", which the old writer used as its own temporary name) is never touched.
TEST_F(FuseArrayCli, FailedWritesLeaveNoOutput) {
  namespace fs = std::filesystem;
  auto sh = [&](const std::string& script) {  // exit status of `sh -c script` in dir_, stderr in err.txt
    const int raw = std::system(("cd '" + dir_ + "' && { " + script + " ; } 2>err.txt").c_str());
    return WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  };
  const std::string cmd = std::string(VGYRO_EXE) + " fuse rec.csv --model model.json --array array.json --fuser olc -q";
  // A missing folder: cannot open (exit 3), nothing created.
  EXPECT_EQ(sh(cmd + " -o nosuch/out.csv"), 3) << ReadFile(dir_ + "/err.txt");
  EXPECT_NE(ReadFile(dir_ + "/err.txt").find("nosuch/out.csv"), std::string::npos) << ReadFile(dir_ + "/err.txt");
  EXPECT_FALSE(fs::exists(dir_ + "/nosuch"));
  // Standard output on a full device: every write is checked (exit 3, "write failed").
  EXPECT_EQ(sh(cmd + " -o - >/dev/full"), 3) << ReadFile(dir_ + "/err.txt");
  EXPECT_NE(ReadFile(dir_ + "/err.txt").find("write failed"), std::string::npos) << ReadFile(dir_ + "/err.txt");
  // A file size limit of 10 kB (20 blocks of 512 bytes; the output is ~0.5 MB): the write fails with EFBIG
  // part way through; the previous output is kept, no temporary file is left, the user's .tmp is intact.
  {
    std::ofstream(dir_ + "/out.csv") << "previous good output\n";
    std::ofstream(dir_ + "/out.csv.tmp") << "the user's own file\n";
  }
  EXPECT_EQ(sh("ulimit -f 20 && " + cmd + " -o out.csv"), 3) << ReadFile(dir_ + "/err.txt");
  EXPECT_NE(ReadFile(dir_ + "/err.txt").find("write failed"), std::string::npos) << ReadFile(dir_ + "/err.txt");
  EXPECT_EQ(ReadFile(dir_ + "/out.csv"), "previous good output\n");
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find("vgyro-tmp"), std::string::npos) << "left behind: " << e.path();
  }
  // A successful run replaces the output and still leaves the user's .tmp alone.
  EXPECT_EQ(sh(cmd + " -o out.csv"), 0) << ReadFile(dir_ + "/err.txt");
  EXPECT_GT(ReadFile(dir_ + "/out.csv").size(), 4000u * 10);
  EXPECT_EQ(ReadFile(dir_ + "/out.csv.tmp"), "the user's own file\n");
}

}  // namespace
}  // namespace vgyro
