// The joint fit's GLS normal equations (fit_joint_internal.h): in the whitening basis G of the current
// weights (G R G' = I, G Q G' = diag(lambda)) the covariance of the Allan estimates is block diagonal
// over pairs, so H and b are accumulated pair by pair from K x K solves.

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fit_joint_internal.h"

namespace vgyro::joint_internal {

StatusOr<NormalEquations> BuildNormalEquations(const AllanCovarianceSet& set, const KernelMatrices& km,
                                               const Layout& lay, const Scales& sc, const ModelState& state) {
  const int g = lay.g;
  const Eigen::Index K = static_cast<Eigen::Index>(set.m.size());
  // Whitening basis from the normalized matrices: V' Rn V = I, V' Qn V = diag(lambda_n).
  Eigen::MatrixXd rn = state.r_d / sc.r, qn = state.q_d / sc.q;
  rn = 0.5 * (rn + rn.transpose());
  qn = 0.5 * (qn + qn.transpose());
  {
    // Keep R positive definite for the whitening (a full R can approach singularity).
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(rn, Eigen::EigenvaluesOnly);
    const double floor = 1e-10 * std::max(es.eigenvalues().maxCoeff(), 1e-300);
    if (es.eigenvalues()(0) < floor) rn += (floor - es.eigenvalues()(0)) * Eigen::MatrixXd::Identity(g, g);
  }
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(qn, rn);
  if (!rn.allFinite() || !qn.allFinite()) {
    return FailedPreconditionError("whitening: the current R or Q is not finite");
  }
  if (ges.info() != Eigen::Success) return FailedPreconditionError("whitening: generalized eigenproblem failed");
  // G = V' / sqrt(s_R): G R_d G' = I, G Q_d G' = lambda_n s_Q / s_R.
  const Eigen::MatrixXd G = ges.eigenvectors().transpose() / std::sqrt(sc.r);
  const Eigen::VectorXd lambda = (ges.eigenvalues() * (sc.q / sc.r)).cwiseMax(0.0);

  const int nf = static_cast<int>(lay.fam.size());
  const int T = 2 + nf;
  Eigen::MatrixXd U(K, T);
  for (Eigen::Index k = 0; k < K; ++k) {
    const double md = static_cast<double>(set.m[k]);
    U(k, 0) = 1.0 / md;
    U(k, 1) = md / 3.0;
    for (int f = 0; f < nf; ++f) U(k, 2 + f) = TermKernel(lay.fam[f], md, lay.gm_tc_samples);
  }
  std::vector<Eigen::MatrixXd> yt(static_cast<size_t>(K));
  for (Eigen::Index k = 0; k < K; ++k) yt[k] = G * set.ac[k] * G.transpose();

  // rho_i(k) >= 1: whitened component i's model mean with the current extra terms over its mean from R
  // and Q alone. The kernels c_R, c_Q, c_X know R and Q only; a term raises the level of the Allan
  // estimates, and the variance of a quadratic form of Gaussian data scales as the square of its level
  // (Wishart), so each pair's scale k is weighted with sd scaled by sqrt(rho_i rho_j) (the rule of
  // adequacy.cc). Without it the long scales, where a flicker floor or a ramp dominates, get the
  // precision of the white noise and random walk alone and pull Q. Exact when a term has the Allan shape
  // of R or Q, an approximation otherwise (it leaves out the cross-pair correlations the terms add).
  Eigen::MatrixXd level = Eigen::MatrixXd::Ones(g, K);
  if (state.e.size() > 0 && !state.e.isZero(0.0)) {
    Eigen::VectorXd t(g);
    const Eigen::MatrixXd g2 = G.cwiseAbs2();
    for (Eigen::Index k = 0; k < K; ++k) {
      const double md = static_cast<double>(set.m[k]);
      t.setZero();
      for (Eigen::Index f = 0; f < state.e.cols(); ++f) {
        if (state.e.col(f).isZero(0.0)) continue;
        t += state.e.col(f).cwiseMax(0.0) * TermKernel(static_cast<int>(f), md, state.gm_tc_samples);
      }
      const Eigen::VectorXd extra = g2 * t;
      for (int i = 0; i < g; ++i) {
        const double base = 1.0 / md + lambda(i) * md / 3.0;
        if (base > 0.0 && extra(i) > 0.0 && std::isfinite(extra(i))) level(i, k) = 1.0 + extra(i) / base;
      }
    }
  }
  const bool leveled = !(level.array() == 1.0).all();

  const int P = lay.n_pairs;
  // Per pair: S_p = U' S^-1 U (T x T), t_p = U' S^-1 y_p.
  Eigen::MatrixXd S_all(P, T * T), t_all(P, T);
  double zz = 0.0;
  Eigen::VectorXd y(K);
  for (int p = 0; p < P; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    double alpha, beta, gamma;
    if (i == j) {
      alpha = 1.0;
      beta = lambda(i) * lambda(i);
      gamma = lambda(i);
    } else {
      alpha = 0.5;
      beta = 0.5 * lambda(i) * lambda(j);
      gamma = 0.25 * (lambda(i) + lambda(j));
    }
    Eigen::MatrixXd Sigma = alpha * km.c_r + beta * km.c_q + gamma * km.c_x;
    if (leveled) {
      const Eigen::VectorXd sd = (level.row(i).array() * level.row(j).array()).sqrt().transpose();
      Sigma = sd.asDiagonal() * Sigma * sd.asDiagonal();
    }
    Eigen::LLT<Eigen::MatrixXd> llt(Sigma);
    if (llt.info() != Eigen::Success) {
      return FailedPreconditionError("whitening: the covariance of the Allan estimates is not positive definite");
    }
    for (Eigen::Index k = 0; k < K; ++k) y(k) = yt[k](i, j);
    const Eigen::MatrixXd wu = llt.matrixL().solve(U);
    const Eigen::VectorXd wy = llt.matrixL().solve(y);
    const Eigen::MatrixXd S = wu.transpose() * wu;
    for (int a = 0; a < T; ++a) {
      for (int b = 0; b < T; ++b) S_all(p, a * T + b) = S(a, b);
    }
    t_all.row(p) = (wu.transpose() * wy).transpose();
    zz += wy.squaredNorm();
  }
  // Coefficients a_{p,phi}: d (G E G')_ij / d phi, times the scale of phi.
  auto coef = [&](int i, int j, int k, int l) {
    return k == l ? G(i, k) * G(j, k) : G(i, k) * G(j, l) + G(i, l) * G(j, k);
  };
  std::vector<Eigen::MatrixXd> A(static_cast<size_t>(T));
  A[0].resize(P, lay.n_r());
  A[1].resize(P, lay.n_q());
  for (int f = 0; f < nf; ++f) A[2 + f].resize(P, g);
  for (int p = 0; p < P; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    for (int e = 0; e < lay.n_pairs; ++e) {
      const double c = coef(i, j, lay.pairs[e].first, lay.pairs[e].second);
      A[1](p, e) = sc.q * c;
      if (lay.full_r) A[0](p, e) = sc.r * c;
    }
    for (int k = 0; k < g; ++k) {
      const double c = G(i, k) * G(j, k);
      if (!lay.full_r) A[0](p, k) = sc.r * c;
      for (int f = 0; f < nf; ++f) A[2 + f](p, k) = sc.e[lay.fam[f]] * c;
    }
  }
  std::vector<int> offs = {0, lay.off_q()};
  for (int f = 0; f < nf; ++f) offs.push_back(lay.off_e() + f * g);
  const int n = lay.n_phi();
  Eigen::MatrixXd H(n, n);
  Eigen::VectorXd b(n);
  for (int a = 0; a < T; ++a) {
    b.segment(offs[a], A[a].cols()) = A[a].transpose() * t_all.col(a);
    for (int c = a; c < T; ++c) {
      const Eigen::MatrixXd blk = A[a].transpose() * S_all.col(a * T + c).asDiagonal() * A[c];
      H.block(offs[a], offs[c], A[a].cols(), A[c].cols()) = blk;
      if (c != a) H.block(offs[c], offs[a], A[c].cols(), A[a].cols()) = blk.transpose();
    }
  }
  NormalEquations ne;
  Eigen::LLT<Eigen::MatrixXd> llt(H);
  if (llt.info() != Eigen::Success) {
    // Rank-deficient design (e.g. an extra term indistinguishable from R or Q): a tiny ridge.
    const double ridge = 1e-10 * H.diagonal().cwiseAbs().maxCoeff();
    llt.compute(H + ridge * Eigen::MatrixXd::Identity(n, n));
    if (llt.info() != Eigen::Success) return FailedPreconditionError("the fit's normal matrix is singular");
    ne.ridge = true;
  }
  ne.uc = llt.matrixU();
  ne.w = llt.matrixU().transpose().solve(b);
  ne.constant = zz - ne.w.squaredNorm();
  return ne;
}

}  // namespace vgyro::joint_internal
