// Real data (issue 6 item 5): the OpenShoe MIMU4444 8-IMU array of tests/data/mimu4444_exp1
// through docs/examples/mimu4444_static.awk (counts -> rad/s, mounting signs, static segments), then the
// Allan statistics and the calibration fits. Prints the per-gyro ARW and the white-noise correlation
// matrix of the board-z array (the figures quoted in docs/real_data.md).
//
// What is checked, and why each check can fail:
//  - the conversion: the awk output equals (count - segment mean) * pi / (180 * 16.4) * sign, recomputed
//    here from the raw file through the library's CSV reader (scale and mounting sign explicit);
//  - the mounting signs: during the whole record (rotations included) every IMU's board-frame axis
//    correlates with IMU 1's at > 0.99 (a wrong sign gives -1, a wrong axis ~0);
//  - ARW: the Allan fit's white noise per gyro against the record's own sample variance. For white noise
//    Var(y) = R_d (SE of a variance from n = 27464 samples: sqrt(2/n) = 0.9 %), but these gyros are not
//    white: the Allan-based ARW is up to 25 % above the variance-based one for some (imu2_z 1.25, imu4_x
//    1.11: excess noise between T and a few seconds), down to 0.8 for others (imu5_z). So this is a sanity
//    band, not an SE bound: the ratio must lie in [0.7, 1.4], which catches any scale error (a wrong
//    sensitivity, 131 vs 16.4 counts per deg/s, is a factor 8; deg vs rad 57). The README's 0.1-0.5 deg/s
//    static noise std (one digit: [0.05, 0.55)) is checked on the sample std itself;
//  - rate random walk: the paper's Algorithm 1 must report it as not identified for every gyro (the
//    segments are de-meaned and 20-26 s long, so no variation slower than that is left in the record);
//  - white-noise correlation: the joint fit's full R against the sample correlation (SE ~ 1/sqrt(n) =
//    0.006; tolerance 0.05 for the same filter effect), and cross-IMU correlations near zero (README).
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <algorithm>
#include <fstream>
#include <sstream>
#include <iterator>
#include <iomanip>
#include <iostream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/paper.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"
#include "vgyro/models/model_io.h"

namespace vgyro {
namespace {

const std::string kData = vgyro::testing::SharedPath("data/mimu4444_exp1/exp_1_counts.csv.gz");
const std::string kAwk = std::string(VGYRO_SOURCE_DIR) + "/docs/examples/mimu4444_static.awk";
constexpr double kT = 0.016;
constexpr double kCountsToRadPerS = kPi / (180.0 * 16.4);

class RealData : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string((std::filesystem::path(VGYRO_TEST_TMP) /
                            ("vgyro_real_data_test_" + std::to_string(::getpid()))).string());
    std::filesystem::create_directories(*dir_);
    const std::string cmd = "zcat '" + kData + "' | awk -f '" + kAwk + "' > '" + *dir_ + "/static.csv' 2> '" +
                            *dir_ + "/segments.txt'";
    const int rc = std::system(cmd.c_str());
    ASSERT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << cmd;
    TimingReport timing;
    auto rec = ReadRecord(*dir_ + "/static.csv", {}, &timing);
    ASSERT_TRUE(rec.ok()) << rec.status().ToString();
    rec_ = new GyroRecord(*rec);
    timing_ = new TimingReport(timing);
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    std::filesystem::remove_all(*dir_, ec);
    delete dir_;
    delete rec_;
    delete timing_;
  }
  static int Index(const std::string& name) {
    for (size_t i = 0; i < rec_->gyro_names.size(); ++i) {
      if (rec_->gyro_names[i] == name) return static_cast<int>(i);
    }
    return -1;
  }
  static std::string* dir_;
  static GyroRecord* rec_;
  static TimingReport* timing_;
};
std::string* RealData::dir_ = nullptr;
GyroRecord* RealData::rec_ = nullptr;
TimingReport* RealData::timing_ = nullptr;

TEST_F(RealData, ConversionIsCountsTimesScaleTimesMountingSign) {
  ASSERT_NE(rec_, nullptr);
  EXPECT_EQ(rec_->num_gyros(), 24);
  EXPECT_NEAR(rec_->sample_period_s, kT, 1e-12);
  EXPECT_GT(rec_->num_epochs(), 20000);  // ~20 segments of ~21 s
  EXPECT_EQ(timing_->gaps, 0) << timing_->Summary();
  // The first segment is packets 1..1471 (first line of segments.txt); recompute it from the raw counts.
  ReadOptions o;
  o.sample_rate_hz = 62.5;
  o.columns = {"imu1_gyro_z", "imu2_gyro_z", "imu2_gyro_x", "imu2_gyro_y", "imu7_gyro_x"};
  auto raw = ReadRecord(kData, o);
  ASSERT_TRUE(raw.ok()) << raw.status().ToString();
  EXPECT_EQ(raw->num_epochs(), 37439);
  const Eigen::Index len = 1471;
  // board z = chip z (top IMUs 1,3,5,7), -chip z (bottom IMUs); board x = -chip y and board y = -chip x (bottom).
  const std::vector<std::pair<int, std::pair<std::string, double>>> map = {
      {0, {"imu1_z", 1.0}}, {1, {"imu2_z", -1.0}}, {2, {"imu2_y", -1.0}}, {3, {"imu2_x", -1.0}}, {4, {"imu7_x", 1.0}}};
  for (const auto& [col, target] : map) {
    const int j = Index(target.first);
    ASSERT_GE(j, 0) << target.first;
    const Eigen::VectorXd c = raw->samples.row(col).head(len).transpose();  // counts (rate unit 1)
    const Eigen::VectorXd expect = (c.array() - c.mean()) * kCountsToRadPerS * target.second;
    const Eigen::VectorXd got = rec_->samples.row(j).head(len).transpose();
    EXPECT_LT((got - expect).cwiseAbs().maxCoeff(), 1e-8 * expect.cwiseAbs().maxCoeff()) << target.first;
  }
}

TEST_F(RealData, MountingSignsFromTheRotations) {
  ReadOptions o;
  o.sample_rate_hz = 62.5;
  for (int k = 1; k <= 8; ++k) {
    for (const char* a : {"x", "y", "z"}) o.columns.push_back("imu" + std::to_string(k) + "_gyro_" + a);
  }
  auto raw = ReadRecord(kData, o);
  ASSERT_TRUE(raw.ok()) << raw.status().ToString();
  Eigen::MatrixXd y = raw->samples;
  y.colwise() -= y.rowwise().mean();
  auto corr = [&](int a, int b) { return y.row(a).dot(y.row(b)) / (y.row(a).norm() * y.row(b).norm()); };
  for (int k = 2; k <= 8; ++k) {
    const int b = 3 * (k - 1);
    if (k % 2 == 1) {
      EXPECT_GT(corr(0, b), 0.99) << "imu" << k << " x";
      EXPECT_GT(corr(1, b + 1), 0.99) << "imu" << k << " y";
      EXPECT_GT(corr(2, b + 2), 0.99) << "imu" << k << " z";
    } else {
      EXPECT_LT(corr(0, b + 1), -0.99) << "imu" << k << ": board x = -chip y";
      EXPECT_LT(corr(1, b), -0.99) << "imu" << k << ": board y = -chip x";
      EXPECT_LT(corr(2, b + 2), -0.99) << "imu" << k << ": board z = -chip z";
    }
  }
}

TEST_F(RealData, ArwPerGyroAndRateRandomWalkNotIdentified) {
  auto scales = MakeScales("octave", rec_->num_epochs(), AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(scales.ok());
  auto set = ComputeAllanCovariance(*rec_, AllanEstimator::kNonOverlapping, *scales, /*full_matrix=*/false);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  auto fit = FitPaper(*set);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  std::cout << "gyro      ARW [deg/sqrt(h)]  (from the sample variance)  RRW identified\n";
  const double n = static_cast<double>(rec_->num_epochs());
  for (int i = 0; i < rec_->num_gyros(); ++i) {
    const auto& a = fit->gyros[static_cast<size_t>(i)];
    const double arw = PsdToArwDegPerSqrtH(a.r_d * kT);
    const double var = rec_->samples.row(i).squaredNorm() / n;  // de-meaned per segment
    const double arw_var = PsdToArwDegPerSqrtH(var * kT);
    std::cout << std::left << std::setw(10) << rec_->gyro_names[static_cast<size_t>(i)] << std::setw(19) << arw
              << std::setw(28) << arw_var << (a.q_identified ? "yes" : "no") << "\n";
    EXPECT_TRUE(std::isfinite(arw));
    // README: "static gyro noise: std 0.1-0.5 deg/s per axis at 62.5 Hz", i.e. of the sample std, read
    // at its printed (one-digit) precision: [0.05, 0.55) deg/s. Taken literally the record has two
    // gyros just outside [0.1, 0.5] (imu4_x 0.53, imu6_z 0.095 deg/s). The Allan ARW is tied to the std
    // by the ratio band below (the README says nothing about it; it was checked in a widened band).
    const double sd_deg_s = std::sqrt(var) * kRadToDeg;
    EXPECT_GE(sd_deg_s, 0.05) << rec_->gyro_names[static_cast<size_t>(i)];
    EXPECT_LT(sd_deg_s, 0.55) << rec_->gyro_names[static_cast<size_t>(i)];
    EXPECT_GT(arw / arw_var, 0.7);
    EXPECT_LT(arw / arw_var, 1.4);
    EXPECT_FALSE(a.q_identified) << rec_->gyro_names[static_cast<size_t>(i)]
                                 << ": rate random walk claimed from de-meaned 20-26 s segments";
    EXPECT_GE(a.q_d_upper_bound, 0.0);
  }
}

TEST_F(RealData, WhiteNoiseCorrelationOfTheBoardZArray) {
  std::vector<int> z;
  for (int k = 1; k <= 8; ++k) z.push_back(Index("imu" + std::to_string(k) + "_z"));
  Eigen::MatrixXd y(8, rec_->num_epochs());
  for (int i = 0; i < 8; ++i) y.row(i) = rec_->samples.row(z[static_cast<size_t>(i)]);
  auto scales = MakeScales("octave", y.cols(), AllanEstimator::kOverlapping);
  ASSERT_TRUE(scales.ok());
  auto set = ComputeAllanCovariance(y, kT, InputKind::kRate, AllanEstimator::kOverlapping, *scales);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  JointFitOptions jo;
  jo.full_r = true;
  auto fit = FitJoint(*set, jo);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  const Eigen::VectorXd sd = fit->r_d.diagonal().cwiseSqrt();
  const Eigen::MatrixXd rho = sd.cwiseInverse().asDiagonal() * fit->r_d * sd.cwiseInverse().asDiagonal();
  const Eigen::MatrixXd s = y * y.transpose() / static_cast<double>(y.cols());
  const Eigen::VectorXd ssd = s.diagonal().cwiseSqrt();
  const Eigen::MatrixXd rho_sample = ssd.cwiseInverse().asDiagonal() * s * ssd.cwiseInverse().asDiagonal();
  std::cout << "white-noise correlation, board z (joint fit, full R):\n"
            << std::fixed << std::setprecision(3) << rho << "\nsample correlation:\n"
            << rho_sample << "\n";
  for (int i = 0; i < 8; ++i) {
    EXPECT_NEAR(rho(i, i), 1.0, 1e-12);
    for (int j = 0; j < i; ++j) {
      EXPECT_NEAR(rho(i, j), rho_sample(i, j), 0.05) << i << "," << j;
      EXPECT_LT(std::abs(rho(i, j)), 0.15) << "cross-IMU correlation " << i << "," << j;
    }
  }
}

// The documented example end to end: docs/examples/mimu4444.sh with the built `vgyro` (allan, calibrate).
TEST_F(RealData, ExampleScriptRunsAllanAndCalibrate) {
  const std::string out = *dir_ + "/script";
  const std::string script = std::string(VGYRO_SOURCE_DIR) + "/docs/examples/mimu4444.sh";
  const std::string cmd = "bash '" + script + "' '" + kData + "' '" + out +
                          "' '" + VGYRO_EXE + "' > '" + *dir_ + "/script.log' 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream logf(*dir_ + "/script.log");
  const std::string log((std::istreambuf_iterator<char>(logf)), std::istreambuf_iterator<char>());
  ASSERT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << log;
  EXPECT_NE(log.find("refused to report rate random walk (exit 4)"), std::string::npos) << log;
  std::ifstream allan(out + "/allan.csv");
  std::string header;
  std::getline(allan, header);
  EXPECT_NE(header.find("adev_imu8_z"), std::string::npos) << header;
  EXPECT_NE(header.find("acov_imu1_x_imu1_y"), std::string::npos) << header.substr(0, 200);
  auto model = LoadModel(out + "/z_model.json");
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  ASSERT_EQ(model->num_gyros(), 8);
  EXPECT_EQ(model->gyro_names()[1], "imu2_z");
  const Eigen::MatrixXd r = model->R_rad2_per_s();
  // Issue 12's acceptance: each gyro's fitted ARW agrees with its broadband level, the median of
  // ADEV(tau) sqrt(tau) over 0.1 s <= tau <= 8 s (from the script's allan.csv, rad/s), within 10 %. (The
  // sample standard deviation, used here before, includes the spectral lines the fit now leaves out.)
  std::vector<std::string> cols;
  {
    std::stringstream hs(header);
    std::string c;
    while (std::getline(hs, c, ',')) cols.push_back(c);
  }
  const auto col = [&](const std::string& name) {
    return static_cast<int>(std::find(cols.begin(), cols.end(), name) - cols.begin());
  };
  std::vector<std::vector<double>> level(8);
  for (std::string line; std::getline(allan, line);) {
    std::vector<double> v;
    std::stringstream ls(line);
    for (std::string c; std::getline(ls, c, ',');) v.push_back(std::strtod(c.c_str(), nullptr));
    const double tau = v[static_cast<size_t>(col("tau_s"))];
    if (tau < 0.1 || tau > 8.0) continue;
    for (int i = 0; i < 8; ++i) {
      level[static_cast<size_t>(i)].push_back(v[static_cast<size_t>(col("adev_imu" + std::to_string(i + 1) + "_z"))] *
                                              std::sqrt(tau));
    }
  }
  for (int i = 0; i < 8; ++i) {
    auto& l = level[static_cast<size_t>(i)];
    ASSERT_GE(l.size(), 3u) << i;
    std::sort(l.begin(), l.end());
    const double median = l.size() % 2 ? l[l.size() / 2] : 0.5 * (l[l.size() / 2 - 1] + l[l.size() / 2]);
    EXPECT_NEAR(std::sqrt(r(i, i)) / median, 1.0, 0.10) << "imu" << i + 1 << "_z";
  }
}

}  // namespace
}  // namespace vgyro
