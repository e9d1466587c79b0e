#include "fit_internal.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro::calib_internal {

bool IsOctaveGrid(const std::vector<std::int64_t>& m) {
  for (std::int64_t v : m) {
    if (v < 1 || (v & (v - 1)) != 0) return false;
  }
  return true;
}

KernelMatrices MakeKernelMatrices(AllanEstimator estimator, std::int64_t num_samples,
                                  const std::vector<std::int64_t>& m, bool paper_closed_form) {
  const Eigen::Index K = static_cast<Eigen::Index>(m.size());
  KernelMatrices km;
  km.c_r.resize(K, K);
  km.c_q.resize(K, K);
  km.c_x.resize(K, K);
  AllanKernelTable table;
  if (!paper_closed_form) table = ComputeKernelTable(estimator, num_samples, m);
  for (Eigen::Index a = 0; a < K; ++a) {
    for (Eigen::Index b = a; b < K; ++b) {
      const CovarianceKernel k = paper_closed_form ? PaperOctaveKernel(num_samples, m[a], m[b])
                                                   : table.at(static_cast<size_t>(a), static_cast<size_t>(b));
      km.c_r(a, b) = km.c_r(b, a) = k.c_r;
      km.c_q(a, b) = km.c_q(b, a) = k.c_q;
      km.c_x(a, b) = km.c_x(b, a) = k.c_x;
    }
  }
  return km;
}

KernelMatrices MakeKernelMatrices(const AllanCovarianceSet& set, bool paper_closed_form) {
  if (set.segment_lengths.empty()) {
    return MakeKernelMatrices(set.estimator, set.num_samples, set.m, paper_closed_form);
  }
  const AllanKernelTable table = KernelTableForSet(set);
  const Eigen::Index K = static_cast<Eigen::Index>(set.m.size());
  KernelMatrices km;
  km.c_r.resize(K, K);
  km.c_q.resize(K, K);
  km.c_x.resize(K, K);
  for (Eigen::Index a = 0; a < K; ++a) {
    for (Eigen::Index b = 0; b < K; ++b) {
      const CovarianceKernel& k = table.at(static_cast<size_t>(a), static_cast<size_t>(b));
      km.c_r(a, b) = k.c_r;
      km.c_q(a, b) = k.c_q;
      km.c_x(a, b) = k.c_x;
    }
  }
  return km;
}

Status CheckSet(const AllanCovarianceSet& set, size_t min_scales) {
  const size_t K = set.m.size();
  if (set.ac.size() != K) {
    return InvalidArgumentError("Allan covariance set has " + std::to_string(K) + " scales but " +
                                std::to_string(set.ac.size()) + " matrices");
  }
  if (K < min_scales) {
    std::ostringstream os;
    os << "the record gives " << K << " usable Allan scales (N = " << set.num_samples << " samples); at least "
       << min_scales << " are needed (N >= " << (std::int64_t{8} << min_scales) << " for octave scales)";
    return OutOfRangeError(os.str());
  }
  if (!(set.sample_period_s > 0.0) || !std::isfinite(set.sample_period_s)) {
    return InvalidArgumentError("Allan covariance set has no valid sample period");
  }
  const Eigen::Index g = set.ac.front().rows();
  if (g == 0) return InvalidArgumentError("Allan covariance set has no gyros");
  for (size_t k = 0; k < K; ++k) {
    if (set.ac[k].rows() != g || set.ac[k].cols() != g) {
      return InvalidArgumentError("Allan covariance matrices have inconsistent sizes");
    }
    if (!set.ac[k].allFinite()) {
      return InvalidArgumentError("Allan covariance at m = " + std::to_string(set.m[k]) + " is not finite");
    }
    if (set.m[k] < 1 || (k > 0 && set.m[k] <= set.m[k - 1])) {
      return InvalidArgumentError("Allan covariance scales must be positive and increasing");
    }
    if (2 * set.m[k] > set.num_samples) {
      return InvalidArgumentError("scale m = " + std::to_string(set.m[k]) + " needs N >= 2m samples, have " +
                                  std::to_string(set.num_samples));
    }
  }
  return OkStatus();
}

Status CheckDegenerate(const AllanCovarianceSet& set) {
  const int g = set.num_gyros();
  auto name = [&](int i) {
    return GyroNameOr(set.gyro_names, i);
  };
  double largest = 0.0;
  for (const auto& a : set.ac) largest = std::max(largest, a.diagonal().cwiseAbs().maxCoeff());
  for (int i = 0; i < g; ++i) {
    bool constant = true;
    for (const auto& a : set.ac) constant = constant && !(a(i, i) > 1e-28 * largest);
    if (constant) {
      return FailedPreconditionError("gyro " + name(i) +
                                     " has zero Allan variance at every scale (constant output): remove it");
    }
  }
  for (int i = 0; i < g; ++i) {
    for (int j = i + 1; j < g; ++j) {
      bool perfect = true;
      double rho_min = 1.0;
      for (const auto& a : set.ac) {
        const double rho = std::abs(a(i, j)) / std::sqrt(a(i, i) * a(j, j));
        rho_min = std::min(rho_min, rho);
        perfect = perfect && rho > 1.0 - 1e-6;
      }
      if (perfect) {
        std::ostringstream os;
        os << "gyros " << name(i) << " and " << name(j) << " are perfectly correlated (|correlation| >= " << rho_min
           << " at every scale): a duplicated channel? remove one";
        return FailedPreconditionError(os.str());
      }
    }
  }
  return OkStatus();
}

StatusOr<GlsResult> Gls(const Eigen::MatrixXd& H, const Eigen::MatrixXd& C, const Eigen::VectorXd& y) {
  const double s = C.diagonal().cwiseAbs().maxCoeff();
  if (!(s > 0.0) || !std::isfinite(s)) return FailedPreconditionError("GLS weight matrix is zero or not finite");
  const Eigen::MatrixXd Cn = C / s;
  Eigen::MatrixXd CiH;
  Eigen::VectorXd Ciy;
  Eigen::LLT<Eigen::MatrixXd> llt(Cn);
  if (llt.info() == Eigen::Success) {
    CiH = llt.solve(H);
    Ciy = llt.solve(y);
  } else {
    Eigen::LDLT<Eigen::MatrixXd> ldlt(Cn);
    if (ldlt.info() != Eigen::Success) return FailedPreconditionError("GLS weight matrix is singular");
    CiH = ldlt.solve(H);
    Ciy = ldlt.solve(y);
  }
  // Columns of H can differ by many orders of magnitude (1/m and m/3 over m = 2..2^20): equilibrate
  // the normal matrix (D F D with unit diagonal) before judging its conditioning.
  const Eigen::MatrixXd F = H.transpose() * CiH;
  const Eigen::VectorXd fd = F.diagonal();
  if (!(fd.minCoeff() > 0.0) || !fd.allFinite()) return FailedPreconditionError("GLS normal matrix is singular");
  const Eigen::VectorXd D = fd.cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd Fn = D.asDiagonal() * F * D.asDiagonal();
  Eigen::LDLT<Eigen::MatrixXd> f(Fn);
  if (f.info() != Eigen::Success || f.rcond() < 1e-13) {
    return FailedPreconditionError("GLS normal matrix is singular");
  }
  GlsResult r;
  r.x = D.asDiagonal() * f.solve(D.asDiagonal() * (H.transpose() * Ciy));
  r.cov = s * (D.asDiagonal() * f.solve(Eigen::MatrixXd::Identity(F.rows(), F.cols())) * D.asDiagonal());
  if (!r.x.allFinite()) return FailedPreconditionError("GLS solution is not finite");
  return r;
}

}  // namespace vgyro::calib_internal
