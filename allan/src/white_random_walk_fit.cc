#include "vgyro/allan/white_random_walk_fit.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/LU>

namespace vgyro {

StatusOr<WhiteRandomWalkFit> FitWhiteAndRandomWalk(const AllanCovarianceSet& set, const AllanKernelTable& table,
                                                   const WhiteRandomWalkFitOptions& options) {
  const size_t k0 = options.first_scale;
  const int g = options.gyro;
  if (g < 0 || g >= set.num_gyros() || k0 > set.num_scales() || set.num_scales() - k0 < 2 || table.m != set.m ||
      table.num_samples != set.num_samples) {
    return InvalidArgumentError(
        "white + random-walk fit: needs a gyro of the set, at least 2 scales from first_scale on and the kernel table "
        "of the set");
  }
  if (options.max_iterations < 1 || !(options.tolerance > 0)) {
    return InvalidArgumentError("white + random-walk fit: max_iterations must be >= 1 and tolerance > 0");
  }
  const Eigen::Index S = static_cast<Eigen::Index>(set.num_scales() - k0);
  auto m_at = [&](Eigen::Index k) { return static_cast<double>(set.m[k0 + static_cast<size_t>(k)]); };
  Eigen::VectorXd y(S);
  Eigen::MatrixXd H(S, 2);
  std::vector<AllanEntry> entries;
  for (Eigen::Index k = 0; k < S; ++k) {
    y[k] = set.ac[k0 + static_cast<size_t>(k)](g, g);
    H(k, 0) = 1.0 / m_at(k);
    H(k, 1) = m_at(k) / 3.0;
    // The estimate covariance of one signal's AV depends only on its own R_d, Q_d: a 1-gyro model.
    entries.push_back(AllanEntry{static_cast<int>(k0) + static_cast<int>(k), 0, 0});
  }
  // Start (the paper's rule): R from the first scale, Q = 3 R / m0^2 at the scale of the smallest AV.
  Eigen::Index kmin = 0;
  y.minCoeff(&kmin);
  double r = std::max(y[0] * m_at(0), 1e-300);
  const double m0 = m_at(kmin);
  double q = 3.0 * r / (m0 * m0);
  // The R of the model the estimate covariance is evaluated at, and of the normalization: the estimate,
  // floored at 1e-6 of the start. The estimate itself may go <= 0 when the scales are all long (the white
  // noise is then below the resolution of the fit: r_identified = false); it stays unconstrained, so that
  // Q is the plain GLS estimate, and R is reported as max(R, 0).
  const double r_floor = 1e-6 * r;
  auto r_model = [&] { return std::max(r, r_floor); };
  Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
  bool q_free = true;
  int iterations = 0;
  for (int iter = 0; iter < options.max_iterations; ++iter) {
    ++iterations;
    // Generalized least squares with the exact covariance of the estimates at the current model,
    // in parameters normalized by the current values (keeps H'C^-1 H well conditioned).
    const Eigen::MatrixXd C = AllanEstimateCovariance(table, Eigen::MatrixXd::Constant(1, 1, r_model()),
                                                      Eigen::MatrixXd::Constant(1, 1, std::max(q, 1e-6 * q + 1e-300)),
                                                      entries);
    const Eigen::Vector2d scale(r_model(), std::max(q, 1e-300));
    const Eigen::MatrixXd Hs = H * scale.asDiagonal();
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(C);
    if (ldlt.info() != Eigen::Success) return FailedPreconditionError("white + random-walk fit: singular estimate covariance");
    const Eigen::MatrixXd CiH = ldlt.solve(Hs);
    const Eigen::Vector2d rhs = CiH.transpose() * y;
    double r_new = r, q_new = q;
    if (q_free) {
      const Eigen::Matrix2d A = Hs.transpose() * CiH;
      const Eigen::Vector2d x = A.ldlt().solve(rhs);
      cov = scale.asDiagonal() * A.inverse() * scale.asDiagonal();
      r_new = x[0] * scale[0];
      q_new = x[1] * scale[1];
      if (!(q_new > 0)) {
        q_free = false;  // the AV never turns up: white noise only, Q reported as an upper bound
        cov(1, 1) = cov(1, 1) > 0 ? cov(1, 1) : 0.0;
      }
    }
    if (!q_free) {
      const double a = Hs.col(0).dot(CiH.col(0));
      r_new = rhs[0] / a * scale[0];
      cov(0, 0) = scale[0] * scale[0] / a;
      q_new = 0.0;
    }
    const double change = std::abs(r_new - r) / r_model() + (q_new > 0 ? std::abs(q_new - q) / q_new : 0.0);
    r = r_new;
    q = q_new;
    if (change < options.tolerance) break;
  }
  const double T = set.sample_period_s;
  WhiteRandomWalkFit out;
  out.iterations = iterations;
  out.r_rad2_per_s = std::max(r, 0.0) * T;
  out.q_rad2_per_s3 = q / T;
  out.r_stderr_rad2_per_s = std::sqrt(std::max(cov(0, 0), 0.0)) * T;
  out.q_stderr_rad2_per_s3 = std::sqrt(std::max(cov(1, 1), 0.0)) / T;
  out.r_identified = r > 0 && out.r_rad2_per_s > 2.0 * out.r_stderr_rad2_per_s;
  // Identified when the drift estimate exceeds two standard errors.
  out.q_identified = q_free && out.q_rad2_per_s3 > 2.0 * out.q_stderr_rad2_per_s3;
  if (!out.q_identified) {
    // Largest Q consistent at 2 sigma with every scale: 3 (AV_k + 2 sd_k) / m_k under the white-noise fit.
    const Eigen::MatrixXd C = AllanEstimateCovariance(table, Eigen::MatrixXd::Constant(1, 1, r_model()),
                                                      Eigen::MatrixXd::Zero(1, 1), entries);
    double bound = std::numeric_limits<double>::infinity();
    for (Eigen::Index k = 0; k < S; ++k) {
      bound = std::min(bound, 3.0 * (y[k] + 2.0 * std::sqrt(std::max(C(k, k), 0.0))) / m_at(k));
    }
    out.q_upper_bound_rad2_per_s3 =
        std::max(bound, out.q_rad2_per_s3 * T + 2.0 * out.q_stderr_rad2_per_s3 * T) / T;
  }
  return out;
}

}  // namespace vgyro
