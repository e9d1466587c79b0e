#include "vgyro/models/array_geometry.h"

#include <cmath>
#include <set>
#include <sstream>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>

namespace vgyro {
namespace {

std::string Fmt(double v) {
  std::ostringstream os;
  os.precision(6);
  os << v;
  return os.str();
}

}  // namespace

int NumericalRank(const Eigen::MatrixXd& H, double rel_tol) {
  if (H.size() == 0) return 0;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(H);
  const Eigen::VectorXd& s = svd.singularValues();
  if (!(s(0) > 0)) return 0;
  int r = 0;
  for (Eigen::Index i = 0; i < s.size(); ++i) r += s(i) > rel_tol * s(0) ? 1 : 0;
  return r;
}

StatusOr<ArrayGeometry> ArrayGeometry::Create(std::vector<std::string> gyro_names, const Eigen::MatrixXd& H,
                                              std::vector<ImuMounting> imus) {
  const Eigen::Index m = H.rows();
  if (m < 1) return InvalidArgumentError("array geometry: no gyros");
  if (H.cols() != 1 && H.cols() != 3) {
    return InvalidArgumentError("array geometry: H must have 1 or 3 columns, has " + std::to_string(H.cols()));
  }
  if (!H.allFinite()) return InvalidArgumentError("array geometry: H has non-finite entries");
  if (static_cast<Eigen::Index>(gyro_names.size()) != m) {
    return InvalidArgumentError("array geometry: " + std::to_string(gyro_names.size()) + " names for " +
                                std::to_string(m) + " gyros");
  }
  std::set<std::string> seen;
  for (Eigen::Index j = 0; j < m; ++j) {
    const std::string& n = gyro_names[static_cast<size_t>(j)];
    if (n.empty()) return InvalidArgumentError("array geometry: gyro " + std::to_string(j) + " has an empty name");
    if (!seen.insert(n).second) return InvalidArgumentError("array geometry: gyro '" + n + "' appears twice");
    const double norm = H.row(j).norm();
    if (std::abs(norm - 1.0) > 1e-3) {
      return InvalidArgumentError("array geometry: the sensing axis of gyro '" + n + "' has norm " + Fmt(norm) +
                                  " (must be a unit vector)");
    }
  }
  const int rank = NumericalRank(H);
  if (rank != H.cols()) {
    return FailedPreconditionError("array geometry: H has rank " + std::to_string(rank) + ", needs " +
                                   std::to_string(H.cols()) +
                                   (H.cols() == 3 ? " (the gyros do not span three independent axes)" : ""));
  }
  std::set<int> used;
  for (const ImuMounting& imu : imus) {
    for (int a = 0; a < 3; ++a) {
      if (imu.rows[a] < 0 || imu.rows[a] >= m) {
        return InvalidArgumentError("array geometry: IMU '" + imu.name + "' names gyro row " +
                                    std::to_string(imu.rows[a]) + " out of range");
      }
      if (!used.insert(imu.rows[a]).second) {
        return InvalidArgumentError("array geometry: gyro '" + gyro_names[static_cast<size_t>(imu.rows[a])] +
                                    "' belongs to two IMU axes");
      }
    }
    const Eigen::Matrix3d& C = imu.chip_from_body;
    const double orth = (C * C.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (!C.allFinite() || orth > 1e-4) {
      return InvalidArgumentError("array geometry: IMU '" + imu.name + "': mounting is not orthonormal (max |C C' - I| = " +
                                  Fmt(orth) + ")");
    }
    if (C.determinant() < 0) {
      return InvalidArgumentError("array geometry: IMU '" + imu.name +
                                  "': mounting has determinant -1 (a reflection, not a rotation: check an axis sign)");
    }
  }
  ArrayGeometry g;
  g.H_ = H;
  g.names_ = std::move(gyro_names);
  g.imus_ = std::move(imus);
  return g;
}

int ArrayGeometry::IndexOf(const std::string& name) const {
  for (size_t j = 0; j < names_.size(); ++j) {
    if (names_[j] == name) return static_cast<int>(j);
  }
  return -1;
}

StatusOr<ArrayGeometry> ArrayGeometry::Subset(const std::vector<int>& indices) const {
  Eigen::MatrixXd H(static_cast<Eigen::Index>(indices.size()), H_.cols());
  std::vector<std::string> names;
  std::vector<int> new_index(names_.size(), -1);
  for (size_t a = 0; a < indices.size(); ++a) {
    const int j = indices[a];
    if (j < 0 || j >= num_gyros()) return InvalidArgumentError("array geometry subset: index out of range");
    H.row(static_cast<Eigen::Index>(a)) = H_.row(j);
    names.push_back(names_[static_cast<size_t>(j)]);
    new_index[static_cast<size_t>(j)] = static_cast<int>(a);
  }
  std::vector<ImuMounting> imus;
  for (const ImuMounting& imu : imus_) {
    ImuMounting k = imu;
    bool all = true;
    for (int a = 0; a < 3; ++a) {
      k.rows[a] = new_index[static_cast<size_t>(imu.rows[a])];
      all = all && k.rows[a] >= 0;
    }
    if (all) imus.push_back(k);
  }
  return Create(std::move(names), H, std::move(imus));
}

Eigen::Matrix3d RotationFromRpyDeg(double roll_deg, double pitch_deg, double yaw_deg) {
  const double d = M_PI / 180.0;
  const Eigen::Matrix3d body_from_chip = (Eigen::AngleAxisd(yaw_deg * d, Eigen::Vector3d::UnitZ()) *
                                          Eigen::AngleAxisd(pitch_deg * d, Eigen::Vector3d::UnitY()) *
                                          Eigen::AngleAxisd(roll_deg * d, Eigen::Vector3d::UnitX()))
                                             .toRotationMatrix();
  return body_from_chip.transpose();
}

StatusOr<Eigen::Matrix3d> RotationFromAxes(const std::vector<std::string>& axes) {
  if (axes.size() != 3) return InvalidArgumentError("axes must name 3 body axes, e.g. [\"-y\", \"-x\", \"-z\"]");
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  bool used[3] = {false, false, false};
  for (int a = 0; a < 3; ++a) {
    std::string s = axes[static_cast<size_t>(a)];
    double sign = 1.0;
    if (!s.empty() && (s[0] == '-' || s[0] == '+')) {
      sign = s[0] == '-' ? -1.0 : 1.0;
      s = s.substr(1);
    }
    int k = -1;
    if (s == "x") k = 0;
    if (s == "y") k = 1;
    if (s == "z") k = 2;
    if (k < 0) return InvalidArgumentError("axis '" + axes[static_cast<size_t>(a)] + "' is not one of [+-]x, y, z");
    if (used[k]) return InvalidArgumentError("body axis " + s + " is named twice");
    used[k] = true;
    C(a, k) = sign;
  }
  return C;
}

double RotationAngleDeg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  const double c = std::max(-1.0, std::min(1.0, ((A.transpose() * B).trace() - 1.0) / 2.0));
  return std::acos(c) * 180.0 / M_PI;
}

Status CheckColumnsAccountedFor(const ArrayGeometry& geometry, const std::vector<std::string>& record_columns,
                                const std::string& source) {
  std::set<std::string> rec(record_columns.begin(), record_columns.end());
  for (const std::string& c : record_columns) {
    if (geometry.IndexOf(c) < 0) {
      return InvalidArgumentError(source + ": record column '" + c +
                                  "' is not described by the array file (list it, or select columns with --columns)");
    }
  }
  for (const std::string& n : geometry.gyro_names()) {
    if (!rec.count(n)) return InvalidArgumentError(source + ": gyro '" + n + "' is not a column of the record");
  }
  return OkStatus();
}

}  // namespace vgyro
