// The joint fit (fit.h). Notation: g gyros, K scales, P = g(g+1)/2 pairs, per-sample units.
// phi = the linear model parameters [R entries | Q entries | 3 q_k^2/T^2 | 2 ln2/pi B_k^2] scaled by
// s (phi = s .* phin); theta = the Ceres parameters (log R diagonal or Cholesky of R, Cholesky of Q,
// extra terms with lower bound 0). In the whitening basis G (G R G' = I, G Q G' = Lambda) the
// covariance of the estimates is block diagonal over pairs, so the GLS normal equations
// H = B'B, b = B'z are accumulated pair by pair from K x K solves; Ceres then minimizes
// |Uc phin(theta) - w|^2 with H = Uc'Uc, w = Uc^-T b, which equals the whitened residual sum of
// squares up to a constant.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <ceres/ceres.h>

#include "fit_internal.h"
#include "vgyro/calib/fit.h"

namespace vgyro {
namespace {

using calib_internal::KernelMatrices;
constexpr double kBiasInstabilityFactor = 0.44127218759708;  // 2 ln2 / pi

struct Layout {
  int g = 0;
  bool full_r = false;
  bool extra = false;
  int n_pairs = 0;           // g(g+1)/2
  std::vector<std::pair<int, int>> pairs;  // (i, j), i <= j, row order
  int n_r() const { return full_r ? n_pairs : g; }
  int n_q() const { return n_pairs; }
  int n_e() const { return extra ? 2 * g : 0; }
  int n_phi() const { return n_r() + n_q() + n_e(); }
  int off_q() const { return n_r(); }
  int off_e() const { return n_r() + n_q(); }
};

Layout MakeLayout(int g, bool full_r, bool extra) {
  Layout l;
  l.g = g;
  l.full_r = full_r;
  l.extra = extra;
  for (int i = 0; i < g; ++i) {
    for (int j = i; j < g; ++j) l.pairs.emplace_back(i, j);
  }
  l.n_pairs = static_cast<int>(l.pairs.size());
  return l;
}

// Cholesky parameters: lower-triangular L stored by rows (a, b <= a), index a(a+1)/2 + b.
int TriIndex(int a, int b) { return a * (a + 1) / 2 + b; }

Eigen::MatrixXd TriToMatrix(const double* x, int g) {
  Eigen::MatrixXd L = Eigen::MatrixXd::Zero(g, g);
  for (int a = 0; a < g; ++a) {
    for (int b = 0; b <= a; ++b) L(a, b) = x[TriIndex(a, b)];
  }
  return L;
}

// vech(L L') in pair order and its Jacobian d vech / d tri (n_pairs x n_pairs).
void CholeskyMap(const double* x, const Layout& lay, double* out, double* jac /* row-major, may be null */) {
  const int g = lay.g;
  const Eigen::MatrixXd L = TriToMatrix(x, g);
  const int n = lay.n_pairs;
  if (jac != nullptr) std::fill(jac, jac + static_cast<size_t>(n) * n, 0.0);
  for (int p = 0; p < n; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    double s = 0.0;
    for (int k = 0; k <= std::min(i, j); ++k) s += L(i, k) * L(j, k);
    out[p] = s;
    if (jac != nullptr) {
      // d(sum_k L_ik L_jk)/dL_ab = delta_ia L_jb + delta_ja L_ib
      for (int b = 0; b <= i; ++b) jac[p * n + TriIndex(i, b)] += L(j, b);
      for (int b = 0; b <= j; ++b) jac[p * n + TriIndex(j, b)] += L(i, b);
    }
  }
}

// The Ceres residual r = Uc phin(theta) - w.
class NormalEquationCost : public ceres::CostFunction {
 public:
  NormalEquationCost(const Layout& lay, const Eigen::MatrixXd& uc, const Eigen::VectorXd& w)
      : lay_(lay), uc_(uc), w_(w) {
    set_num_residuals(lay.n_phi());
    mutable_parameter_block_sizes()->push_back(lay.n_q());
    mutable_parameter_block_sizes()->push_back(lay.n_r());
    if (lay.extra) mutable_parameter_block_sizes()->push_back(lay.n_e());
  }

  // phin and its Jacobian (n_phi x n_theta, blocks in parameter-block order).
  void Map(double const* const* params, Eigen::VectorXd* phin, Eigen::MatrixXd* dphi) const {
    const int nr = lay_.n_r(), nq = lay_.n_q(), ne = lay_.n_e();
    phin->resize(lay_.n_phi());
    if (dphi != nullptr) dphi->setZero(lay_.n_phi(), nq + nr + ne);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jq(nq, nq);
    CholeskyMap(params[0], lay_, phin->data() + lay_.off_q(), dphi ? jq.data() : nullptr);
    if (dphi != nullptr) dphi->block(lay_.off_q(), 0, nq, nq) = jq;
    if (lay_.full_r) {
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jr(nr, nr);
      CholeskyMap(params[1], lay_, phin->data(), dphi ? jr.data() : nullptr);
      if (dphi != nullptr) dphi->block(0, nq, nr, nr) = jr;
    } else {
      for (int i = 0; i < nr; ++i) {
        (*phin)(i) = std::exp(params[1][i]);
        if (dphi != nullptr) (*dphi)(i, nq + i) = (*phin)(i);
      }
    }
    for (int e = 0; e < ne; ++e) {
      (*phin)(lay_.off_e() + e) = params[2][e];
      if (dphi != nullptr) (*dphi)(lay_.off_e() + e, nq + nr + e) = 1.0;
    }
  }

  bool Evaluate(double const* const* params, double* residuals, double** jacobians) const override {
    Eigen::VectorXd phin;
    Eigen::MatrixXd dphi;
    Map(params, &phin, jacobians != nullptr ? &dphi : nullptr);
    if (!phin.allFinite()) return false;
    Eigen::Map<Eigen::VectorXd>(residuals, lay_.n_phi()) = uc_ * phin - w_;
    if (jacobians != nullptr) {
      // J = Uc dphi; dphi is sparse (a Cholesky-map row has at most i + j + 2 entries), so the product
      // is accumulated column by column over its nonzeros (O(n^2 g) instead of O(n^3)).
      Eigen::MatrixXd J = Eigen::MatrixXd::Zero(uc_.rows(), dphi.cols());
      for (Eigen::Index t = 0; t < dphi.cols(); ++t) {
        for (Eigen::Index p = 0; p < dphi.rows(); ++p) {
          const double v = dphi(p, t);
          if (v != 0.0) J.col(t) += v * uc_.col(p);
        }
      }
      const int sizes[3] = {lay_.n_q(), lay_.n_r(), lay_.n_e()};
      int col = 0;
      for (int b = 0; b < (lay_.extra ? 3 : 2); ++b) {
        if (jacobians[b] != nullptr) {
          Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
              jacobians[b], lay_.n_phi(), sizes[b]) = J.middleCols(col, sizes[b]);
        }
        col += sizes[b];
      }
    }
    return true;
  }

 private:
  Layout lay_;
  Eigen::MatrixXd uc_;
  Eigen::VectorXd w_;
};

// Current estimate in physical per-sample units.
struct ModelState {
  Eigen::MatrixXd r_d, q_d;
  Eigen::VectorXd eq, eb;  // 3 q^2/T^2 and 2ln2/pi B^2 per gyro, (rad/s)^2
};

Eigen::MatrixXd ModelMean(const ModelState& s, std::int64_t m) {
  const double md = static_cast<double>(m);
  Eigen::MatrixXd M = s.r_d / md + s.q_d * (md / 3.0);
  if (s.eq.size() > 0) M.diagonal() += s.eq / (md * md) + s.eb;
  return M;
}

struct NormalEquations {
  Eigen::MatrixXd uc;   // upper Cholesky factor of H (normalized parameters)
  Eigen::VectorXd w;
  double constant = 0.0;  // chi^2 = |Uc phin - w|^2 + constant
  bool ridge = false;
  // The unconstrained GLS solution H^-1 b (normalized parameters) and its covariance H^-1.
  Eigen::VectorXd phin_gls() const { return uc.triangularView<Eigen::Upper>().solve(w); }
  Eigen::MatrixXd h_inverse() const {
    const Eigen::MatrixXd ui =
        uc.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(uc.rows(), uc.cols()));
    return ui * ui.transpose();
  }
};

// Scales phi = s .* phin.
struct Scales {
  double r = 1.0, q = 1.0, eq = 1.0, eb = 1.0;
};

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
  if (ges.info() != Eigen::Success) return FailedPreconditionError("whitening: generalized eigenproblem failed");
  // G = V' / sqrt(s_R): G R_d G' = I, G Q_d G' = lambda_n s_Q / s_R.
  const Eigen::MatrixXd G = ges.eigenvectors().transpose() / std::sqrt(sc.r);
  const Eigen::VectorXd lambda = (ges.eigenvalues() * (sc.q / sc.r)).cwiseMax(0.0);

  const int T = lay.extra ? 4 : 2;
  Eigen::MatrixXd U(K, T);
  for (Eigen::Index k = 0; k < K; ++k) {
    const double md = static_cast<double>(set.m[k]);
    U(k, 0) = 1.0 / md;
    U(k, 1) = md / 3.0;
    if (lay.extra) {
      U(k, 2) = 1.0 / (md * md);
      U(k, 3) = 1.0;
    }
  }
  std::vector<Eigen::MatrixXd> yt(static_cast<size_t>(K));
  for (Eigen::Index k = 0; k < K; ++k) yt[k] = G * set.ac[k] * G.transpose();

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
    const Eigen::MatrixXd Sigma = alpha * km.c_r + beta * km.c_q + gamma * km.c_x;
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
  if (lay.extra) {
    A[2].resize(P, g);
    A[3].resize(P, g);
  }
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
      if (lay.extra) {
        A[2](p, k) = sc.eq * c;
        A[3](p, k) = sc.eb * c;
      }
    }
  }
  const int offs[4] = {0, lay.off_q(), lay.off_e(), lay.off_e() + g};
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

// Ceres parameter blocks.
struct Theta {
  std::vector<double> lq, r, e;
};

ModelState StateFromTheta(const Theta& th, const Layout& lay, const Scales& sc) {
  ModelState s;
  const int g = lay.g;
  const Eigen::MatrixXd Lq = TriToMatrix(th.lq.data(), g);
  s.q_d = sc.q * Lq * Lq.transpose();
  if (lay.full_r) {
    const Eigen::MatrixXd Lr = TriToMatrix(th.r.data(), g);
    s.r_d = sc.r * Lr * Lr.transpose();
  } else {
    s.r_d = Eigen::MatrixXd::Zero(g, g);
    for (int i = 0; i < g; ++i) s.r_d(i, i) = sc.r * std::exp(th.r[i]);
  }
  if (lay.extra) {
    s.eq.resize(g);
    s.eb.resize(g);
    for (int i = 0; i < g; ++i) {
      s.eq(i) = sc.eq * std::max(0.0, th.e[i]);
      s.eb(i) = sc.eb * std::max(0.0, th.e[g + i]);
    }
  }
  return s;
}

std::vector<double> MatrixToTri(const Eigen::MatrixXd& L) {
  const int g = static_cast<int>(L.rows());
  std::vector<double> x(static_cast<size_t>(g * (g + 1) / 2));
  for (int a = 0; a < g; ++a) {
    for (int b = 0; b <= a; ++b) x[TriIndex(a, b)] = L(a, b);
  }
  return x;
}

// Symmetric projection onto {eigenvalues >= floor}.
Eigen::MatrixXd ClipEigenvalues(const Eigen::MatrixXd& M, double floor) {
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (M + M.transpose()));
  const Eigen::VectorXd ev = es.eigenvalues().cwiseMax(floor);
  return es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
}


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

// The posterior mean of Q under a flat prior on the PSD cone, eigen-direction by eigen-direction:
// q_gls is the unconstrained GLS estimate with covariance cov_q (pair order), r the fitted R. In the
// basis X (X' R X = I, X' q_gls X = diag(l)) each eigenvalue l_k has standard error s_k (first order,
// d l_k = u_k' dQ u_k); it is replaced by E[l | l >= 0] under N(l_k, s_k^2). Resolved directions
// (l_k >> s_k) keep l_k; unresolved ones get about 0.8 s_k instead of 0 (a singular Q would put all
// the OLC weight on a direction whose drift the data does not show).
Eigen::MatrixXd PosteriorMeanQ(const Eigen::MatrixXd& q_gls, const Eigen::MatrixXd& cov_q, const Eigen::MatrixXd& r,
                               const Layout& lay, int* lifted);

// The unconstrained GLS estimate of Q (H^-1 b) and its covariance (pair order), physical units.
void GlsQ(const NormalEquations& ne, const Layout& lay, double q_scale, Eigen::MatrixXd* q_gls, Eigen::MatrixXd* cov_q) {
  const int g = lay.g;
  const Eigen::VectorXd phin = ne.phin_gls();
  const Eigen::MatrixXd hinv = ne.h_inverse();
  q_gls->resize(g, g);
  for (int p = 0; p < lay.n_pairs; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    (*q_gls)(i, j) = (*q_gls)(j, i) = q_scale * phin(lay.off_q() + p);
  }
  *cov_q = q_scale * q_scale * hinv.block(lay.off_q(), lay.off_q(), lay.n_pairs, lay.n_pairs);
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

struct SolveOutcome {
  bool ok = false;
  int iterations = 0;
  double initial_cost = 0.0, final_cost = 0.0;
  std::string message;
};

void SetupProblem(ceres::Problem* problem, const Layout& lay, Theta* th, const NormalEquations& ne) {
  auto* cost = new NormalEquationCost(lay, ne.uc, ne.w);
  std::vector<double*> blocks = {th->lq.data(), th->r.data()};
  if (lay.extra) blocks.push_back(th->e.data());
  problem->AddResidualBlock(cost, nullptr, blocks);
  if (lay.extra) {
    for (int e = 0; e < lay.n_e(); ++e) problem->SetParameterLowerBound(th->e.data(), e, 0.0);
  }
}

// Stops the solver once a step lowers chi^2 = 2 cost + constant by less than chi2_tolerance: on the
// boundary of the PSD cone (a rank-deficient Cholesky factor) Levenberg-Marquardt converges only
// sublinearly, and changes of chi^2 far below 1 are statistically meaningless.
class Chi2Callback : public ceres::IterationCallback {
 public:
  explicit Chi2Callback(double chi2_tolerance) : tol_(chi2_tolerance) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (s.iteration > 0 && s.step_is_successful && 2.0 * std::abs(s.cost_change) < tol_) {
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }

 private:
  double tol_;
};

SolveOutcome Solve(ceres::Problem* problem, int max_iterations, double chi2_tolerance = 0.0) {
  ceres::Solver::Options opt;
  Chi2Callback callback(chi2_tolerance);
  if (chi2_tolerance > 0.0) opt.callbacks.push_back(&callback);
  opt.linear_solver_type = ceres::DENSE_QR;
  opt.num_threads = 1;
  opt.max_num_iterations = max_iterations;
  opt.function_tolerance = 1e-12;
  opt.gradient_tolerance = 1e-14;
  opt.parameter_tolerance = 1e-12;
  opt.logging_type = ceres::SILENT;
  opt.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary s;
  ceres::Solve(opt, problem, &s);
  SolveOutcome out;
  out.ok = s.IsSolutionUsable();
  out.iterations = static_cast<int>(s.iterations.size());
  out.initial_cost = s.initial_cost;
  out.final_cost = s.final_cost;
  out.message = s.message;
  return out;
}

double RelativeChange(const AllanCovarianceSet& set, const ModelState& a, const ModelState& b) {
  double worst = 0.0;
  for (std::int64_t m : set.m) {
    const Eigen::MatrixXd ma = ModelMean(a, m), mb = ModelMean(b, m);
    worst = std::max(worst, (mb - ma).norm() / std::max(ma.norm(), 1e-300));
  }
  return worst;
}

}  // namespace

const char* FitTerminationName(FitTermination t) {
  switch (t) {
    case FitTermination::kConverged: return "converged";
    case FitTermination::kMaxReweightings: return "max_reweightings";
    case FitTermination::kSolverFailure: return "solver_failure";
  }
  return "unknown";
}

Status JointFitOptions::Validate() const {
  if (max_reweightings < 1) return InvalidArgumentError("max_reweightings must be >= 1");
  if (!(reweight_tolerance > 0.0)) return InvalidArgumentError("reweight_tolerance must be > 0");
  if (max_solver_iterations < 1) return InvalidArgumentError("max_solver_iterations must be >= 1");
  if (!(psd_floor_fraction > 0.0) || psd_floor_fraction >= 1.0) {
    return InvalidArgumentError("psd_floor_fraction must be in (0, 1)");
  }
  if (!(chi2_tolerance >= 0.0)) return InvalidArgumentError("chi2_tolerance must be >= 0");
  if (!(support_sigmas > 0.0)) return InvalidArgumentError("support_sigmas must be > 0");
  return paper.Validate();
}

std::string FitSummary::BriefReport() const {
  std::ostringstream os;
  os.precision(4);
  os << method << " fit: " << FitTerminationName(termination);
  if (method == "joint") {
    os << " after " << reweightings << " reweightings (last relative change " << last_relative_change << "), "
       << solver_iterations << " solver iterations";
  }
  os << ", chi2/dof = " << chi2_per_dof << " (" << num_residuals << " residuals, " << num_parameters
     << " parameters)";
  if (!q_is_psd) os << ", Q NOT positive semidefinite";
  os << ", " << fit_time_s << " s";
  if (!message.empty()) os << "; " << message;
  return os.str();
}

bool FitSummary::IsSolutionUsable() const {
  return termination != FitTermination::kSolverFailure && std::isfinite(chi2) && std::isfinite(final_cost);
}

StatusOr<Eigen::VectorXd> OlcWeights(const Eigen::MatrixXd& q, IndefiniteMatrix indefinite) {
  MinimumDriftOptions options;  // the library's one rule (vgyro/models/min_drift_weights.h)
  options.indefinite = indefinite;
  VGYRO_ASSIGN_OR_RETURN(MinimumDrift md, MinimumDriftWeights(q, options));
  return std::move(md.weights);
}

StatusOr<double> DriftEfficiency(const Eigen::MatrixXd& q_hat, const Eigen::MatrixXd& q_true) {
  VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd c_hat, OlcWeights(q_hat, IndefiniteMatrix::kAllow));
  VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd c_opt, OlcWeights(q_true));
  const double best = c_opt.dot(q_true * c_opt);
  const double got = c_hat.dot(q_true * c_hat);
  if (!(got > 0.0)) return FailedPreconditionError("drift efficiency: c' Q c is not positive");
  return best / got;
}

StatusOr<JointFitResult> FitJoint(const AllanCovarianceSet& set, const JointFitOptions& options,
                                  const PaperFitResult* init) {
  const auto t0 = std::chrono::steady_clock::now();
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int g = set.num_gyros();
  const Layout lay0 = MakeLayout(g, options.full_r, false);
  const size_t min_scales = static_cast<size_t>(options.extra_terms ? 5 : 3);
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckSet(set, min_scales));
  VGYRO_RETURN_IF_ERROR(calib_internal::CheckDegenerate(set));
  auto name = [&](int i) {
    return i < static_cast<int>(set.gyro_names.size()) ? set.gyro_names[i] : "g" + std::to_string(i);
  };

  JointFitResult out;
  if (init != nullptr) {
    out.initial = *init;
  } else {
    VGYRO_ASSIGN_OR_RETURN(out.initial, FitPaper(set, options.paper));
  }
  const PaperFitResult& pf = out.initial;
  if (static_cast<int>(pf.gyros.size()) != g) return InvalidArgumentError("initial fit has the wrong size");
  const KernelMatrices km = calib_internal::MakeKernelMatrices(set, false);

  // Initial point: the paper fit projected onto the PSD cone.
  ModelState st;
  st.r_d = Eigen::MatrixXd::Zero(g, g);
  for (int i = 0; i < g; ++i) {
    double r = pf.r_d(i, i);
    if (!(r > 0.0)) r = set.ac.front()(i, i) * static_cast<double>(set.m.front());  // AV ~ R/m at the shortest scale
    st.r_d(i, i) = std::max(r, 1e-300);
  }
  Scales sc;
  sc.r = st.r_d.diagonal().mean();
  if (options.full_r) {
    Eigen::MatrixXd r0 = st.r_d;
    const double m1 = static_cast<double>(set.m.front());
    for (int i = 0; i < g; ++i) {
      for (int j = 0; j < g; ++j) {
        if (i != j) r0(i, j) = m1 * set.ac.front()(i, j);
      }
    }
    st.r_d = ClipEigenvalues(r0, options.psd_floor_fraction * sc.r);
  }
  {
    Eigen::MatrixXd q0 = 0.5 * (pf.q_d + pf.q_d.transpose());
    double qscale = 0.0;
    for (int i = 0; i < g; ++i) qscale += std::max(q0(i, i), 0.0);
    qscale /= g;
    if (!(qscale > 0.0)) {
      for (int i = 0; i < g; ++i) qscale += pf.gyros[i].q_d_upper_bound;
      qscale = std::max(0.1 * qscale / g, 1e-300);
    }
    for (int i = 0; i < g; ++i) {
      if (!(q0(i, i) > 0.0)) q0(i, i) = std::max(pf.gyros[i].q_d_upper_bound * 0.1, qscale * 1e-3);
    }
    st.q_d = ClipEigenvalues(q0, options.psd_floor_fraction * qscale);
    sc.q = st.q_d.diagonal().mean();
  }
  {
    // Scales of the extra terms: quantization comparable to R at m = 1, bias instability to the AV minimum.
    sc.eq = sc.r;
    double av_min = 0.0;
    for (int i = 0; i < g; ++i) {
      double mn = set.ac.front()(i, i);
      for (const auto& a : set.ac) mn = std::min(mn, a(i, i));
      av_min += std::max(mn, 0.0);
    }
    sc.eb = std::max(av_min / g, 1e-300 * sc.r);
  }

  Theta th;
  {
    Eigen::LLT<Eigen::MatrixXd> lq(st.q_d / sc.q);
    if (lq.info() != Eigen::Success) return InternalError("initial Q is not positive definite after projection");
    th.lq = MatrixToTri(lq.matrixL());
    if (options.full_r) {
      Eigen::LLT<Eigen::MatrixXd> lr(st.r_d / sc.r);
      if (lr.info() != Eigen::Success) return InternalError("initial R is not positive definite after projection");
      th.r = MatrixToTri(lr.matrixL());
    } else {
      for (int i = 0; i < g; ++i) th.r.push_back(std::log(st.r_d(i, i) / sc.r));
    }
    th.e.assign(static_cast<size_t>(2 * g), 0.0);
  }

  FitSummary& sum = out.summary;
  sum.method = "joint";
  sum.termination = FitTermination::kMaxReweightings;
  // Stage 1 without extra terms; stage 2 (option) adds them, starting from stage 1.
  const int stages = options.extra_terms ? 2 : 1;
  NormalEquations ne;
  Layout lay = lay0;
  for (int stage = 0; stage < stages; ++stage) {
    lay = MakeLayout(g, options.full_r, stage == 1);
    if (stage == 1) {
      st.eq = Eigen::VectorXd::Zero(g);
      st.eb = Eigen::VectorXd::Zero(g);
    }
    sum.termination = FitTermination::kMaxReweightings;
    for (int it = 0; it < options.max_reweightings; ++it) {
      VGYRO_ASSIGN_OR_RETURN(ne, BuildNormalEquations(set, km, lay, sc, st));
      ceres::Problem problem;
      SetupProblem(&problem, lay, &th, ne);
      const SolveOutcome so = Solve(&problem, std::min(options.max_solver_iterations, options.reweighting_solver_iterations),
                                    options.chi2_tolerance);
      ++sum.reweightings;
      sum.solver_iterations += so.iterations;
      sum.initial_cost = so.initial_cost;
      sum.final_cost = so.final_cost;
      if (!so.ok) {
        sum.termination = FitTermination::kSolverFailure;
        sum.message = so.message;
        break;
      }
      ModelState next = StateFromTheta(th, lay, sc);
      if (options.lift_unresolved && options.lifted_weights) {
        // The next reweighting's weights use the lifted Q (positive definite, consistent with what the
        // data resolves), averaged with the previous state so that the iteration cannot cycle.
        int lifted = 0;
        const Eigen::MatrixXd ql = LiftedQ(ne, lay, sc.q, next.r_d, &lifted);
        next.q_d = it == 0 ? ql : options.lifted_weights_damping * st.q_d + (1.0 - options.lifted_weights_damping) * ql;
      }
      sum.last_relative_change = RelativeChange(set, st, next);
      st = next;
      if (sum.last_relative_change < options.reweight_tolerance) {
        sum.termination = FitTermination::kConverged;
        break;
      }
    }
    if (sum.termination == FitTermination::kSolverFailure) break;
  }
  if (ne.ridge) out.notes.push_back("the fit's design is nearly rank deficient: a tiny ridge was used");

  // Final chi^2 under the final weights, the parameter covariance, and (extra terms) the nested test.
  VGYRO_ASSIGN_OR_RETURN(ne, BuildNormalEquations(set, km, lay, sc, st));
  ceres::Problem problem;
  SetupProblem(&problem, lay, &th, ne);
  if (sum.termination != FitTermination::kSolverFailure) {
    // The full solve under the final weights (the reweightings' solves are capped).
    const SolveOutcome so = Solve(&problem, options.max_solver_iterations, options.chi2_tolerance);
    sum.solver_iterations += so.iterations;
    sum.initial_cost = so.initial_cost;
    if (!so.ok) {
      sum.termination = FitTermination::kSolverFailure;
      sum.message = so.message;
    } else {
      st.r_d = StateFromTheta(th, lay, sc).r_d;
      if (lay.extra) {
        const ModelState fin = StateFromTheta(th, lay, sc);
        st.eq = fin.eq;
        st.eb = fin.eb;
      }
    }
  }
  {
    ceres::Problem::EvaluateOptions eo;
    double cost = 0.0;
    problem.Evaluate(eo, &cost, nullptr, nullptr, nullptr);
    sum.final_cost = cost;
    sum.chi2 = 2.0 * cost + ne.constant;
  }
  const int P = lay.n_pairs;
  sum.num_residuals = P * static_cast<int>(set.m.size());
  sum.num_parameters = lay.n_phi();
  const int dof = std::max(1, sum.num_residuals - sum.num_parameters);
  sum.chi2_per_dof = sum.chi2 / dof;

  out.r_d = 0.5 * (st.r_d + st.r_d.transpose());
  {
    const Eigen::MatrixXd q_fit = StateFromTheta(th, lay, sc).q_d;
    out.q_d_fit = 0.5 * (q_fit + q_fit.transpose());
  }
  out.q_d = out.q_d_fit;
  out.r_d_stderr = Eigen::MatrixXd::Zero(g, g);
  out.q_d_stderr = Eigen::MatrixXd::Zero(g, g);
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

  // Covariance of phi (physical units): ceres::Covariance on theta, delta method through the map.
  const int n = lay.n_phi();
  Eigen::MatrixXd cov_phi;
  if (options.compute_standard_errors && sum.IsSolutionUsable()) {
    ceres::Covariance::Options co;
    co.algorithm_type = ceres::DENSE_SVD;
    co.null_space_rank = -1;
    co.min_reciprocal_condition_number = 1e-14;
    co.num_threads = 1;
    ceres::Covariance cov(co);
    std::vector<const double*> blocks = {th.lq.data(), th.r.data()};
    if (lay.extra) blocks.push_back(th.e.data());
    Eigen::MatrixXd cov_theta(n, n);
    bool have = cov.Compute(blocks, &problem);
    if (have) {
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> ct(n, n);
      have = cov.GetCovarianceMatrix(blocks, ct.data());
      cov_theta = ct;
    }
    NormalEquationCost map(lay, ne.uc, ne.w);
    std::vector<const double*> pb = blocks;
    Eigen::VectorXd phin;
    Eigen::MatrixXd dphi;
    map.Map(pb.data(), &phin, &dphi);
    // The delta method is exact when the map is invertible at the solution; on the boundary of the
    // PSD cone (a singular Cholesky factor) it would report zero error in the boundary direction, so
    // the linear GLS covariance H^-1 is used there instead (both equal H^-1 in the regular case).
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(dphi);
    const double cond = svd.singularValues()(n - 1) / std::max(svd.singularValues()(0), 1e-300);
    Eigen::MatrixXd cov_n;
    if (have && cond > 1e-6) {
      cov_n = dphi * cov_theta * dphi.transpose();
    } else {
      const Eigen::MatrixXd ui = ne.uc.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(n, n));
      cov_n = ui * ui.transpose();
      out.notes.push_back("standard errors from the linearized fit (the solution is on the PSD boundary)");
    }
    Eigen::VectorXd s(n);
    s.head(lay.n_r()).setConstant(sc.r);
    s.segment(lay.off_q(), lay.n_q()).setConstant(sc.q);
    if (lay.extra) {
      s.segment(lay.off_e(), g).setConstant(sc.eq);
      s.segment(lay.off_e() + g, g).setConstant(sc.eb);
    }
    cov_phi = s.asDiagonal() * cov_n * s.asDiagonal();
    out.standard_errors_available = cov_phi.allFinite();
  }
  auto sd = [&](int idx) { return std::sqrt(std::max(0.0, cov_phi(idx, idx))); };
  if (out.standard_errors_available) {
    for (int p = 0; p < P; ++p) {
      const int i = lay.pairs[p].first, j = lay.pairs[p].second;
      out.q_d_stderr(i, j) = out.q_d_stderr(j, i) = sd(lay.off_q() + p);
      if (lay.full_r) out.r_d_stderr(i, j) = out.r_d_stderr(j, i) = sd(p);
    }
    if (!lay.full_r) {
      for (int i = 0; i < g; ++i) out.r_d_stderr(i, i) = sd(i);
    }
  }

  // OLC drift and its standard error: d(1/(1'Q^-1 1))/dQ_kl = c_k c_l (2 c_k c_l for a k < l entry).
  auto c = OlcWeights(out.q_d);
  if (c.ok()) {
    out.olc_drift_d = c->dot(out.q_d * *c);
    if (out.standard_errors_available) {
      Eigen::VectorXd grad(P);
      for (int p = 0; p < P; ++p) {
        const int i = lay.pairs[p].first, j = lay.pairs[p].second;
        grad(p) = (i == j ? 1.0 : 2.0) * (*c)(i) * (*c)(j);
      }
      out.olc_drift_d_stderr =
          std::sqrt(std::max(0.0, grad.dot(cov_phi.block(lay.off_q(), lay.off_q(), P, P) * grad)));
      // GLS covariance of Q in vech order, and the expected efficiency of the weights from it.
      out.q_d_cov.resize(P, P);
      for (int p1 = 0; p1 < P; ++p1) {
        for (int p2 = 0; p2 < P; ++p2) {
          out.q_d_cov(VechIndex(lay.pairs[p1].first, lay.pairs[p1].second, g),
                      VechIndex(lay.pairs[p2].first, lay.pairs[p2].second, g)) =
              cov_phi(lay.off_q() + p1, lay.off_q() + p2);
        }
      }
      auto pe = PredictedDriftEfficiency(out.q_d, out.q_d_cov);
      if (pe.ok()) out.predicted_efficiency = *pe;
    }
  } else {
    out.notes.push_back("the fitted Q is singular: some combination of the gyros shows no drift within the record");
  }

  // Identifiability per gyro.
  out.q_identified.assign(static_cast<size_t>(g), true);
  out.q_d_upper_bound.assign(static_cast<size_t>(g), 0.0);
  for (int i = 0; i < g; ++i) {
    const bool turns_up = pf.gyros[i].m0 != set.m.back();
    const double se = out.q_d_stderr(i, i);
    const bool significant = out.standard_errors_available ? out.q_d(i, i) > 2.0 * se : pf.gyros[i].q_identified;
    out.q_identified[i] = turns_up && significant;
    out.q_d_upper_bound[i] =
        out.standard_errors_available ? out.q_d(i, i) + 2.0 * se : pf.gyros[i].q_d_upper_bound;
    if (!out.q_identified[i]) {
      std::ostringstream os;
      os.precision(4);
      os << "gyro " << name(i) << ": rate random walk not identified (Allan variance "
         << (turns_up ? "turn-up not significant" : "never turns upward") << "); Q_d <= " << out.q_d_upper_bound[i]
         << " per sample (2 sigma), fitted " << out.q_d(i, i);
      out.notes.push_back(os.str());
    }
  }

  // Extra terms: values, standard errors, support (z score) and the nested chi^2 test.
  if (lay.extra) {
    const double T = set.sample_period_s;
    out.terms.resize(static_cast<size_t>(g));
    out.terms_stderr.resize(static_cast<size_t>(g));
    out.term_support.resize(static_cast<size_t>(g));
    for (int i = 0; i < g; ++i) {
      // phi_q = 3 q^2 / T^2 -> q = T sqrt(phi_q / 3); phi_b = 2ln2/pi B^2 -> B = sqrt(phi_b / 0.4413).
      const double phq = st.eq(i), phb = st.eb(i);
      out.terms[i].quantization_rad = T * std::sqrt(phq / 3.0);
      out.terms[i].bias_instability_rad_s = std::sqrt(phb / kBiasInstabilityFactor);
      if (out.standard_errors_available) {
        const double se_q = sd(lay.off_e() + i), se_b = sd(lay.off_e() + g + i);
        // Standard errors of the square roots by the delta method (first order; at 0 the bound sqrt(se)).
        out.terms_stderr[i].quantization_rad =
            phq > 0 ? T * se_q / (2.0 * std::sqrt(3.0 * phq)) : T * std::sqrt(se_q / 3.0);
        out.terms_stderr[i].bias_instability_rad_s =
            phb > 0 ? se_b / (2.0 * std::sqrt(kBiasInstabilityFactor * phb)) : std::sqrt(se_b / kBiasInstabilityFactor);
        out.term_support[i].quantization_z = se_q > 0 ? phq / se_q : 0.0;
        out.term_support[i].bias_instability_z = se_b > 0 ? phb / se_b : 0.0;
        out.term_support[i].quantization_supported = out.term_support[i].quantization_z > options.support_sigmas;
        out.term_support[i].bias_instability_supported =
            out.term_support[i].bias_instability_z > options.support_sigmas;
      }
    }
    // Nested model: the same weights, extra terms fixed at 0.
    Theta th0 = th;
    std::fill(th0.e.begin(), th0.e.end(), 0.0);
    ceres::Problem p0;
    SetupProblem(&p0, lay, &th0, ne);
    p0.SetParameterBlockConstant(th0.e.data());
    const SolveOutcome so0 = Solve(&p0, options.max_solver_iterations);
    if (so0.ok) {
      out.extra_terms_chi2_improvement = 2.0 * (so0.final_cost - sum.final_cost);
      out.extra_terms_dof = 2 * g;
    }
    std::ostringstream os;
    os.precision(4);
    os << "extra terms: chi2 improvement " << out.extra_terms_chi2_improvement << " for " << 2 * g
       << " parameters; supported:";
    bool any = false;
    for (int i = 0; i < g; ++i) {
      if (out.term_support[i].quantization_supported) {
        os << " quantization(" << name(i) << ")";
        any = true;
      }
      if (out.term_support[i].bias_instability_supported) {
        os << " bias_instability(" << name(i) << ")";
        any = true;
      }
    }
    if (!any) os << " none";
    out.notes.push_back(os.str());
  }
  sum.fit_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace vgyro
