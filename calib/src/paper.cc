#include "vgyro/calib/paper.h"
#include "vgyro/core/gyro_names.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "fit_internal.h"

namespace vgyro {
namespace {

using calib_internal::Gls;
using calib_internal::KernelMatrices;

bool UsePaperKernels(AllanEstimator estimator, const std::vector<std::int64_t>& m, const PaperOptions& options) {
  return !options.exact_kernels && estimator == AllanEstimator::kNonOverlapping && calib_internal::IsOctaveGrid(m);
}

StatusOr<Algorithm1Result> Algorithm1WithKernels(const std::vector<std::int64_t>& m, const Eigen::VectorXd& av,
                                                 const KernelMatrices& km, const PaperOptions& options) {
  const Eigen::Index K = static_cast<Eigen::Index>(m.size());
  if (K < 2) return OutOfRangeError("Algorithm 1 needs at least 2 scales, have " + std::to_string(K));
  if (av.size() != K || !av.allFinite()) return InvalidArgumentError("Algorithm 1: bad Allan variance curve");
  Algorithm1Result out;
  Eigen::Index k0 = 0;
  av.minCoeff(&k0);
  out.m0 = m[k0];
  // Step 3: S1 = {m < m0/8}.
  std::vector<Eigen::Index> s1;
  for (Eigen::Index k = 0; k < K; ++k) {
    if (8.0 * static_cast<double>(m[k]) < static_cast<double>(out.m0)) s1.push_back(k);
  }
  if (s1.empty()) {
    out.short_rule_applied = false;
    s1.push_back(0);
  }
  // Step 4: R0 by GLS on S1 with covariance c_R(S1, S1).
  const Eigen::Index k1 = static_cast<Eigen::Index>(s1.size());
  Eigen::MatrixXd h1(k1, 1), c1(k1, k1);
  Eigen::VectorXd y1(k1);
  for (Eigen::Index a = 0; a < k1; ++a) {
    h1(a, 0) = 1.0 / static_cast<double>(m[s1[a]]);
    y1(a) = av(s1[a]);
    for (Eigen::Index b = 0; b < k1; ++b) c1(a, b) = km.c_r(s1[a], s1[b]);
  }
  VGYRO_ASSIGN_OR_RETURN(auto g1, Gls(h1, c1, y1));
  out.r0_d = g1.x(0);
  // Step 5.
  out.q0_d = 3.0 * out.r0_d / (static_cast<double>(out.m0) * static_cast<double>(out.m0));
  // Step 6-7: full-covariance GLS on all scales.
  Eigen::MatrixXd C = out.r0_d * out.r0_d * km.c_r + out.q0_d * out.q0_d * km.c_q;
  if (options.exact_weights) C += out.r0_d * out.q0_d * km.c_x;
  Eigen::MatrixXd H(K, 2);
  for (Eigen::Index k = 0; k < K; ++k) {
    H(k, 0) = 1.0 / static_cast<double>(m[k]);
    H(k, 1) = static_cast<double>(m[k]) / 3.0;
  }
  VGYRO_ASSIGN_OR_RETURN(auto g2, Gls(H, C, av));
  out.r_d = g2.x(0);
  out.q_d = g2.x(1);
  out.r_d_stderr = std::sqrt(std::max(0.0, g2.cov(0, 0)));
  out.q_d_stderr = std::sqrt(std::max(0.0, g2.cov(1, 1)));
  // Identifiability: the AV must turn upward and Q_d must be significantly positive.
  out.q_identified = (k0 < K - 1) && out.q_d > 2.0 * out.q_d_stderr;
  const double r_for_sd = std::max(out.r_d, out.r0_d > 0 ? out.r0_d : 0.0);
  double ub = std::numeric_limits<double>::infinity();
  for (Eigen::Index k = k0; k < K; ++k) {
    const double sd = std::sqrt(std::max(0.0, km.c_r(k, k))) * std::abs(r_for_sd);
    ub = std::min(ub, 3.0 * (std::max(0.0, av(k)) + 2.0 * sd) / static_cast<double>(m[k]));
  }
  out.q_d_upper_bound = std::isfinite(ub) ? ub : 0.0;
  return out;
}

}  // namespace

StatusOr<Algorithm1Result> PaperAlgorithm1(const std::vector<std::int64_t>& m, const Eigen::VectorXd& av,
                                           AllanEstimator estimator, std::int64_t num_samples,
                                           const PaperOptions& options) {
  if (m.size() < 2) return OutOfRangeError("Algorithm 1 needs at least 2 scales, have " + std::to_string(m.size()));
  const KernelMatrices km =
      calib_internal::MakeKernelMatrices(estimator, num_samples, m, UsePaperKernels(estimator, m, options));
  return Algorithm1WithKernels(m, av, km, options);
}

StatusOr<PaperFitResult> FitPaper(const AllanCovarianceSet& set, const PaperOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckSet(set, 2));
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckDegenerate(set));
  const int g = set.num_gyros();
  const Eigen::Index K = static_cast<Eigen::Index>(set.m.size());
  const KernelMatrices km = calib_internal::MakeKernelMatrices(set, UsePaperKernels(set.estimator, set.m, options));
  auto name = [&](int i) {
    return GyroNameOr(set.gyro_names, i);
  };
  PaperFitResult out;
  out.r_d = Eigen::MatrixXd::Zero(g, g);
  out.q_d = Eigen::MatrixXd::Zero(g, g);
  out.q_d_stderr = Eigen::MatrixXd::Zero(g, g);
  Eigen::VectorXd q_weight(g);  // Q_ii used in the pair weights (never negative)
  for (int i = 0; i < g; ++i) {
    Eigen::VectorXd av(K);
    for (Eigen::Index k = 0; k < K; ++k) av(k) = set.ac[k](i, i);
    auto r = Algorithm1WithKernels(set.m, av, km, options);
    if (!r.ok()) return r.status().WithPrefix("gyro " + name(i) + ": ");
    const Algorithm1Result& a = *r;
    out.r_d(i, i) = a.r_d;
    out.q_d(i, i) = a.q_d;
    out.q_d_stderr(i, i) = a.q_d_stderr;
    q_weight(i) = a.q_d;
    std::ostringstream os;
    os.precision(4);
    if (!a.short_rule_applied) {
      os << "gyro " << name(i) << ": no scale below m0/8 (m0 = " << a.m0
         << "); the preliminary R used the smallest scale only";
      out.notes.push_back(os.str());
      os.str("");
    }
    if (!(a.r_d > 0.0)) {
      os << "gyro " << name(i) << ": Algorithm 1 gave a non-positive white-noise variance R_d = " << a.r_d;
      out.notes.push_back(os.str());
      os.str("");
    }
    if (!a.q_identified) {
      os << "gyro " << name(i) << ": rate random walk not identified (Allan variance "
         << (a.m0 == set.m.back() ? "never turns upward" : "turn-up not significant") << "); Q_d <= "
         << a.q_d_upper_bound << " (2 sigma upper bound, per sample)";
      if (!(a.q_d > 0.0)) {
        os << "; the GLS value " << a.q_d << " is replaced by that bound";
        out.q_d(i, i) = a.q_d_upper_bound;
        q_weight(i) = a.q_d_upper_bound;
      }
      out.notes.push_back(os.str());
    }
    out.gyros.push_back(a);
  }
  // Algorithm 2: off-diagonal Q_ij with the weights of the pair formula at Q_ij = 0.
  Eigen::MatrixXd H(K, 1);
  for (Eigen::Index k = 0; k < K; ++k) H(k, 0) = static_cast<double>(set.m[k]) / 3.0;
  for (int i = 0; i < g; ++i) {
    for (int j = i + 1; j < g; ++j) {
      const double ri = out.r_d(i, i), rj = out.r_d(j, j);
      Eigen::MatrixXd C = 0.5 * ri * rj * km.c_r + 0.5 * q_weight(i) * q_weight(j) * km.c_q;
      if (options.exact_weights) C += 0.25 * (ri * q_weight(j) + rj * q_weight(i)) * km.c_x;
      Eigen::VectorXd y(K);
      for (Eigen::Index k = 0; k < K; ++k) y(k) = set.ac[k](i, j);
      auto r = Gls(H, C, y);
      if (!r.ok()) return r.status().WithPrefix("pair " + name(i) + ", " + name(j) + ": ");
      out.q_d(i, j) = out.q_d(j, i) = r->x(0);
      out.q_d_stderr(i, j) = out.q_d_stderr(j, i) = std::sqrt(std::max(0.0, r->cov(0, 0)));
    }
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(out.q_d, Eigen::EigenvaluesOnly);
  out.q_min_eigenvalue = es.eigenvalues()(0);
  out.q_is_psd = out.q_min_eigenvalue >= -1e-12 * es.eigenvalues().cwiseAbs().maxCoeff();
  if (!out.q_is_psd) {
    std::ostringstream os;
    os.precision(4);
    os << "Algorithm 2's Q is not positive semidefinite (smallest eigenvalue " << out.q_min_eigenvalue
       << " per sample); it is returned as is";
    out.notes.push_back(os.str());
  }
  return out;
}

}  // namespace vgyro
