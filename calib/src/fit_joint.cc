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
#include <limits>
#include <memory>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <ceres/ceres.h>

#include "fit_internal.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

using calib_internal::KernelMatrices;
constexpr double kBiasInstabilityFactor = 0.44127120030530317;  // 2 ln2 / pi

struct Layout {
  int g = 0;
  bool full_r = false;
  std::vector<int> fam;        // active extra-term families (ExtraTermFamily values), g parameters each
  double gm_tc_samples = 0.0;  // the Gauss-Markov correlation time (samples) when it is active
  int n_pairs = 0;           // g(g+1)/2
  std::vector<std::pair<int, int>> pairs;  // (i, j), i <= j, row order
  bool extra() const { return !fam.empty(); }
  int n_r() const { return full_r ? n_pairs : g; }
  int n_q() const { return n_pairs; }
  int n_e() const { return static_cast<int>(fam.size()) * g; }
  int n_phi() const { return n_r() + n_q() + n_e(); }
  int off_q() const { return n_r(); }
  int off_e() const { return n_r() + n_q(); }
};

Layout MakeLayout(int g, bool full_r, std::vector<int> fam = {}, double gm_tc_samples = 0.0) {
  Layout l;
  l.g = g;
  l.full_r = full_r;
  l.fam = std::move(fam);
  l.gm_tc_samples = gm_tc_samples;
  for (int i = 0; i < g; ++i) {
    for (int j = i; j < g; ++j) l.pairs.emplace_back(i, j);
  }
  l.n_pairs = static_cast<int>(l.pairs.size());
  return l;
}

// The Allan variance per unit phi of an extra-term family at cluster size m (fit.h).
double TermKernel(int fam, double m, double gm_tc_samples) {
  switch (fam) {
    case 0: return 1.0 / (m * m);
    case 1: return BiasInstabilityAllanShape(m);
    case 2: return GaussMarkovAllanShape(m / gm_tc_samples);
    default: return m * m;
  }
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
    if (lay.extra()) mutable_parameter_block_sizes()->push_back(lay.n_e());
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
      for (int b = 0; b < (lay_.extra() ? 3 : 2); ++b) {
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
  Eigen::MatrixXd e;           // g x kNumExtraTermFamilies: phi of each family per gyro (0 = absent), (rad/s)^2
  double gm_tc_samples = 0.0;  // the Gauss-Markov correlation time when e.col(2) is used
};

Eigen::MatrixXd ModelMean(const ModelState& s, std::int64_t m) {
  const double md = static_cast<double>(m);
  Eigen::MatrixXd M = s.r_d / md + s.q_d * (md / 3.0);
  for (Eigen::Index f = 0; f < s.e.cols(); ++f) {
    if (s.e.col(f).isZero(0.0)) continue;
    M.diagonal() += s.e.col(f) * TermKernel(static_cast<int>(f), md, s.gm_tc_samples);
  }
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
  // The diagonal block [off, off + size) of H^-1 alone. H^-1 = Ui Ui' with Ui = Uc^-1 upper
  // triangular, so the block is Ui(rows, off..n) Ui(rows, off..n)', and Ui's trailing block is the
  // inverse of Uc's trailing block: O((n - off)^3) instead of O(n^3) (g = 24, full R: 4-5x less).
  Eigen::MatrixXd h_inverse_block(Eigen::Index off, Eigen::Index size) const {
    const Eigen::Index t = uc.rows() - off;
    const Eigen::MatrixXd u22 = uc.bottomRightCorner(t, t);
    const Eigen::MatrixXd ui = u22.triangularView<Eigen::Upper>().solve(Eigen::MatrixXd::Identity(t, t));
    const auto rows = ui.topRows(size);
    Eigen::MatrixXd out(size, size);
    out.setZero();
    out.selfadjointView<Eigen::Lower>().rankUpdate(rows);
    return out.selfadjointView<Eigen::Lower>();
  }
};

// Scales phi = s .* phin.
struct Scales {
  double r = 1.0, q = 1.0;
  double e[kNumExtraTermFamilies] = {1.0, 1.0, 1.0, 1.0};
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
  s.e = Eigen::MatrixXd::Zero(g, kNumExtraTermFamilies);
  s.gm_tc_samples = lay.gm_tc_samples;
  for (size_t f = 0; f < lay.fam.size(); ++f) {
    const int fam = lay.fam[f];
    for (int i = 0; i < g; ++i) s.e(i, fam) = sc.e[fam] * std::max(0.0, th.e[f * g + i]);
  }
  return s;
}

// The extra-term block of theta for a layout, from a state (families absent from the state start at 0).
std::vector<double> ThetaExtra(const ModelState& st, const Layout& lay, const Scales& sc) {
  std::vector<double> e(static_cast<size_t>(lay.n_e()), 0.0);
  for (size_t f = 0; f < lay.fam.size(); ++f) {
    const int fam = lay.fam[f];
    for (int i = 0; i < lay.g; ++i) {
      if (st.e.size() > 0) e[f * lay.g + i] = st.e(i, fam) / sc.e[fam];
    }
  }
  return e;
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

// The condition number (smallest / largest singular value) of the map's Jacobian dphi (Map). dphi is
// block diagonal (Q's Cholesky map, R's map, the identity of the extra terms), so its singular values
// are those of the blocks: two (n/2)^3 decompositions instead of one n^3 (a full SVD of dphi was
// 10 % of the g = 24 fit). Falls back to the whole matrix if an entry lies outside the blocks.
double MapConditionNumber(const Eigen::MatrixXd& dphi, const Layout& lay) {
  const int nq = lay.n_q(), nr = lay.n_r(), ne = lay.n_e();
  Eigen::MatrixXd rest = dphi;
  rest.block(lay.off_q(), 0, nq, nq).setZero();
  rest.block(0, nq, nr, nr).setZero();
  if (ne > 0) rest.block(lay.off_e(), nq + nr, ne, ne).setZero();
  double smin = std::numeric_limits<double>::infinity(), smax = 0.0;
  auto add = [&](const Eigen::MatrixXd& b) {
    if (b.size() == 0) return;
    const Eigen::VectorXd sv = Eigen::BDCSVD<Eigen::MatrixXd>(b).singularValues();
    smin = std::min(smin, sv.minCoeff());
    smax = std::max(smax, sv.maxCoeff());
  };
  if (!rest.isZero(0.0)) {
    add(dphi);
  } else {
    add(dphi.block(lay.off_q(), 0, nq, nq));
    add(dphi.block(0, nq, nr, nr));
    if (ne > 0) add(dphi.block(lay.off_e(), nq + nr, ne, ne));
  }
  return smin / std::max(smax, 1e-300);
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
  if (lay.extra()) blocks.push_back(th->e.data());
  problem->AddResidualBlock(cost, nullptr, blocks);
  if (lay.extra()) {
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

// The residual is linear in phi: without extra terms, when the unconstrained GLS solution H^-1 b has
// R and Q positive definite, it is the solve's exact minimum (zero residual) and theta is its
// Cholesky factors (log diagonal for a diagonal R), with no Ceres iterations. Returns false (theta
// untouched) when it is not interior or there are extra terms (their lower bounds go to Ceres).
// theta's vectors keep their storage (a ceres::Problem may hold pointers to it).
bool InteriorGlsSolve(const NormalEquations& ne, const Layout& lay, Theta* th, SolveOutcome* so) {
  if (lay.extra()) return false;
  const int g = lay.g;
  const Eigen::VectorXd phin = ne.phin_gls();
  if (!phin.allFinite()) return false;
  auto sym = [&](int off) {
    Eigen::MatrixXd m(g, g);
    for (int p = 0; p < lay.n_pairs; ++p) {
      const int i = lay.pairs[p].first, j = lay.pairs[p].second;
      m(i, j) = m(j, i) = phin(off + p);
    }
    return m;
  };
  Eigen::LLT<Eigen::MatrixXd> lq(sym(lay.off_q()));
  if (lq.info() != Eigen::Success) return false;
  std::vector<double> lr;
  if (lay.full_r) {
    Eigen::LLT<Eigen::MatrixXd> llr(sym(0));
    if (llr.info() != Eigen::Success) return false;
    lr = MatrixToTri(llr.matrixL());
  } else {
    for (int i = 0; i < g; ++i) {
      if (!(phin(i) > 0.0)) return false;
      lr.push_back(std::log(phin(i)));
    }
  }
  const std::vector<double> tq = MatrixToTri(lq.matrixL());
  if (tq.size() != th->lq.size() || lr.size() != th->r.size()) return false;
  NormalEquationCost cost(lay, ne.uc, ne.w);
  auto eval = [&](const double* q, const double* r) {
    const double* b[2] = {q, r};
    Eigen::VectorXd res(lay.n_phi());
    return cost.Evaluate(b, res.data(), nullptr) ? 0.5 * res.squaredNorm() : std::numeric_limits<double>::quiet_NaN();
  };
  const double final_cost = eval(tq.data(), lr.data());
  if (!std::isfinite(final_cost)) return false;
  so->initial_cost = eval(th->lq.data(), th->r.data());
  so->final_cost = final_cost;
  std::copy(tq.begin(), tq.end(), th->lq.begin());
  std::copy(lr.begin(), lr.end(), th->r.begin());
  so->ok = true;
  so->iterations = 0;
  so->message = "interior GLS solution";
  return true;
}

double RelativeChange(const AllanCovarianceSet& set, const ModelState& a, const ModelState& b) {
  double worst = 0.0;
  for (std::int64_t m : set.m) {
    const Eigen::MatrixXd ma = ModelMean(a, m), mb = ModelMean(b, m);
    worst = std::max(worst, (mb - ma).norm() / std::max(ma.norm(), 1e-300));
  }
  return worst;
}

// What a reweighting needs besides the layout and the state.
struct ReweightContext {
  const AllanCovarianceSet& set;
  const KernelMatrices& km;
  const JointFitOptions& options;
  const Scales& sc;
};

// The reweighting loop of one layout: normal equations under the current state's weights, a capped
// Ceres solve, the next state (Q lifted for the next weights), until the model moves less than
// reweight_tolerance. A solver failure ends it with kSolverFailure in sum (not an error).
Status Reweight(const ReweightContext& c, const Layout& lay, Theta* th, ModelState* st, FitSummary* sum,
                NormalEquations* ne) {
  const JointFitOptions& options = c.options;
  sum->termination = FitTermination::kMaxReweightings;
  for (int it = 0; it < options.max_reweightings; ++it) {
    VGYRO_ASSIGN_OR_RETURN(*ne, BuildNormalEquations(c.set, c.km, lay, c.sc, *st));
    SolveOutcome so;
    if (!InteriorGlsSolve(*ne, lay, th, &so)) {
      ceres::Problem problem;
      SetupProblem(&problem, lay, th, *ne);
      so = Solve(&problem, std::min(options.max_solver_iterations, options.reweighting_solver_iterations),
                 options.chi2_tolerance);
    }
    ++sum->reweightings;
    sum->solver_iterations += so.iterations;
    sum->initial_cost = so.initial_cost;
    sum->final_cost = so.final_cost;
    if (!so.ok) {
      sum->termination = FitTermination::kSolverFailure;
      sum->message = so.message;
      return OkStatus();
    }
    ModelState next = StateFromTheta(*th, lay, c.sc);
    if (options.lift_unresolved && options.lifted_weights) {
      // The next reweighting's weights use the lifted Q (positive definite, consistent with what the
      // data resolves), averaged with the previous state so that the iteration cannot cycle.
      int lifted = 0;
      const Eigen::MatrixXd ql = LiftedQ(*ne, lay, c.sc.q, next.r_d, &lifted);
      next.q_d = it == 0 ? ql : options.lifted_weights_damping * st->q_d + (1.0 - options.lifted_weights_damping) * ql;
    }
    if (lay.extra() && it > 0 && next.e.rows() == st->e.rows() && next.e.cols() == st->e.cols() &&
        next.e.allFinite()) {
      // The extra terms set the weights' levels (BuildNormalEquations): damped like Q, for the same reason.
      next.e = options.lifted_weights_damping * st->e + (1.0 - options.lifted_weights_damping) * next.e;
    }
    if (!next.r_d.allFinite() || !next.q_d.allFinite() || (next.e.size() > 0 && !next.e.allFinite())) {
      return FailedPreconditionError("the reweighting reached a degenerate (non-finite) state");
    }
    sum->last_relative_change = RelativeChange(c.set, *st, next);
    *st = next;
    if (sum->last_relative_change < options.reweight_tolerance) {
      sum->termination = FitTermination::kConverged;
      break;
    }
  }
  return OkStatus();
}

// One layout fitted under fixed weights (those of `weights`), started from theta th0 with the extra
// block taken from `start`; chi^2 is the whitened residual sum of squares, comparable across layouts.
struct FixedFit {
  bool ok = false;
  double chi2 = 0.0;
  Theta th;
  NormalEquations ne;
  std::string message;
};

FixedFit SolveFixed(const ReweightContext& c, const Layout& lay, const Theta& th0, const ModelState& weights,
                    const ModelState& start) {
  FixedFit r;
  auto ne = BuildNormalEquations(c.set, c.km, lay, c.sc, weights);
  if (!ne.ok()) {
    r.message = ne.status().message();
    return r;
  }
  r.ne = std::move(*ne);
  r.th = th0;
  r.th.e = ThetaExtra(start, lay, c.sc);
  ceres::Problem problem;
  SetupProblem(&problem, lay, &r.th, r.ne);
  const SolveOutcome so = Solve(&problem, c.options.max_solver_iterations, c.options.chi2_tolerance);
  if (!so.ok || !std::isfinite(so.final_cost)) {
    r.message = so.message;
    return r;
  }
  r.ok = true;
  r.chi2 = 2.0 * so.final_cost + r.ne.constant;
  return r;
}

// phi (per sample) of a family -> the SI field of ExtraNoiseTerms, and the first-order SE of it.
double TermValue(int fam, double phi, double T) {
  phi = std::max(phi, 0.0);
  switch (fam) {
    case 0: return T * std::sqrt(phi / 3.0);
    case 1: return std::sqrt(phi / kBiasInstabilityFactor);
    case 2: return std::sqrt(phi);
    default: return std::sqrt(2.0 * phi) / T;
  }
}

// x = a sqrt(phi): se_x = a se / (2 sqrt(phi)) (delta method); at phi = 0, the bound a sqrt(se).
double TermStderr(int fam, double phi, double se, double T) {
  return SqrtStderr(phi, se, TermValue(fam, 1.0, T), SqrtStderrAtZero::kBound);
}

void SetTermField(ExtraNoiseTerms* t, int fam, double v) {
  switch (fam) {
    case 0: t->quantization_rad = v; break;
    case 1: t->bias_instability_rad_s = v; break;
    case 2: t->gauss_markov_sigma_rad_s = v; break;
    default: t->rate_ramp_rad_s2 = v; break;
  }
}

// Backward elimination of the extra-term families under stage 1's weights (fit.h, extra_terms).
// Returns the layout of the selected families; fills out->term_selection, terms_upper_bound, notes.
StatusOr<Layout> SelectExtraTerms(const ReweightContext& c, const Theta& th1, const ModelState& st1,
                                  JointFitResult* out) {
  const AllanCovarianceSet& set = c.set;
  const JointFitOptions& options = c.options;
  const int g = set.num_gyros();
  const int K = static_cast<int>(set.m.size());
  const double T = set.sample_period_s;
  out->term_selection.resize(kNumExtraTermFamilies);
  out->terms_upper_bound.assign(static_cast<size_t>(g), ExtraNoiseTerms{});
  for (int f = 0; f < kNumExtraTermFamilies; ++f) out->term_selection[f].family = static_cast<ExtraTermFamily>(f);
  std::vector<int> cand;
  for (ExtraTermFamily f : options.extra_term_candidates) {
    const int id = static_cast<int>(f);
    if (std::find(cand.begin(), cand.end(), id) == cand.end()) cand.push_back(id);
  }
  for (ExtraTermFamily f : options.required_terms) {
    const int id = static_cast<int>(f);
    if (std::find(cand.begin(), cand.end(), id) == cand.end()) cand.push_back(id);
  }
  std::sort(cand.begin(), cand.end());
  // The Gauss-Markov grid: its Allan variance peaks at tau = 1.89 Tc; the peak must lie within the
  // scales (a factor 2 inside both ends) to be told apart from white noise and random walk.
  std::vector<double> tc_grid;
  {
    // Below ~10 samples the discrete-time process departs from the continuous-time Allan formula.
    const double lo = std::max(10.0, 2.0 * static_cast<double>(set.m.front()) / 1.89);
    const double hi = 0.5 * static_cast<double>(set.m.back()) / 1.89;
    for (double tc = lo; tc <= hi * 1.0001; tc *= std::pow(10.0, 0.125)) tc_grid.push_back(tc);
  }
  auto drop = [&](int id, const std::string& why) {
    auto it = std::find(cand.begin(), cand.end(), id);
    if (it == cand.end()) return;
    cand.erase(it);
    out->term_selection[id].note = why;
    out->notes.push_back(std::string("extra term ") + ExtraTermFamilyName(static_cast<ExtraTermFamily>(id)) +
                         " not fitted: " + why);
  };
  if (tc_grid.empty()) {
    drop(2, "the scales span too short a range for a Gauss-Markov peak (needs tau_max / tau_min >= 8)");
  }
  // Each family needs a scale of its own per gyro, with some left for the test: K >= 2 + families + 2.
  for (int id : {2, 3, 1, 0}) {
    if (K < 4 + static_cast<int>(cand.size())) {
      drop(id, "too few scales (" + std::to_string(K) + ") for " + std::to_string(cand.size()) +
                   " extra families beside R and Q");
    }
  }
  for (int id : cand) out->term_selection[id].candidate = true;
  Layout lay0 = MakeLayout(g, options.full_r);
  if (cand.empty()) return lay0;

  // The full candidate set; Tc profiled over the grid when Gauss-Markov is a candidate.
  const bool has_gm = std::find(cand.begin(), cand.end(), 2) != cand.end();
  FixedFit cur;
  double tc = 0.0;
  if (has_gm) {
    std::vector<double> chi2(tc_grid.size(), std::numeric_limits<double>::infinity());
    for (size_t k = 0; k < tc_grid.size(); ++k) {
      FixedFit f = SolveFixed(c, MakeLayout(g, options.full_r, cand, tc_grid[k]), th1, st1, st1);
      if (!f.ok) continue;
      chi2[k] = f.chi2;
      if (!cur.ok || f.chi2 < cur.chi2) {
        cur = std::move(f);
        tc = tc_grid[k];
      }
    }
    if (cur.ok) {
      // Refine Tc by a parabola in log Tc through the best grid point and its neighbours.
      const size_t kb = static_cast<size_t>(std::min_element(chi2.begin(), chi2.end()) - chi2.begin());
      if (kb > 0 && kb + 1 < tc_grid.size() && std::isfinite(chi2[kb - 1]) && std::isfinite(chi2[kb + 1])) {
        const double h = std::log(tc_grid[kb + 1] / tc_grid[kb]);
        const double d1 = 0.5 * (chi2[kb + 1] - chi2[kb - 1]) / h;
        const double d2 = (chi2[kb + 1] - 2.0 * chi2[kb] + chi2[kb - 1]) / (h * h);
        if (d2 > 0.0) {
          const double step = std::clamp(-d1 / d2, -h, h);
          const double tc_ref = tc_grid[kb] * std::exp(step);
          FixedFit f = SolveFixed(c, MakeLayout(g, options.full_r, cand, tc_ref), th1, st1, st1);
          if (f.ok && f.chi2 < cur.chi2) {
            cur = std::move(f);
            tc = tc_ref;
          }
        }
      }
      const double best = std::min(cur.chi2, *std::min_element(chi2.begin(), chi2.end()));
      double lo = tc, hi = tc;
      for (size_t k = 0; k < tc_grid.size(); ++k) {
        if (chi2[k] <= best + 3.84) {
          lo = std::min(lo, tc_grid[k]);
          hi = std::max(hi, tc_grid[k]);
        }
      }
      out->gauss_markov_tau_s = tc * T;
      out->gauss_markov_tau_low_s = lo * T;
      out->gauss_markov_tau_high_s = hi * T;
    } else {
      drop(2, "no fit on the correlation-time grid succeeded");
    }
  }
  Layout lay = MakeLayout(g, options.full_r, cand, has_gm && cur.ok ? tc : 0.0);
  if (!cur.ok) cur = SolveFixed(c, lay, th1, st1, st1);
  if (!cur.ok) {
    out->notes.push_back("extra terms not fitted: the fit with every candidate failed (" + cur.message + ")");
    for (int id : cand) out->term_selection[id].note = "the fit with every candidate failed";
    return lay0;
  }
  const double alpha = options.term_selection_alpha;
  while (!lay.fam.empty()) {
    const ModelState start = StateFromTheta(cur.th, lay, c.sc);
    int worst = -1;
    double worst_p = -1.0;
    FixedFit worst_fit;
    for (size_t k = 0; k < lay.fam.size(); ++k) {
      const int id = lay.fam[k];
      std::vector<int> rest = lay.fam;
      rest.erase(rest.begin() + static_cast<std::ptrdiff_t>(k));
      const Layout lr = MakeLayout(g, options.full_r, rest, lay.gm_tc_samples);
      FixedFit f = SolveFixed(c, lr, cur.th, st1, start);
      ExtraTermSelection& ts = out->term_selection[id];
      ts.dof = g + (id == 2 ? 1 : 0);
      if (!f.ok) {  // the nested fit failed: the family cannot be tested, so it stays (p = 0)
        ts.chi2_improvement = 0.0;
        ts.p_value = 0.0;
        continue;
      }
      ts.chi2_improvement = std::max(0.0, f.chi2 - cur.chi2);
      ts.p_value = ChiSquareSurvival(ts.chi2_improvement, ts.dof);
      if (ts.p_value > worst_p) {
        worst_p = ts.p_value;
        worst = static_cast<int>(k);
        worst_fit = std::move(f);
      }
    }
    if (worst < 0 || worst_p <= alpha) break;
    // Remove it; its bound comes from the unconstrained GLS solution of the fit that still held it.
    const int id = lay.fam[worst];
    const Eigen::VectorXd phin = cur.ne.phin_gls();
    const Eigen::MatrixXd hinv = cur.ne.h_inverse();
    double worst_bound = 0.0;
    for (int i = 0; i < g; ++i) {
      const int idx = lay.off_e() + worst * g + i;
      const double phi_up = c.sc.e[id] * (std::max(phin(idx), 0.0) + 2.0 * std::sqrt(std::max(hinv(idx, idx), 0.0)));
      const double v = TermValue(id, phi_up, T);
      SetTermField(&out->terms_upper_bound[i], id, v);
      worst_bound = std::max(worst_bound, v);
    }
    if (id == 2) {
      for (auto& b : out->terms_upper_bound) b.gauss_markov_tau_s = lay.gm_tc_samples * T;
    }
    {
      const ExtraTermSelection& ts = out->term_selection[id];
      std::ostringstream os;
      os.precision(3);
      constexpr const char* kUnit[] = {"rad", "rad/s", "rad/s", "rad/s^2"};
      os << "extra term " << ExtraTermFamilyName(static_cast<ExtraTermFamily>(id))
         << " not supported by the data (likelihood ratio " << ts.chi2_improvement << " for " << ts.dof
         << " parameters, p = " << ts.p_value << " > " << alpha << "); every gyro's value <= " << worst_bound << " "
         << kUnit[id] << " (2 sigma)";
      out->notes.push_back(os.str());
    }
    std::vector<int> rest = lay.fam;
    rest.erase(rest.begin() + worst);
    lay = MakeLayout(g, options.full_r, rest, lay.gm_tc_samples);
    cur = std::move(worst_fit);
  }
  for (int id : lay.fam) out->term_selection[id].selected = true;
  if (std::find(lay.fam.begin(), lay.fam.end(), 2) == lay.fam.end()) {
    lay.gm_tc_samples = 0.0;
  }
  return lay;
}

}  // namespace

const char* ExtraTermFamilyName(ExtraTermFamily f) {
  switch (f) {
    case ExtraTermFamily::kQuantization: return "quantization";
    case ExtraTermFamily::kBiasInstability: return "bias_instability";
    case ExtraTermFamily::kGaussMarkov: return "gauss_markov";
    case ExtraTermFamily::kRateRamp: return "rate_ramp";
  }
  return "unknown";
}

StatusOr<ExtraTermFamily> ParseExtraTermFamily(const std::string& name) {
  if (name == "quantization" || name == "q") return ExtraTermFamily::kQuantization;
  if (name == "bias_instability" || name == "bi") return ExtraTermFamily::kBiasInstability;
  if (name == "gauss_markov" || name == "gm") return ExtraTermFamily::kGaussMarkov;
  if (name == "rate_ramp" || name == "ramp") return ExtraTermFamily::kRateRamp;
  return InvalidArgumentError("unknown extra term '" + name +
                              "' (expected quantization, bias_instability, gauss_markov or rate_ramp)");
}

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
  if (!(term_selection_alpha > 0.0) || term_selection_alpha >= 1.0) {
    return InvalidArgumentError("term_selection_alpha must be in (0, 1)");
  }
  for (const auto* list : {&extra_term_candidates, &required_terms}) {
    for (ExtraTermFamily f : *list) {
      const int id = static_cast<int>(f);
      if (id < 0 || id >= kNumExtraTermFamilies) return InvalidArgumentError("unknown extra-term family");
    }
  }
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
  const Layout lay0 = MakeLayout(g, options.full_r);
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
    // Scales of the extra terms: quantization comparable to R at m = 1, bias instability and
    // Gauss-Markov to the AV minimum, the ramp to the AV minimum at the longest scale.
    sc.e[0] = sc.r;
    double av_min = 0.0;
    for (int i = 0; i < g; ++i) {
      double mn = set.ac.front()(i, i);
      for (const auto& a : set.ac) mn = std::min(mn, a(i, i));
      av_min += std::max(mn, 0.0);
    }
    sc.e[1] = sc.e[2] = std::max(av_min / g, 1e-300 * sc.r);
    const double mk = static_cast<double>(set.m.back());
    sc.e[3] = std::max(sc.e[1] / (mk * mk), 1e-300 * sc.r);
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
  }

  FitSummary& sum = out.summary;
  sum.method = "joint";
  // Stage 1 without extra terms; with extra_terms the families are then selected under stage 1's
  // weights (SelectExtraTerms) and stage 2 refits with the selected ones, starting from stage 1.
  NormalEquations ne;
  Layout lay = lay0;
  ReweightContext ctx{set, km, options, sc};
  VGYRO_RETURN_IF_ERROR(Reweight(ctx, lay, &th, &st, &sum, &ne));
  if (options.extra_terms && sum.termination != FitTermination::kSolverFailure) {
    VGYRO_ASSIGN_OR_RETURN(lay, SelectExtraTerms(ctx, th, st, &out));
    if (lay.extra()) {
      // A numerical failure while reweighting with the extra terms (e.g. a term trading places with R
      // until R is singular) falls back to stage 1's weights, with a note, instead of an error.
      const Theta th1 = th;
      const ModelState st1 = st;
      const FitSummary sum1 = sum;
      const NormalEquations ne1 = ne;
      th.e = ThetaExtra(st, lay, sc);
      const Status s2 = Reweight(ctx, lay, &th, &st, &sum, &ne);
      if (!s2.ok() || sum.termination == FitTermination::kSolverFailure) {
        const std::string why = s2.ok() ? sum.message : s2.message();
        // Keep the selected terms, fitted by the final solve under the weights of the fit without them
        // (as in the selection), without reweighting.
        th = th1;
        st = st1;
        sum = sum1;
        ne = ne1;
        th.e = ThetaExtra(st, lay, sc);
        out.notes.push_back("extra terms: the reweighting with the selected terms failed numerically (" + why +
                            "); they are fitted under the weights of the fit without them (one solve, no reweighting)");
      }
    }
  }
  if (ne.ridge) out.notes.push_back("the fit's design is nearly rank deficient: a tiny ridge was used");

  // Final chi^2 under the final weights, the parameter covariance, and (extra terms) the nested test.
  VGYRO_ASSIGN_OR_RETURN(ne, BuildNormalEquations(set, km, lay, sc, st));
  ceres::Problem problem;
  SetupProblem(&problem, lay, &th, ne);
  if (sum.termination != FitTermination::kSolverFailure) {
    // The full solve under the final weights (the reweightings' solves are capped).
    SolveOutcome so;
    if (!InteriorGlsSolve(ne, lay, &th, &so)) so = Solve(&problem, options.max_solver_iterations, options.chi2_tolerance);
    sum.solver_iterations += so.iterations;
    sum.initial_cost = so.initial_cost;
    if (!so.ok) {
      sum.termination = FitTermination::kSolverFailure;
      sum.message = so.message;
    } else {
      const ModelState fin = StateFromTheta(th, lay, sc);
      st.r_d = fin.r_d;
      st.e = fin.e;
      st.gm_tc_samples = fin.gm_tc_samples;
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
  // The profiled Gauss-Markov correlation time is one more parameter.
  sum.num_parameters = lay.n_phi() + (std::find(lay.fam.begin(), lay.fam.end(), 2) != lay.fam.end() ? 1 : 0);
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
    std::vector<const double*> blocks = {th.lq.data(), th.r.data()};
    if (lay.extra()) blocks.push_back(th.e.data());
    NormalEquationCost map(lay, ne.uc, ne.w);
    Eigen::VectorXd phin;
    Eigen::MatrixXd dphi;
    map.Map(blocks.data(), &phin, &dphi);
    // The delta method is exact when the map is invertible at the solution; on the boundary of the
    // PSD cone (a singular Cholesky factor) it would report zero error in the boundary direction, so
    // the linear GLS covariance H^-1 is used there instead (both equal H^-1 in the regular case).
    const double cond = MapConditionNumber(dphi, lay);
    Eigen::MatrixXd cov_n;
    bool have = false;
    if (cond > 1e-6) {
      // cov_theta = (J'J)^+ with J = Uc dphi, as ceres::Covariance (DENSE_SVD, null_space_rank -1)
      // computes it: eigenvalues of J'J below 1e-14 of the largest are dropped. When none is dropped,
      // dphi (J'J)^-1 dphi' = H^-1 exactly (dphi invertible), and H^-1 from the factor Uc is used
      // directly (more accurate, and no SVD with singular vectors of the n x n Jacobian).
      constexpr double kMinReciprocalCondition = 1e-14;
      const Eigen::MatrixXd J = ne.uc.triangularView<Eigen::Upper>() * dphi;
      const Eigen::VectorXd sv = Eigen::BDCSVD<Eigen::MatrixXd>(J).singularValues();
      const double smax = sv.maxCoeff(), smin = sv.minCoeff();
      if (smax > 0.0 && smin * smin >= kMinReciprocalCondition * smax * smax) {
        cov_n = ne.h_inverse();
        have = true;
      } else {
        ceres::Covariance::Options co;
        co.algorithm_type = ceres::DENSE_SVD;
        co.null_space_rank = -1;
        co.min_reciprocal_condition_number = kMinReciprocalCondition;
        co.num_threads = 1;
        ceres::Covariance cov(co);
        have = cov.Compute(blocks, &problem);
        if (have) {
          Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> ct(n, n);
          have = cov.GetCovarianceMatrix(blocks, ct.data());
          if (have) cov_n = dphi * Eigen::MatrixXd(ct) * dphi.transpose();
        }
      }
    }
    if (!have) {
      cov_n = ne.h_inverse();
      out.notes.push_back("standard errors from the linearized fit (the solution is on the PSD boundary)");
    }
    Eigen::VectorXd s(n);
    s.head(lay.n_r()).setConstant(sc.r);
    s.segment(lay.off_q(), lay.n_q()).setConstant(sc.q);
    for (size_t f = 0; f < lay.fam.size(); ++f) s.segment(lay.off_e() + static_cast<int>(f) * g, g).setConstant(sc.e[lay.fam[f]]);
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
  if (options.extra_terms) {
    const double T = set.sample_period_s;
    out.terms.assign(static_cast<size_t>(g), ExtraNoiseTerms{});
    out.terms_stderr.assign(static_cast<size_t>(g), ExtraNoiseTerms{});
    out.term_support.assign(static_cast<size_t>(g), ExtraTermSupport{});
    for (size_t f = 0; f < lay.fam.size(); ++f) {
      const int id = lay.fam[f];
      for (int i = 0; i < g; ++i) {
        const double phi = st.e(i, id);
        SetTermField(&out.terms[i], id, TermValue(id, phi, T));
        if (id == 2) out.terms[i].gauss_markov_tau_s = phi > 0.0 ? lay.gm_tc_samples * T : 0.0;
        if (!out.standard_errors_available) continue;
        const double se = sd(lay.off_e() + static_cast<int>(f) * g + i);
        SetTermField(&out.terms_stderr[i], id, TermStderr(id, phi, se, T));
        if (id == 2 && phi > 0.0) {
          // The profile interval (95 %) as a symmetric standard error: (high - low) / (2 x 1.96).
          out.terms_stderr[i].gauss_markov_tau_s = (out.gauss_markov_tau_high_s - out.gauss_markov_tau_low_s) / 3.92;
        }
        const double z = se > 0 ? phi / se : 0.0;
        const bool supported = z > options.support_sigmas;
        ExtraTermSupport& ts = out.term_support[i];
        switch (id) {
          case 0: ts.quantization_z = z; ts.quantization_supported = supported; break;
          case 1: ts.bias_instability_z = z; ts.bias_instability_supported = supported; break;
          case 2: ts.gauss_markov_z = z; ts.gauss_markov_supported = supported; break;
          default: ts.rate_ramp_z = z; ts.rate_ramp_supported = supported; break;
        }
      }
    }
    if (lay.extra()) {
      // Nested model: the same weights, the selected extra terms fixed at 0.
      Theta th0 = th;
      std::fill(th0.e.begin(), th0.e.end(), 0.0);
      ceres::Problem p0;
      SetupProblem(&p0, lay, &th0, ne);
      p0.SetParameterBlockConstant(th0.e.data());
      const SolveOutcome so0 = Solve(&p0, options.max_solver_iterations);
      if (so0.ok) {
        out.extra_terms_chi2_improvement = std::max(0.0, 2.0 * (so0.final_cost - sum.final_cost));
        out.extra_terms_dof = lay.n_e();
      }
    }
    std::ostringstream os;
    os.precision(4);
    os << "extra terms selected (backward elimination, likelihood ratio at alpha = " << options.term_selection_alpha
       << "):";
    if (lay.fam.empty()) os << " none";
    for (int id : lay.fam) {
      const ExtraTermSelection& ts = out.term_selection[id];
      os << " " << ExtraTermFamilyName(static_cast<ExtraTermFamily>(id)) << " (chi2 " << ts.chi2_improvement << " for "
         << ts.dof << ", p = " << ts.p_value << ")";
    }
    if (lay.extra()) {
      os << "; chi2 improvement " << out.extra_terms_chi2_improvement << " for " << out.extra_terms_dof
         << " parameters; supported per gyro:";
      bool any = false;
      for (int i = 0; i < g; ++i) {
        const ExtraTermSupport& ts = out.term_support[i];
        const bool flags[] = {ts.quantization_supported, ts.bias_instability_supported, ts.gauss_markov_supported,
                              ts.rate_ramp_supported};
        for (int id = 0; id < kNumExtraTermFamilies; ++id) {
          if (!flags[id]) continue;
          os << " " << ExtraTermFamilyName(static_cast<ExtraTermFamily>(id)) << "(" << name(i) << ")";
          any = true;
        }
      }
      if (!any) os << " none";
      if (std::find(lay.fam.begin(), lay.fam.end(), 2) != lay.fam.end()) {
        os << "; Gauss-Markov Tc = " << out.gauss_markov_tau_s << " s (95 % profile interval "
           << out.gauss_markov_tau_low_s << " .. " << out.gauss_markov_tau_high_s << " s)";
      }
    }
    out.notes.push_back(os.str());
  }
  sum.fit_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace vgyro
