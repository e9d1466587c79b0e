// Test helpers for the virtual IMU: random 3-axis arrays and skewed sets.
#ifndef VGYRO_TESTS_FILTERS_IMU_ARRAY_UTIL_H_
#define VGYRO_TESTS_FILTERS_IMU_ARRAY_UTIL_H_

#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro::testing {

// A uniformly random rotation (normalized Gaussian quaternion).
inline Eigen::Matrix3d RandomRotation(NormalRng& rng) {
  Eigen::Quaterniond q(rng.Normal(), rng.Normal(), rng.Normal(), rng.Normal());
  q.normalize();
  return q.toRotationMatrix();
}

// H (3 n x 3) of n IMUs with random mountings; C_i = rows 3i..3i+2.
inline Eigen::MatrixXd RandomImuArrayH(int n_imus, std::uint64_t seed, std::vector<Eigen::Matrix3d>* mountings = nullptr) {
  NormalRng rng(seed);
  Eigen::MatrixXd H(3 * n_imus, 3);
  for (int i = 0; i < n_imus; ++i) {
    const Eigen::Matrix3d C = RandomRotation(rng);
    H.middleRows(3 * i, 3) = C;
    if (mountings) mountings->push_back(C);
  }
  return H;
}

// The 6 skewed axes along the face normals of a dodecahedron (pairs (0, 1, +-phi) and cyclic), H'H = 2 I.
inline Eigen::MatrixXd DodecahedronH() {
  const double p = (1.0 + std::sqrt(5.0)) / 2.0;
  Eigen::MatrixXd H(6, 3);
  H << 0, 1, p, 0, 1, -p, 1, p, 0, 1, -p, 0, p, 0, 1, -p, 0, 1;
  return H / std::sqrt(1.0 + p * p);
}

// An m-gyro model with correlations inside each IMU (blocks of 3) and a weaker common part across IMUs,
// different levels per gyro. T = 0.01 s.
inline ArrayNoiseModel ImuArrayModel(int m, double r_level, double q_level, std::uint64_t seed) {
  NormalRng rng(seed);
  auto corr = [&](double in_block, double common) {
    Eigen::MatrixXd C(m, m);
    for (int i = 0; i < m; ++i) {
      for (int j = 0; j < m; ++j) C(i, j) = i == j ? 1.0 : (i / 3 == j / 3 ? in_block : common);
    }
    Eigen::VectorXd s(m);
    for (int i = 0; i < m; ++i) s(i) = std::exp(0.4 * rng.Normal());
    return Eigen::MatrixXd(s.asDiagonal() * C * s.asDiagonal());
  };
  const Eigen::MatrixXd R = r_level * corr(0.3, 0.05);
  const Eigen::MatrixXd Q = q_level * corr(0.5, 0.3);
  return *ArrayNoiseModel::Create(0.01, R, Q);
}

// The overlapping Allan covariance matrices (3 x 3) of a 3-axis rate output from sample `skip` on, at each
// cluster size: from the cumulative sums of the rates less the first kept one, 0.5 mean d d' with d the
// difference of two adjacent cluster means.
inline std::vector<Eigen::Matrix3d> OverlappingAllan3(const Eigen::MatrixXd& rate, Eigen::Index skip,
                                                      const std::vector<std::int64_t>& scales) {
  const Eigen::Index n = rate.cols() - skip;
  Eigen::MatrixXd cs(3, n + 1);
  cs.col(0).setZero();
  const Eigen::Vector3d ref = rate.col(skip);
  for (Eigen::Index k = 0; k < n; ++k) cs.col(k + 1) = cs.col(k) + (rate.col(skip + k) - ref);
  std::vector<Eigen::Matrix3d> out;
  for (const std::int64_t mm : scales) {
    const Eigen::Index nd = n - 2 * mm + 1;
    Eigen::Matrix3d acc = Eigen::Matrix3d::Zero();
    for (Eigen::Index k = 0; k < nd; ++k) {
      const Eigen::Vector3d d = (cs.col(k + 2 * mm) - 2.0 * cs.col(k + mm) + cs.col(k)) / static_cast<double>(mm);
      acc.noalias() += d * d.transpose();
    }
    out.push_back(0.5 * acc / static_cast<double>(nd));
  }
  return out;
}

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_FILTERS_IMU_ARRAY_UTIL_H_
