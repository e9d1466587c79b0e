// The reported Q of the joint fit (fit_joint_internal.h, fit.h JointFitResult::q_d): the GLS estimate
// with its unresolved eigen-directions at their posterior mean on the PSD cone, then its correlations
// shrunk toward 0 by the Ledoit-Wolf / Schaefer-Strimmer intensity.

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "fit_joint_internal.h"

namespace vgyro::joint_internal {

// E[x | x >= 0] for x ~ N(mu, sigma^2): mu + sigma phi(z) / Phi(z), z = mu / sigma (Mills ratio for z << 0).
double TruncatedNormalMean(double mu, double sigma) {
  if (!(sigma > 0.0)) return std::max(mu, 0.0);
  const double z = mu / sigma;
  if (z < -30.0) {
    const double a = -z;  // phi/Phi ~ a + 1/a - 2/a^3
    return sigma * (1.0 / a - 2.0 / (a * a * a));
  }
  const double phi = std::exp(-0.5 * z * z) / std::sqrt(2.0 * M_PI);
  const double Phi = 0.5 * std::erfc(-z / std::sqrt(2.0));
  return mu + sigma * phi / Phi;
}

// The unconstrained GLS estimate of Q (H^-1 b) and its covariance (pair order), physical units.
void GlsQ(const NormalEquations& ne, const Layout& lay, double q_scale, Eigen::MatrixXd* q_gls, Eigen::MatrixXd* cov_q) {
  const int g = lay.g;
  const Eigen::VectorXd phin = ne.phin_gls();
  q_gls->resize(g, g);
  for (int p = 0; p < lay.n_pairs; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    (*q_gls)(i, j) = (*q_gls)(j, i) = q_scale * phin(lay.off_q() + p);
  }
  *cov_q = q_scale * q_scale * ne.h_inverse_block(lay.off_q(), lay.n_pairs);
}

// The posterior-mean Q from the unconstrained GLS solution of the normal equations.
Eigen::MatrixXd LiftedQ(const NormalEquations& ne, const Layout& lay, double q_scale, const Eigen::MatrixXd& r,
                        int* lifted) {
  Eigen::MatrixXd q_gls, cov_q;
  GlsQ(ne, lay, q_scale, &q_gls, &cov_q);
  return PosteriorMeanQ(q_gls, cov_q, r, lay, lifted);
}

// Shrinkage intensity of Q's correlations toward 0 (target diag Q; Schaefer & Strimmer 2005, target
// "D", the Ledoit-Wolf rule in correlation units): alpha = sum_{i<j} Var(r_ij) / sum_{i<j} r_ij^2,
// r_ij = Q_ij / sqrt(Q_ii Q_jj), Var(r_ij) ~ Var(Q_ij) / (Q_ii Q_jj) from the GLS covariance; clipped
// to [0, 1]. The denominator (observed squares) estimates bias^2 + variance, so alpha is the
// estimated variance share of the off-diagonal entries: near 0 when the record resolves the
// correlations, large when it does not.
double CorrelationShrinkage(const Eigen::MatrixXd& q, const Eigen::MatrixXd& cov_q, const Layout& lay) {
  double var = 0.0, sq = 0.0;
  for (int p = 0; p < lay.n_pairs; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    if (i == j) continue;
    const double dd = q(i, i) * q(j, j);
    if (!(dd > 0.0)) return 0.0;
    var += cov_q(p, p) / dd;
    sq += q(i, j) * q(i, j) / dd;
  }
  if (!(sq > 0.0) || !std::isfinite(var)) return 0.0;
  return std::clamp(var / sq, 0.0, 1.0);
}

Eigen::MatrixXd PosteriorMeanQ(const Eigen::MatrixXd& q_gls, const Eigen::MatrixXd& cov_q, const Eigen::MatrixXd& r,
                               const Layout& lay, int* lifted) {
  const int g = lay.g;
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(0.5 * (q_gls + q_gls.transpose()), r);
  const Eigen::MatrixXd X = ges.eigenvectors();
  Eigen::VectorXd l = ges.eigenvalues();
  *lifted = 0;
  Eigen::VectorXd se(g);
  for (int k = 0; k < g; ++k) {
    Eigen::VectorXd a(lay.n_pairs);
    for (int p = 0; p < lay.n_pairs; ++p) {
      const int i = lay.pairs[p].first, j = lay.pairs[p].second;
      a(p) = (i == j ? 1.0 : 2.0) * X(i, k) * X(j, k);
    }
    se(k) = std::sqrt(std::max(0.0, a.dot(cov_q * a)));
  }
  for (int k = 0; k < g; ++k) {
    const double sk = se(k);
    const double post = TruncatedNormalMean(l(k), sk);
    if (l(k) < 2.0 * sk) ++*lifted;
    l(k) = post;
  }
  const Eigen::MatrixXd RX = r * X;
  return RX * l.asDiagonal() * RX.transpose();
}
void ReportQ(const ReweightContext& c, const Layout& lay, const Theta& th, const ModelState& st,
             const NormalEquations& ne, JointFitResult* out_io) {
  const JointFitOptions& options = c.options;
  const Scales& sc = c.sc;
  const int g = lay.g;
  JointFitResult& out = *out_io;
  out.r_d = 0.5 * (st.r_d + st.r_d.transpose());
  {
    const Eigen::MatrixXd q_fit = StateFromTheta(th, lay, sc).q_d;
    out.q_d_fit = 0.5 * (q_fit + q_fit.transpose());
  }
  out.q_d = out.q_d_fit;
  out.r_d_stderr = Eigen::MatrixXd::Zero(g, g);
  out.q_d_stderr = Eigen::MatrixXd::Zero(g, g);
  if (lay.factor()) {
    // The factor model is reported as fitted: Q = F F' + diag(D) exactly, positive definite (D > 0);
    // the structure is the regularization, so neither the lift nor the shrinkage applies.
    Eigen::VectorXd d;
    FactorFromTheta(th.lq.data(), lay, &out.factor_loadings_d, &d);
    out.factor_loadings_d *= std::sqrt(sc.q);
    out.specific_d = sc.q * d;
    if (options.lift_unresolved) {
      // A specific variance driven to ~0 (a Heywood case) would make Q nearly singular and put the OLC
      // weights on a combination whose drift the data do not show: each D_i is replaced by
      // E[D | D >= 0] under N(D_i, se_i^2), se_i the GLS standard error of Q_ii (unstructured).
      Eigen::MatrixXd q_gls, cov_q;
      GlsQ(ne, lay, sc.q, &q_gls, &cov_q);
      int lifted = 0;
      for (int i = 0; i < g; ++i) {
        int p = 0;
        while (lay.pairs[p] != std::make_pair(i, i)) ++p;
        const double se = std::sqrt(std::max(0.0, cov_q(p, p)));
        if (out.specific_d(i) < 2.0 * se) ++lifted;
        out.specific_d(i) = TruncatedNormalMean(out.specific_d(i), se);
      }
      out.q_unresolved_directions = lifted;
      out.q_d = out.factor_loadings_d * out.factor_loadings_d.transpose();
      out.q_d.diagonal() += out.specific_d;
      if (lifted > 0) {
        std::ostringstream os;
        os << lifted << " of " << g
           << " specific variances D_i of the factor Q are below 2 standard errors of Q_ii: reported at their "
              "posterior mean on D >= 0";
        out.notes.push_back(os.str());
      }
    }
    out.q_structure = "factor";
    out.factor_rank = lay.q_rank;
    return;
  }
  if (options.lift_unresolved) {
    int lifted = 0;
    out.q_d = LiftedQ(ne, lay, sc.q, out.r_d, &lifted);
    out.q_unresolved_directions = lifted;
    if (lifted > 0) {
      std::ostringstream os;
      os << lifted << " of " << g
         << " eigen-directions of Q are not resolved by the record (GLS eigenvalue < 2 standard errors): "
            "reported at their posterior mean on the PSD cone instead of 0";
      out.notes.push_back(os.str());
    }
  }
  if (options.shrink_correlations && g > 1) {
    Eigen::MatrixXd q_gls, cov_q;
    GlsQ(ne, lay, sc.q, &q_gls, &cov_q);
    const double alpha = CorrelationShrinkage(out.q_d, cov_q, lay);
    out.q_correlation_shrinkage = alpha;
    if (alpha > 0.0) {
      // A convex combination of two PSD matrices (the diagonals are unchanged).
      const Eigen::MatrixXd diag = out.q_d.diagonal().asDiagonal();
      out.q_d = (1.0 - alpha) * out.q_d + alpha * diag;
      if (alpha >= 0.01) {
        std::ostringstream os;
        os.precision(3);
        os << "Q's cross-correlations shrunk toward 0 by " << alpha
           << " (their estimated variance share; Ledoit-Wolf / Schaefer-Strimmer intensity)";
        out.notes.push_back(os.str());
      }
    }
  }
}

}  // namespace vgyro::joint_internal
