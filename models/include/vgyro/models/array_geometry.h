// vgyro/models/array_geometry.h: the sensing geometry of a gyro array (docs/array_description.md).
//
// Model (issue 18): m single-axis gyros with unit sensing axes h_j (body frame),
//   y = H w + b + v,   H (m x r) stacks the h_j',
// r = 3 for a virtual IMU (3-axis arrays, skewed sets) and r = 1 for the paper's single-axis array (H = +-1).
// A 3-axis IMU i contributes three rows C_i = the rotation from the body frame to the chip frame
// (row a of C_i is chip axis a expressed in the body frame), so chip rates = C_i w.
//
// The `vgyro-array` JSON file (docs/array_description.md) is read by array_geometry_io.h.
//
// Example:
//   auto geo = vgyro::ArrayGeometry::Create(names, H, {});   // validates unit rows and rank
//   Eigen::Matrix3d C = vgyro::RotationFromRpyDeg(180, 0, 90);
#ifndef VGYRO_MODELS_ARRAY_GEOMETRY_H_
#define VGYRO_MODELS_ARRAY_GEOMETRY_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"

namespace vgyro {

// One 3-axis IMU of the array: which gyros (rows of H) are its x, y, z, and its mounting.
struct ImuMounting {
  std::string name;
  int rows[3] = {-1, -1, -1};                                  // rows of H (gyro indices) of chip x, y, z
  Eigen::Matrix3d chip_from_body = Eigen::Matrix3d::Identity();  // C_i
};

class ArrayGeometry {
 public:
  ArrayGeometry() = default;

  // Validates: H is m x 1 or m x 3, finite, every row of unit norm (within 1e-3); names: m distinct
  // non-empty strings; rank(H) = number of columns (smallest singular value > 1e-6 x largest);
  // imus: rows in range and used at most once, chip_from_body orthonormal with det +1 (within 1e-4).
  static StatusOr<ArrayGeometry> Create(std::vector<std::string> gyro_names, const Eigen::MatrixXd& H,
                                        std::vector<ImuMounting> imus);

  int num_gyros() const { return static_cast<int>(H_.rows()); }
  int dimension() const { return static_cast<int>(H_.cols()); }   // r: 3 or 1
  const Eigen::MatrixXd& H() const { return H_; }
  const std::vector<std::string>& gyro_names() const { return names_; }
  const std::vector<ImuMounting>& imus() const { return imus_; }
  // Index of a gyro by name, -1 if absent.
  int IndexOf(const std::string& name) const;
  // The sub-geometry of the given gyros (in that order); keeps the IMUs whose three rows all remain.
  // kFailedPrecondition if the subset loses rank.
  StatusOr<ArrayGeometry> Subset(const std::vector<int>& indices) const;

 private:
  Eigen::MatrixXd H_;
  std::vector<std::string> names_;
  std::vector<ImuMounting> imus_;
};

// Numerical rank of H: singular values above rel_tol x the largest.
int NumericalRank(const Eigen::MatrixXd& H, double rel_tol = 1e-6);

// C = chip_from_body for a chip whose frame is the body frame rotated by roll (about x), pitch (about y),
// yaw (about z), degrees, applied in that order (body_from_chip = Rz(yaw) Ry(pitch) Rx(roll); C is its transpose).
Eigen::Matrix3d RotationFromRpyDeg(double roll_deg, double pitch_deg, double yaw_deg);

// Signed axis names, e.g. {"-y", "-x", "-z"}: chip axis a measures the named body axis. C's rows.
// kInvalidArgument for a malformed name or a repeated axis.
StatusOr<Eigen::Matrix3d> RotationFromAxes(const std::vector<std::string>& axes);

// The rotation angle of A' B (degrees): how far apart two rotations are.
double RotationAngleDeg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B);

// Checks that every name in record_columns is a gyro of the geometry and the other way round:
// kInvalidArgument naming the first column left over on either side (source names the geometry file).
Status CheckColumnsAccountedFor(const ArrayGeometry& geometry, const std::vector<std::string>& record_columns,
                                const std::string& source);

}  // namespace vgyro

#endif  // VGYRO_MODELS_ARRAY_GEOMETRY_H_
