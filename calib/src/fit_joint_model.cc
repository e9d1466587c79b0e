// The joint fit's parametrization (fit_joint_internal.h): the layout of phi, the extra-term kernels,
// the Cholesky maps theta -> phi with their Jacobians, the Ceres cost and the model states.
#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "fit_joint_internal.h"
#include "vgyro/models/theory.h"

namespace vgyro::joint_internal {

Layout MakeLayout(int g, bool full_r, std::vector<int> fam, double gm_tc_samples) {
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

void FactorFromTheta(const double* x, const Layout& lay, Eigen::MatrixXd* f, Eigen::VectorXd* d) {
  const int g = lay.g, r = lay.q_rank;
  f->setZero(g, r);
  for (int k = 0; k < r; ++k) {
    for (int i = k; i < g; ++i) (*f)(i, k) = x[FactorIndex(i, k, g)];
  }
  const int off = lay.n_tq() - g;
  d->resize(g);
  for (int i = 0; i < g; ++i) (*d)(i) = std::exp(x[off + i]);
}

void FactorMap(const double* x, const Layout& lay, double* out, double* jac) {
  const int g = lay.g, r = lay.q_rank, ntq = lay.n_tq(), off = ntq - g;
  Eigen::MatrixXd f;
  Eigen::VectorXd d;
  FactorFromTheta(x, lay, &f, &d);
  const int n = lay.n_pairs;
  if (jac != nullptr) std::fill(jac, jac + static_cast<size_t>(n) * ntq, 0.0);
  for (int p = 0; p < n; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;  // i <= j: F_ik = 0 for k > i
    double s = i == j ? d(i) : 0.0;
    const int kmax = std::min(i, r - 1);
    for (int k = 0; k <= kmax; ++k) s += f(i, k) * f(j, k);
    out[p] = s;
    if (jac != nullptr) {
      double* row = jac + static_cast<size_t>(p) * ntq;
      for (int k = 0; k <= kmax; ++k) {
        row[FactorIndex(i, k, g)] += f(j, k);
        row[FactorIndex(j, k, g)] += f(i, k);
      }
      if (i == j) row[off + i] = d(i);
    }
  }
}

std::vector<double> FactorThetaFromQ(const Eigen::MatrixXd& q, const Layout& lay) {
  const int g = lay.g, r = lay.q_rank;
  const Eigen::MatrixXd qs = 0.5 * (q + q.transpose());
  const Eigen::VectorXd dq = qs.diagonal().cwiseMax(1e-300);
  Eigen::VectorXd d = 0.5 * dq;
  Eigen::MatrixXd f = Eigen::MatrixXd::Zero(g, r);
  for (int it = 0; it < (r > 0 ? 30 : 0); ++it) {  // principal factors: F from the top eigenpairs of Q - D
    Eigen::MatrixXd m = qs;
    m.diagonal() -= d;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(m);
    for (int k = 0; k < r; ++k) {
      const int c = g - 1 - k;
      f.col(k) = es.eigenvectors().col(c) * std::sqrt(std::max(es.eigenvalues()(c), 0.0));
    }
    d = (dq - f.rowwise().squaredNorm()).cwiseMax(1e-3 * dq);
  }
  if (r == 0) d = dq;
  if (r > 0) {
    // F' = Qh Rh (Householder): F Qh = Rh' is lower trapezoidal and F F' is unchanged.
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(f.transpose());
    Eigen::MatrixXd rh = qr.matrixQR().triangularView<Eigen::Upper>();
    f = rh.topRows(r).transpose();
    for (int k = 0; k < r; ++k) {
      if (f(k, k) < 0.0) f.col(k) = -f.col(k);
    }
  }
  std::vector<double> x(static_cast<size_t>(lay.n_tq()));
  for (int k = 0; k < r; ++k) {
    for (int i = k; i < g; ++i) x[FactorIndex(i, k, g)] = f(i, k);
  }
  const int off = lay.n_tq() - g;
  for (int i = 0; i < g; ++i) x[off + i] = std::log(d(i));
  return x;
}

NormalEquationCost::NormalEquationCost(const Layout& lay, const Eigen::MatrixXd& uc, const Eigen::VectorXd& w)
    : lay_(lay), uc_(uc), w_(w) {
  set_num_residuals(lay.n_phi());
  mutable_parameter_block_sizes()->push_back(lay.n_tq());
  mutable_parameter_block_sizes()->push_back(lay.n_r());
  if (lay.extra()) mutable_parameter_block_sizes()->push_back(lay.n_e());
}

// phin and its Jacobian (n_phi x n_theta, blocks in parameter-block order).
void NormalEquationCost::Map(double const* const* params, Eigen::VectorXd* phin, Eigen::MatrixXd* dphi) const {
  const int nr = lay_.n_r(), nq = lay_.n_q(), ne = lay_.n_e();
  const int ntq = lay_.n_tq();  // = nq for the Cholesky map
  phin->resize(lay_.n_phi());
  if (dphi != nullptr) dphi->setZero(lay_.n_phi(), ntq + nr + ne);
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jq(nq, ntq);
  if (lay_.factor()) {
    FactorMap(params[0], lay_, phin->data() + lay_.off_q(), dphi ? jq.data() : nullptr);
  } else {
    CholeskyMap(params[0], lay_, phin->data() + lay_.off_q(), dphi ? jq.data() : nullptr);
  }
  if (dphi != nullptr) dphi->block(lay_.off_q(), 0, nq, ntq) = jq;
  if (lay_.full_r) {
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jr(nr, nr);
    CholeskyMap(params[1], lay_, phin->data(), dphi ? jr.data() : nullptr);
    if (dphi != nullptr) dphi->block(0, ntq, nr, nr) = jr;
  } else {
    for (int i = 0; i < nr; ++i) {
      (*phin)(i) = std::exp(params[1][i]);
      if (dphi != nullptr) (*dphi)(i, ntq + i) = (*phin)(i);
    }
  }
  for (int e = 0; e < ne; ++e) {
    (*phin)(lay_.off_e() + e) = params[2][e];
    if (dphi != nullptr) (*dphi)(lay_.off_e() + e, ntq + nr + e) = 1.0;
  }
}

bool NormalEquationCost::Evaluate(double const* const* params, double* residuals, double** jacobians) const {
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
    const int sizes[3] = {lay_.n_tq(), lay_.n_r(), lay_.n_e()};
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


Eigen::MatrixXd ModelMean(const ModelState& s, std::int64_t m) {
  const double md = static_cast<double>(m);
  Eigen::MatrixXd M = s.r_d / md + s.q_d * (md / 3.0);
  for (Eigen::Index f = 0; f < s.e.cols(); ++f) {
    if (s.e.col(f).isZero(0.0)) continue;
    M.diagonal() += s.e.col(f) * TermKernel(static_cast<int>(f), md, s.gm_tc_samples);
  }
  return M;
}

ModelState StateFromTheta(const Theta& th, const Layout& lay, const Scales& sc) {
  ModelState s;
  const int g = lay.g;
  if (lay.factor()) {
    Eigen::MatrixXd f;
    Eigen::VectorXd d;
    FactorFromTheta(th.lq.data(), lay, &f, &d);
    s.q_d = sc.q * (f * f.transpose());
    s.q_d.diagonal() += sc.q * d;
  } else {
    const Eigen::MatrixXd Lq = TriToMatrix(th.lq.data(), g);
    s.q_d = sc.q * Lq * Lq.transpose();
  }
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

}  // namespace vgyro::joint_internal
