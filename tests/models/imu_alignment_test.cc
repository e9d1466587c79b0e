// Alignment from data: simulated misalignments recovered within 3 SE; the MIMU4444 board layout.
#include "vgyro/models/imu_alignment.h"

#include <cmath>
#include <fstream>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "vgyro/core/record_io.h"
#include "vgyro/models/array_geometry.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

TEST(ImuAlignment, RecoversSimulatedMountingsWithinThreeStandardErrors) {
  // 8 IMUs; IMU 0 is the reference (C = I), the others nominally turned by multiples of 90 deg plus a
  // misalignment of up to ~2 deg. Rates: three incommensurate sinusoids of 1 rad/s; white noise
  // 0.01 rad/s per sample, independent; a constant bias per gyro (removed by the centring).
  NormalRng rng(5);
  const int n_imu = 8;
  const Eigen::Index N = 20000;
  std::vector<Eigen::Matrix3d> C(n_imu);
  for (int i = 0; i < n_imu; ++i) {
    const Eigen::Matrix3d nominal = RotationFromRpyDeg(90.0 * (i % 4), 180.0 * (i % 2), 90.0 * (i / 4));
    Eigen::Vector3d mis = Eigen::Vector3d::Zero();
    if (i > 0) mis = Eigen::Vector3d(rng.Normal(), rng.Normal(), rng.Normal()) * 0.02;
    C[static_cast<size_t>(i)] = nominal * Eigen::AngleAxisd(mis.norm(), mis.norm() > 0 ? mis.normalized() : Eigen::Vector3d::UnitX()).toRotationMatrix();
  }
  Eigen::MatrixXd y(3 * n_imu, N);
  for (Eigen::Index k = 0; k < N; ++k) {
    const double t = 0.01 * static_cast<double>(k);
    const Eigen::Vector3d w(std::sin(0.7 * t), std::cos(1.3 * t), std::sin(2.1 * t + 0.5));
    for (int i = 0; i < n_imu; ++i) {
      for (int a = 0; a < 3; ++a) y(3 * i + a, k) = C[static_cast<size_t>(i)].row(a).dot(w) + 0.01 * rng.Normal() + 0.001 * (a + i);
    }
  }
  std::vector<std::array<int, 3>> imus;
  for (int i = 0; i < n_imu; ++i) imus.push_back({3 * i, 3 * i + 1, 3 * i + 2});
  AlignmentOptions opt;
  opt.fit_scale = true;
  auto al = AlignImus(y, imus, 0, opt);
  ASSERT_TRUE(al.ok()) << al.status().message();
  double chi2 = 0.0;
  for (int i = 1; i < n_imu; ++i) {
    const ImuAlignment& a = (*al)[static_cast<size_t>(i)];
    // Error rotation in the reference frame: C_hat = C (I + [delta]x).
    const Eigen::Vector3d delta = RotationErrorVector(C[static_cast<size_t>(i)], a.chip_from_reference) * 180.0 / M_PI;
    for (int k = 0; k < 3; ++k) {
      EXPECT_LT(std::abs(delta(k)), 3.0 * a.angle_se_deg(k)) << "imu " << i << " axis " << k;
      chi2 += std::pow(delta(k) / a.angle_se_deg(k), 2);
    }
    // SE sanity: noise sigma_e = 0.01 * sqrt(2) (both IMUs), rate rms ~ 0.7 rad/s, N = 2e4: about
    // sigma_e / (rms sqrt(N)) = 1.4e-4 rad = 0.008 deg per axis.
    EXPECT_GT(a.angle_se_deg.minCoeff(), 0.004);
    EXPECT_LT(a.angle_se_deg.maxCoeff(), 0.02);
    for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(a.scale(k) - 1.0), 3.0 * a.scale_se(k) + 1e-3) << i;
  }
  // 21 angles: chi2(21) exceeds 46.8 with probability 0.001.
  EXPECT_LT(chi2, 46.8);
}

TEST(ImuAlignment, NeedsMotionOnThreeAxes) {
  Eigen::MatrixXd y = Eigen::MatrixXd::Zero(6, 100);
  for (Eigen::Index k = 0; k < 100; ++k) y(0, k) = y(3, k) = std::sin(0.1 * static_cast<double>(k));
  auto al = AlignImus(y, {{0, 1, 2}, {3, 4, 5}}, 0, {});
  EXPECT_EQ(al.status().code(), StatusCode::kOutOfRange);
  EXPECT_FALSE(AlignImus(y, {{0, 1, 2}, {3, 4, 9}}, 0, {}).ok());
}

// The board layout docs/real_data.md measured by hand: odd IMUs on top with the board's axes, even IMUs
// turned over, board (x, y, z) = (-y, -x, -z) of the chip. From the rotations of the real record
// (tests/data/mimu4444_rotations.csv.gz, an extract with its provenance script), relative to IMU 1.
TEST(ImuAlignment, FindsTheMimu4444BoardLayout) {
  const std::string path = std::string(VGYRO_SOURCE_DIR) + "/tests/data/mimu4444_rotations.csv.gz";
  ReadOptions ro;
  ro.sample_rate_hz = 62.5;   // nominal; the kept epochs are not uniform in time and alignment does not use it
  auto rec = ReadRecord(path, ro);
  ASSERT_TRUE(rec.ok()) << rec.status().message();
  ASSERT_EQ(rec->num_gyros(), 24);
  std::vector<std::array<int, 3>> imus;
  for (int i = 0; i < 8; ++i) imus.push_back({3 * i, 3 * i + 1, 3 * i + 2});
  auto al = AlignImus(rec->samples, imus, 0, {});
  ASSERT_TRUE(al.ok()) << al.status().message();
  Eigen::Matrix3d under;
  under << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  for (int i = 1; i < 8; ++i) {
    const Eigen::Matrix3d nominal = i % 2 == 1 ? under : Eigen::Matrix3d::Identity();
    const double angle = RotationAngleDeg(nominal, (*al)[static_cast<size_t>(i)].chip_from_reference);
    EXPECT_LT(angle, 1.0) << "imu " << (i + 1);
    std::cout << "imu" << (i + 1) << ": " << angle << " deg from the hand-measured layout, SE "
              << (*al)[static_cast<size_t>(i)].angle_se_deg.transpose() << " deg\n";
  }
}

}  // namespace
}  // namespace vgyro
