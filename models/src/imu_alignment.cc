#include "vgyro/models/imu_alignment.h"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>

namespace vgyro {
namespace {

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v(2), v(1), v(2), 0, -v(0), -v(1), v(0), 0;
  return S;
}

}  // namespace

Eigen::Vector3d RotationErrorVector(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  const Eigen::AngleAxisd aa(Eigen::Matrix3d(A.transpose() * B));
  return aa.angle() * aa.axis();
}

StatusOr<std::vector<ImuAlignment>> AlignImus(const Eigen::MatrixXd& rates, const std::vector<std::array<int, 3>>& imus,
                                              int reference, const AlignmentOptions& options) {
  const Eigen::Index m = rates.rows();
  if (imus.empty() || reference < 0 || reference >= static_cast<int>(imus.size())) {
    return InvalidArgumentError("align: the reference IMU index is out of range");
  }
  for (const auto& imu : imus) {
    for (int r : imu) {
      if (r < 0 || r >= m) return InvalidArgumentError("align: an IMU names a row beyond the record's " + std::to_string(m));
    }
  }
  if (!rates.allFinite()) return InvalidArgumentError("align: the record has non-finite rates");
  const auto& ref = imus[static_cast<size_t>(reference)];
  std::vector<Eigen::Index> keep;
  for (Eigen::Index k = 0; k < rates.cols(); ++k) {
    const Eigen::Vector3d y(rates(ref[0], k), rates(ref[1], k), rates(ref[2], k));
    if (y.norm() > options.min_rate) keep.push_back(k);
  }
  const Eigen::Index n = static_cast<Eigen::Index>(keep.size());
  if (n < 10) {
    return OutOfRangeError("align: only " + std::to_string(n) + " epochs with the reference rate above " +
                           std::to_string(options.min_rate) + " (need rotations)");
  }
  auto block = [&](const std::array<int, 3>& imu) {
    Eigen::MatrixXd Y(3, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      for (int a = 0; a < 3; ++a) Y(a, j) = rates(imu[static_cast<size_t>(a)], keep[static_cast<size_t>(j)]);
    }
    Y.colwise() -= Y.rowwise().mean();
    return Y;
  };
  const Eigen::MatrixXd Y0 = block(ref);
  const Eigen::Matrix3d G = Y0 * Y0.transpose();
  {
    Eigen::JacobiSVD<Eigen::Matrix3d> sv(G);
    if (!(sv.singularValues()(2) > 1e-6 * sv.singularValues()(0))) {
      return OutOfRangeError("align: the motion does not excite three independent axes (rotation not identifiable)");
    }
  }
  std::vector<ImuAlignment> out;
  for (const auto& imu : imus) {
    ImuAlignment al;
    al.epochs_used = n;
    const Eigen::MatrixXd Y = block(imu);
    const Eigen::Matrix3d M = Y * Y0.transpose();
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
    const Eigen::Matrix3d C = svd.matrixU() * D * svd.matrixV().transpose();
    al.chip_from_reference = C;
    const Eigen::MatrixXd E = Y - C * Y0;
    Eigen::Matrix3d Sigma = E * E.transpose() / static_cast<double>(n);
    al.residual_rms = Sigma.diagonal().cwiseSqrt();
    if (&imu == &ref) {
      out.push_back(al);   // the reference itself: identity, no uncertainty
      continue;
    }
    Eigen::LLT<Eigen::Matrix3d> sl(Sigma);
    if (sl.info() != Eigen::Success) Sigma.diagonal().array() += 1e-300;   // noise-free input
    sl.compute(Sigma);
    const Eigen::Matrix3d W = C.transpose() * sl.solve(C);   // C' Sigma^-1 C
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (Eigen::Index k = 0; k < n; ++k) {
      const Eigen::Matrix3d S = Skew(Y0.col(k));
      info.noalias() += S.transpose() * W * S;
    }
    Eigen::LLT<Eigen::Matrix3d> il(info);
    if (il.info() == Eigen::Success) {
      al.angle_se_deg = il.solve(Eigen::Matrix3d::Identity()).diagonal().cwiseSqrt() * (180.0 / M_PI);
    }
    if (options.fit_scale) {
      Eigen::LLT<Eigen::Matrix3d> gl(G);
      const Eigen::Matrix3d A = gl.solve(Y0 * Y.transpose()).transpose();   // Y Y0' G^-1
      al.linear = A;
      const Eigen::MatrixXd EA = Y - A * Y0;
      const Eigen::Matrix3d SA = EA * EA.transpose() / static_cast<double>(n - 3);
      const Eigen::Matrix3d Ginv = gl.solve(Eigen::Matrix3d::Identity());
      for (int a = 0; a < 3; ++a) {
        const Eigen::Vector3d row = A.row(a).transpose();
        al.scale(a) = row.norm();
        const Eigen::Vector3d g = row / row.norm();
        al.scale_se(a) = std::sqrt(SA(a, a) * g.dot(Ginv * g));
      }
      const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
      for (int p = 0; p < 3; ++p) {
        const Eigen::Vector3d u = A.row(pairs[p][0]).normalized(), v = A.row(pairs[p][1]).normalized();
        al.nonorthogonality_deg(p) = std::acos(std::max(-1.0, std::min(1.0, u.dot(v)))) * 180.0 / M_PI - 90.0;
      }
    }
    out.push_back(al);
  }
  return out;
}

}  // namespace vgyro
