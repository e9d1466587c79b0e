#include "vgyro/calib/adequacy.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "fit_internal.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

std::string Name(const std::vector<std::string>& names, int i) {
  return GyroNameOr(names, i);
}

std::vector<int> TopIndices(const Eigen::VectorXd& v, int count) {
  std::vector<int> idx(static_cast<size_t>(v.size()));
  std::iota(idx.begin(), idx.end(), 0);
  std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) { return v(a) > v(b); });
  if (static_cast<int>(idx.size()) > count) idx.resize(static_cast<size_t>(std::max(count, 0)));
  return idx;
}

}  // namespace

Status AdequacyOptions::Validate() const {
  if (!(significance > 0.0 && significance < 1.0)) {
    return InvalidArgumentError("adequacy: significance must be in (0, 1)");
  }
  if (worst_count < 0) return InvalidArgumentError("adequacy: worst_count must be >= 0");
  return OkStatus();
}

std::string AdequacyResult::Summary(const std::vector<std::string>& gyro_names) const {
  std::ostringstream os;
  os.precision(4);
  os << "model adequacy: " << verdict() << " (chi2 = " << chi2 << " for " << dof << " dof, chi2/dof = "
     << (dof > 0 ? chi2 / dof : 0.0) << ", p = " << p_value << ", misfit below p = " << significance << ")";
  if (!adequate) {
    os << "; worst gyros:";
    for (int i : worst_gyros) os << " " << Name(gyro_names, i) << " (mean z^2 " << gyro_mean_z2(i) << ")";
    os << "; worst scales:";
    for (int k : worst_scales) os << " tau = " << tau_s[static_cast<size_t>(k)] << " s (mean z^2 " << scale_mean_z2(k) << ")";
    os << "; standard errors inflated by sqrt(chi2/dof) = " << se_inflation;
  }
  return os.str();
}

StatusOr<AdequacyResult> AssessAdequacy(const AllanCovarianceSet& set, const Eigen::MatrixXd& r_d,
                                        const Eigen::MatrixXd& mean_q_d, const std::vector<ExtraNoiseTerms>& terms,
                                        int num_parameters, const AdequacyOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckSet(set, 1));
  const int g = set.num_gyros();
  const Eigen::Index K = static_cast<Eigen::Index>(set.num_scales());
  if (r_d.rows() != g || r_d.cols() != g || mean_q_d.rows() != g || mean_q_d.cols() != g) {
    return InvalidArgumentError("adequacy: the model's matrices do not match the set's " + std::to_string(g) + " gyros");
  }
  if (!terms.empty() && static_cast<int>(terms.size()) != g) {
    return InvalidArgumentError("adequacy: extra terms for " + std::to_string(terms.size()) + " gyros, the set has " +
                                std::to_string(g));
  }
  if (!r_d.allFinite() || !mean_q_d.allFinite()) return InvalidArgumentError("adequacy: non-finite model");
  const double T = set.sample_period_s;
  const calib_internal::KernelMatrices km =
      calib_internal::MakeKernelMatrices(set, /*paper_closed_form=*/false);

  // Whitening basis: V' R V = I, V' Q V = diag(lambda); the covariance uses lambda clipped at 0.
  const Eigen::MatrixXd R = 0.5 * (r_d + r_d.transpose());
  const Eigen::MatrixXd Qm = 0.5 * (mean_q_d + mean_q_d.transpose());
  // A fit can leave a gyro's white noise at (or near) 0, e.g. when bias instability dominates every scale
  // it kept. The residuals keep the fitted R; only the covariance uses R with its eigenvalues floored at
  // kRFloor of the largest. A smaller covariance can only raise chi^2, so the floor errs toward "misfit".
  constexpr double kRFloor = 1e-6;
  Eigen::MatrixXd R_cov = R;
  bool r_floored = false;
  {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(R);
    if (es.info() != Eigen::Success || !(es.eigenvalues()(g - 1) > 0.0)) {
      return FailedPreconditionError("adequacy: the white-noise matrix R has no positive eigenvalue");
    }
    const double floor = kRFloor * es.eigenvalues()(g - 1);
    if (!(es.eigenvalues()(0) > floor)) {
      const Eigen::VectorXd ev = es.eigenvalues().cwiseMax(floor);
      R_cov = es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
      R_cov = 0.5 * (R_cov + R_cov.transpose());
      r_floored = true;
    }
  }
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(Qm, R_cov);
  if (ges.info() != Eigen::Success) return FailedPreconditionError("adequacy: generalized eigenproblem failed");
  const Eigen::MatrixXd V = ges.eigenvectors();
  const Eigen::VectorXd lambda = ges.eigenvalues().cwiseMax(0.0);
  const Eigen::MatrixXd Qc = (R_cov * V) * lambda.asDiagonal() * (R_cov * V).transpose();  // PSD projection of Q

  AdequacyResult out;
  out.significance = options.significance;
  out.num_parameters = num_parameters;
  out.covariance =
      "exact estimator covariance (Isserlis/Wishart kernels c_R, c_Q, c_X of the " +
      std::string(AllanEstimatorName(set.estimator)) +
      " estimator) at the fitted R and Q (Q clipped to the PSD cone), across all pairs and scales";
  if (r_floored) {
    out.covariance += "; R is singular (a gyro's white noise was fitted at 0): its eigenvalues are floored at 1e-6 of the "
                      "largest for the covariance, which can only raise chi2";
  }
  for (Eigen::Index k = 0; k < K; ++k) out.tau_s.push_back(set.tau_s(static_cast<size_t>(k)));

  // Residuals in the original and the whitening basis.
  std::vector<Eigen::MatrixXd> resid(static_cast<size_t>(K));
  for (Eigen::Index k = 0; k < K; ++k) {
    const double md = static_cast<double>(set.m[static_cast<size_t>(k)]);
    Eigen::MatrixXd mean = R / md + Qm * (md / 3.0);
    for (int i = 0; i < static_cast<int>(terms.size()); ++i) mean(i, i) += ExtraTermsAllanVariance(terms[i], md * T, T);
    resid[static_cast<size_t>(k)] = set.ac[static_cast<size_t>(k)] - mean;
  }
  for (int i = 0; i < g; ++i) {
    for (int j = i; j < g; ++j) out.pairs.emplace_back(i, j);
  }
  // The same ratio in the original basis (gyro i's Allan variance with its terms over without them).
  auto LevelRatio = [&](int i, Eigen::Index k) {
    if (terms.empty()) return 1.0;
    const double md = static_cast<double>(set.m[static_cast<size_t>(k)]);
    const double base = R_cov(i, i) / md + Qc(i, i) * md / 3.0;
    const double extra = ExtraTermsAllanVariance(terms[static_cast<size_t>(i)], md * T, T);
    return base > 0.0 && extra > 0.0 ? 1.0 + extra / base : 1.0;
  };
  // rho_i(k) >= 1: the whitened model mean with the extra terms over the mean of R and Q alone.
  Eigen::MatrixXd term_ratio = Eigen::MatrixXd::Ones(g, K);
  if (!terms.empty()) {
    for (Eigen::Index k = 0; k < K; ++k) {
      const double md = static_cast<double>(set.m[static_cast<size_t>(k)]);
      Eigen::VectorXd t(g);
      for (int l = 0; l < g; ++l) t(l) = ExtraTermsAllanVariance(terms[static_cast<size_t>(l)], md * T, T);
      for (int i = 0; i < g; ++i) {
        const double base = 1.0 / md + lambda(i) * md / 3.0;
        const double extra = V.col(i).cwiseAbs2().dot(t);
        if (base > 0.0 && extra > 0.0) term_ratio(i, k) = 1.0 + extra / base;
      }
    }
  }
  const int P = static_cast<int>(out.pairs.size());
  out.z.resize(P, K);
  double chi2 = 0.0;
  int rank = 0;
  Eigen::VectorXd y(K);
  for (int p = 0; p < P; ++p) {
    const int i = out.pairs[p].first, j = out.pairs[p].second;
    const double alpha = i == j ? 1.0 : 0.5;
    const double beta = i == j ? lambda(i) * lambda(i) : 0.5 * lambda(i) * lambda(j);
    const double gamma = i == j ? lambda(i) : 0.25 * (lambda(i) + lambda(j));
    Eigen::MatrixXd sigma = alpha * km.c_r + beta * km.c_q + gamma * km.c_x;
    if (!terms.empty()) {
      // The kernels know R and Q only. An extra term raises the level of the Allan estimates, and the
      // variance of a quadratic form of Gaussian data scales as the square of its level (Wishart), so
      // each scale's row and column are scaled by sqrt(rho_i rho_j), rho_i(k) = whitened mean with the
      // terms over the mean without them. Exact when the terms' Allan shape is that of R and Q; an
      // approximation otherwise (it ignores the cross-pair correlations the terms add).
      Eigen::VectorXd s(K);
      for (Eigen::Index k = 0; k < K; ++k) {
        s(k) = std::sqrt(term_ratio(i, k) * term_ratio(j, k));
      }
      sigma = s.asDiagonal() * sigma * s.asDiagonal();
    }
    for (Eigen::Index k = 0; k < K; ++k) y(k) = (V.transpose() * resid[static_cast<size_t>(k)] * V)(i, j);
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(sigma);
    if (es.info() != Eigen::Success) return FailedPreconditionError("adequacy: eigen-decomposition failed");
    const double top = es.eigenvalues().maxCoeff();
    const Eigen::VectorXd proj = es.eigenvectors().transpose() * y;
    for (Eigen::Index k = 0; k < K; ++k) {
      const double ev = es.eigenvalues()(k);
      if (ev > 1e-10 * top && ev > 0.0) {
        chi2 += proj(k) * proj(k) / ev;
        ++rank;
      }
    }
    // Marginal standardization in the original basis.
    for (Eigen::Index k = 0; k < K; ++k) {
      const CovarianceKernel kern{km.c_r(k, k), km.c_q(k, k), km.c_x(k, k)};
      const double var = AllanEntryCovariance(kern, R_cov, Qc, i, j, i, j) * LevelRatio(i, k) * LevelRatio(j, k);
      out.z(p, k) = var > 0.0 ? resid[static_cast<size_t>(k)](i, j) / std::sqrt(var) : 0.0;
    }
  }
  out.chi2 = chi2;
  out.num_entries = rank;
  out.dof = std::max(1, rank - num_parameters);
  out.p_value = ChiSquareSurvival(chi2, out.dof);
  out.adequate = !(out.p_value < options.significance);
  out.se_inflation = out.adequate ? 1.0 : std::max(1.0, std::sqrt(chi2 / out.dof));

  out.gyro_mean_z2 = Eigen::VectorXd::Zero(g);
  out.scale_mean_z2 = Eigen::VectorXd::Zero(K);
  for (int p = 0; p < P; ++p) {
    const int i = out.pairs[p].first, j = out.pairs[p].second;
    if (i == j) out.gyro_mean_z2(i) = out.z.row(p).squaredNorm() / static_cast<double>(K);
    out.scale_mean_z2 += out.z.row(p).transpose().cwiseAbs2() / static_cast<double>(P);
  }
  out.worst_gyros = TopIndices(out.gyro_mean_z2, options.worst_count);
  out.worst_scales = TopIndices(out.scale_mean_z2, options.worst_count);

  // RRW bound from the scales at and beyond each gyro's Allan minimum.
  out.q_d_longest_tau_bound.assign(static_cast<size_t>(g), 0.0);
  out.rrw_exceeds_bound.assign(static_cast<size_t>(g), false);
  out.q_d_simultaneous_bound.assign(static_cast<size_t>(g), 0.0);
  for (int i = 0; i < g; ++i) {
    Eigen::Index kmin = 0;
    for (Eigen::Index k = 1; k < K; ++k) {
      if (set.ac[static_cast<size_t>(k)](i, i) < set.ac[static_cast<size_t>(kmin)](i, i)) kmin = k;
    }
    double bound = std::numeric_limits<double>::infinity(), simultaneous = bound;
    // One-sided 97.5 % at each scale, Bonferroni-corrected over the scales at and beyond the minimum.
    const double z_sim = std::sqrt(ChiSquareUpperQuantile(0.05 / static_cast<double>(K - kmin), 1.0));
    for (Eigen::Index k = kmin; k < K; ++k) {
      const double md = static_cast<double>(set.m[static_cast<size_t>(k)]);
      const CovarianceKernel kern{km.c_r(k, k), km.c_q(k, k), km.c_x(k, k)};
      const double sd =
          std::sqrt(std::max(AllanEntryCovariance(kern, R_cov, Qc, i, i, i, i), 0.0)) * LevelRatio(i, k);
      bound = std::min(bound, 3.0 * (std::max(set.ac[static_cast<size_t>(k)](i, i), 0.0) + 2.0 * sd) / md);
      simultaneous =
          std::min(simultaneous, 3.0 * (std::max(set.ac[static_cast<size_t>(k)](i, i), 0.0) + z_sim * sd) / md);
    }
    out.q_d_simultaneous_bound[static_cast<size_t>(i)] = simultaneous;
    out.q_d_longest_tau_bound[static_cast<size_t>(i)] = bound;
    out.rrw_exceeds_bound[static_cast<size_t>(i)] = Qm(i, i) > bound;
  }
  return out;
}

}  // namespace vgyro
