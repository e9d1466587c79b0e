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
#include "vgyro/models/simulator.h"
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
  if (term_replicates < -1 || term_replicates > 100000) {
    return InvalidArgumentError("adequacy: term_replicates must be -1 (automatic), 0 (off) or 1..100000");
  }
  if (max_replicate_bytes < 0) return InvalidArgumentError("adequacy: max_replicate_bytes must be >= 0");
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
    os << "; standard errors inflated by " << (covariance_replicates > 0 ? "sqrt(c chi2/dof)" : "sqrt(chi2/dof)")
       << " = " << se_inflation;
  }
  if (covariance_replicates > 0) {
    os << "; covariance scale with the extra terms c = " << covariance_scale << " +- " << covariance_scale_stderr
       << " (" << covariance_replicates << " simulated records)";
    if (adequate && se_inflation > 1.0) os << ", standard errors multiplied by sqrt(c) = " << se_inflation;
  }
  return os.str();
}

StatusOr<AdequacyResult> AssessAdequacy(const AllanCovarianceSet& set, const Eigen::MatrixXd& r_d,
                                        const Eigen::MatrixXd& mean_q_d, const std::vector<ExtraNoiseTerms>& terms,
                                        int num_parameters, const AdequacyOptions& options) {
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckSet(set, 1));
  return calib_internal::AssessAdequacyWithKernels(set, calib_internal::MakeKernelMatrices(set, false), r_d, mean_q_d,
                                                   terms, num_parameters, options);
}

namespace calib_internal {

StatusOr<AdequacyResult> AssessAdequacyWithKernels(const AllanCovarianceSet& set, const KernelMatrices& km,
                                                   const Eigen::MatrixXd& r_d, const Eigen::MatrixXd& mean_q_d,
                                                   const std::vector<ExtraNoiseTerms>& terms, int num_parameters,
                                                   const AdequacyOptions& options) {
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
  if (km.c_r.rows() != K) return InvalidArgumentError("adequacy: kernel matrices do not match the set's scales");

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
  std::vector<Eigen::MatrixXd> mean(static_cast<size_t>(K)), resid(static_cast<size_t>(K));
  for (Eigen::Index k = 0; k < K; ++k) {
    const double md = static_cast<double>(set.m[static_cast<size_t>(k)]);
    Eigen::MatrixXd& mk = mean[static_cast<size_t>(k)];
    mk = R / md + Qm * (md / 3.0);
    for (int i = 0; i < static_cast<int>(terms.size()); ++i) mk(i, i) += ExtraTermsAllanVariance(terms[i], md * T, T);
    resid[static_cast<size_t>(k)] = set.ac[static_cast<size_t>(k)] - mk;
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
  // Each pair's K x K block of W in the whitening basis, eigen-decomposed once: its eigenvectors and the
  // reciprocals of its eigenvalues above 1e-10 of the largest (0 for the numerical null space).
  std::vector<Eigen::MatrixXd> block_vectors(static_cast<size_t>(P));
  std::vector<Eigen::VectorXd> block_inverse(static_cast<size_t>(P));
  int rank = 0;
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
      // approximation otherwise (it ignores the cross-pair correlations the terms add), whose overall
      // scale is calibrated by simulation below.
      Eigen::VectorXd s(K);
      for (Eigen::Index k = 0; k < K; ++k) {
        s(k) = std::sqrt(term_ratio(i, k) * term_ratio(j, k));
      }
      sigma = s.asDiagonal() * sigma * s.asDiagonal();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(sigma);
    if (es.info() != Eigen::Success) return FailedPreconditionError("adequacy: eigen-decomposition failed");
    const double top = es.eigenvalues().maxCoeff();
    Eigen::VectorXd inv = Eigen::VectorXd::Zero(K);
    for (Eigen::Index k = 0; k < K; ++k) {
      const double ev = es.eigenvalues()(k);
      if (ev > 1e-10 * top && ev > 0.0) {
        inv(k) = 1.0 / ev;
        ++rank;
      }
    }
    block_vectors[static_cast<size_t>(p)] = es.eigenvectors();
    block_inverse[static_cast<size_t>(p)] = inv;
  }
  // e' W^+ e for a set of Allan covariance matrices (the record's, or a replicate's) at the fitted mean.
  auto statistic = [&](const std::vector<Eigen::MatrixXd>& ac) {
    std::vector<Eigen::MatrixXd> white(static_cast<size_t>(K));
    for (Eigen::Index k = 0; k < K; ++k) {
      white[static_cast<size_t>(k)] = V.transpose() * (ac[static_cast<size_t>(k)] - mean[static_cast<size_t>(k)]) * V;
    }
    double sum = 0.0;
    Eigen::VectorXd y(K);
    for (int p = 0; p < P; ++p) {
      const int i = out.pairs[p].first, j = out.pairs[p].second;
      for (Eigen::Index k = 0; k < K; ++k) y(k) = white[static_cast<size_t>(k)](i, j);
      const Eigen::VectorXd proj = block_vectors[static_cast<size_t>(p)].transpose() * y;
      sum += proj.cwiseAbs2().dot(block_inverse[static_cast<size_t>(p)]);
    }
    return sum;
  };
  const double chi2_raw = statistic(set.ac);

  // Calibration of W's scale with extra terms (header comment): B records simulated from the fitted model
  // with its terms, the statistic at the fitted model on each (no parameter fitted: nominal mean = rank).
  double scale = 1.0;
  const bool any_terms = std::any_of(terms.begin(), terms.end(), [](const ExtraNoiseTerms& t) { return t.any(); });
  if (any_terms && options.term_replicates != 0 && rank > 0) {
    const double bytes = 8.0 * static_cast<double>(g) * static_cast<double>(set.num_samples);
    auto model = ArrayNoiseModel::Create(T, R_cov * T, Qc / T);
    if (!set.segment_lengths.empty()) {
      out.covariance += "; with extra terms its scale is NOT calibrated by simulation (segment-pooled set)";
    } else if (bytes > static_cast<double>(options.max_replicate_bytes)) {
      out.covariance += "; with extra terms its scale is NOT calibrated by simulation (a simulated record would take " +
                        std::to_string(static_cast<std::int64_t>(bytes / 1048576.0)) +
                        " MiB, above AdequacyOptions::max_replicate_bytes)";
    } else if (!model.ok()) {
      out.covariance += "; with extra terms its scale is NOT calibrated by simulation (" +
                        std::string(model.status().message()) + ")";
    } else {
      const int replicates =
          options.term_replicates > 0
              ? options.term_replicates
              : std::clamp(static_cast<int>(std::ceil(2000.0 / static_cast<double>(rank))), 6, 40);
      Eigen::MatrixXd samples(g, set.num_samples);
      std::vector<double> stats;
      for (int b = 0; b < replicates; ++b) {
        SimulatorOptions so;
        so.seed = options.replicate_seed + static_cast<std::uint64_t>(b);
        so.extra_terms = terms;
        auto sim = ArraySimulator::Create(*model, so);
        if (!sim.ok()) break;
        sim->Generate(samples);
        auto rep = ComputeAllanCovariance(samples, T, InputKind::kRate, set.estimator, set.m);
        if (!rep.ok() || rep->ac.size() != set.ac.size()) break;
        const double st = statistic(rep->ac);
        if (!std::isfinite(st)) break;
        stats.push_back(st);
      }
      if (static_cast<int>(stats.size()) == replicates) {
        const double n_b = static_cast<double>(replicates);
        const double avg = std::accumulate(stats.begin(), stats.end(), 0.0) / n_b;
        double var = 0.0;
        for (double st : stats) var += (st - avg) * (st - avg);
        var /= std::max(1.0, n_b - 1.0);
        scale = avg / static_cast<double>(rank);
        out.covariance_scale = scale;
        out.covariance_scale_stderr = std::sqrt(var / n_b) / static_cast<double>(rank);
        out.covariance_replicates = replicates;
        std::ostringstream os;
        os.precision(3);
        os << "; with extra terms its scale is calibrated by simulation: c = " << scale << " +- "
           << out.covariance_scale_stderr << " (mean statistic over " << replicates
           << " records simulated from the fitted model with its terms, over rank W = " << rank
           << "); chi2 = e' W^+ e / c";
        out.covariance += os.str();
      } else {
        out.covariance += "; with extra terms its scale is NOT calibrated by simulation (a replicate failed)";
      }
    }
  }
  const double sqrt_scale = std::sqrt(scale);
  const double chi2 = chi2_raw / scale;
  out.z.resize(P, K);
  for (int p = 0; p < P; ++p) {
    const int i = out.pairs[p].first, j = out.pairs[p].second;
    // Marginal standardization in the original basis.
    for (Eigen::Index k = 0; k < K; ++k) {
      const CovarianceKernel kern{km.c_r(k, k), km.c_q(k, k), km.c_x(k, k)};
      const double var = AllanEntryCovariance(kern, R_cov, Qc, i, j, i, j) * LevelRatio(i, k) * LevelRatio(j, k);
      out.z(p, k) = var > 0.0 ? resid[static_cast<size_t>(k)](i, j) / (std::sqrt(var) * sqrt_scale) : 0.0;
    }
  }
  out.chi2 = chi2;
  out.chi2_uncalibrated = chi2_raw;
  out.num_entries = rank;
  out.dof = std::max(1, rank - num_parameters);
  out.p_value = ChiSquareSurvival(chi2, out.dof);
  out.adequate = !(out.p_value < options.significance);
  out.se_inflation = out.adequate ? std::max(1.0, sqrt_scale) : std::max(1.0, std::sqrt(scale * chi2 / out.dof));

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
          std::sqrt(std::max(AllanEntryCovariance(kern, R_cov, Qc, i, i, i, i), 0.0)) * LevelRatio(i, k) * sqrt_scale;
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

}  // namespace calib_internal

}  // namespace vgyro
