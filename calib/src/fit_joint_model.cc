// The joint fit's parametrization (fit_joint_internal.h): the layout of phi, the extra-term kernels,
// the Cholesky maps theta -> phi with their Jacobians, the Ceres cost and the model states.
#include <algorithm>
#include <cmath>

#include <Eigen/Eigenvalues>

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
    case 1: return 1.0;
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

NormalEquationCost::NormalEquationCost(const Layout& lay, const Eigen::MatrixXd& uc, const Eigen::VectorXd& w)
    : lay_(lay), uc_(uc), w_(w) {
  set_num_residuals(lay.n_phi());
  mutable_parameter_block_sizes()->push_back(lay.n_q());
  mutable_parameter_block_sizes()->push_back(lay.n_r());
  if (lay.extra()) mutable_parameter_block_sizes()->push_back(lay.n_e());
}

// phin and its Jacobian (n_phi x n_theta, blocks in parameter-block order).
void NormalEquationCost::Map(double const* const* params, Eigen::VectorXd* phin, Eigen::MatrixXd* dphi) const {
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

}  // namespace vgyro::joint_internal
