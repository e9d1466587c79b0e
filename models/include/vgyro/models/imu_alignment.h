// vgyro/models/imu_alignment.h: mounting of each IMU relative to a reference IMU, from a record with
// rotations (issue 18; `vgyro align`, docs/array_description.md "Alignment from data").
//
// Model: y_i = C_i y_ref + d_i + e (per epoch; C_i the rotation from the reference frame to chip i,
// d_i a constant offset (bias difference), e the noise of both IMUs). After removing the means,
// C_i = argmin sum |y_i - C y_ref|^2 over rotations (Wahba / orthogonal Procrustes): with the SVD
// Y_i Y_ref' = U S V', C_i = U diag(1, 1, det(U V')) V'.
// Standard errors: C = C_hat (I + [delta]x), delta the small rotation in the reference frame; the residual
// covariance Sigma = E E'/N, and Cov(delta) = (sum_k [y_k]x' C' Sigma^-1 C [y_k]x)^-1 (Gauss-Newton at the
// optimum, residuals taken as white; on real data with correlated residuals the SEs are optimistic).
// Optional general linear fit: A_i = Y_i Y_ref' (Y_ref Y_ref')^-1 (least squares, Cov(row a) =
// Sigma_aa (Y_ref Y_ref')^-1), with per-axis scale factors |row a of A| and non-orthogonality (the
// angles between the rows, minus 90 deg), both relative to the reference IMU.
//
// Example:
//   auto al = vgyro::AlignImus(rates, {{0,1,2},{3,4,5}}, 0, {});   // (*al)[1].chip_from_reference
#ifndef VGYRO_MODELS_IMU_ALIGNMENT_H_
#define VGYRO_MODELS_IMU_ALIGNMENT_H_

#include <array>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"

namespace vgyro {

struct AlignmentOptions {
  // Use only epochs where the reference IMU's rate norm exceeds this (rad/s, or the record's unit); 0 = all.
  double min_rate = 0.0;
  bool fit_scale = false;   // also the general linear fit (scale factors, non-orthogonality)
};

struct ImuAlignment {
  Eigen::Matrix3d chip_from_reference = Eigen::Matrix3d::Identity();   // C_i
  Eigen::Vector3d angle_se_deg = Eigen::Vector3d::Zero();              // SE of delta (reference axes)
  Eigen::Vector3d residual_rms = Eigen::Vector3d::Zero();              // per chip axis, record units
  std::int64_t epochs_used = 0;
  // fit_scale only:
  Eigen::Matrix3d linear = Eigen::Matrix3d::Identity();                // A_i
  Eigen::Vector3d scale = Eigen::Vector3d::Ones(), scale_se = Eigen::Vector3d::Zero();
  Eigen::Vector3d nonorthogonality_deg = Eigen::Vector3d::Zero();      // (xy, xz, yz) minus 90 deg
};

// rates: m x N; imus: the rows of each IMU's x, y, z; reference: index into imus.
// kInvalidArgument for bad indices, kOutOfRange when fewer than 10 epochs move or the motion does not
// excite 3 axes (the rotation is not identifiable).
StatusOr<std::vector<ImuAlignment>> AlignImus(const Eigen::MatrixXd& rates, const std::vector<std::array<int, 3>>& imus,
                                              int reference, const AlignmentOptions& options);

// vee(log(A' B)): the rotation vector (rad) taking A to B, in A's frame (B = A exp([v]x)).
Eigen::Vector3d RotationErrorVector(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);

}  // namespace vgyro

#endif  // VGYRO_MODELS_IMU_ALIGNMENT_H_
