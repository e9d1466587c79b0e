// Whittle maximum-likelihood fit by Fisher scoring (vgyro/calib/whittle.h, docs/calibration.md §7).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "vgyro/calib/whittle.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Parameter layout: [Q parameters][R parameters].
//   Q full:    vech(Q_d)
//   Q factor:  F (g x r lower trapezoid, column by column, rows k..g-1 of column k), then delta (g),
//              D = d_floor + exp(delta)
//   R diagonal: log r (g);  R full: vech(R_d)
struct Structure {
  int g = 0;
  bool factor = false;
  int rank = 0;
  bool full_r = false;
  Eigen::VectorXd d_floor;    // factor: D_i = d_floor_i + exp(delta_i) (the resolution floor; zeros allowed)
  Eigen::VectorXd delta_min;  // factor: lower bound of delta_i
  int nq() const { return factor ? g * rank - rank * (rank - 1) / 2 + g : g * (g + 1) / 2; }
  int nr() const { return full_r ? g * (g + 1) / 2 : g; }
  int n() const { return nq() + nr(); }
};

struct Unpacked {
  Eigen::MatrixXd q, r, f;  // f: factor loadings (factor only)
  Eigen::VectorXd d;        // specific variances (factor only)
  Eigen::VectorXd de;       // exp(delta) = D - d_floor = dD/ddelta (factor only)
};

Unpacked Unpack(const Structure& st, const Eigen::VectorXd& th) {
  const int g = st.g;
  Unpacked u;
  int p = 0;
  if (st.factor) {
    u.f = Eigen::MatrixXd::Zero(g, st.rank);
    for (int k = 0; k < st.rank; ++k) {
      for (int i = k; i < g; ++i) u.f(i, k) = th(p++);
    }
    u.de = th.segment(p, g).array().exp();
    u.d = st.d_floor + u.de;
    p += g;
    u.q = u.f * u.f.transpose();
    u.q.diagonal() += u.d;
  } else {
    u.q.resize(g, g);
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) u.q(i, j) = u.q(j, i) = th(p++);
    }
  }
  u.r = Eigen::MatrixXd::Zero(g, g);
  if (st.full_r) {
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) u.r(i, j) = u.r(j, i) = th(p++);
    }
  } else {
    for (int i = 0; i < g; ++i) u.r(i, i) = std::exp(th(p++));
  }
  return u;
}

// Derivatives of Q (rows 0..nq-1) or R (rows nq..) with respect to each parameter, each transformed by
// X -> U X U' (U = V', the basis where S_b is diagonal) and flattened column-major into a row.
void TransformedDerivatives(const Structure& st, const Eigen::VectorXd& th, const Unpacked& u,
                            const Eigen::MatrixXd& U, Eigen::MatrixXd* xq, Eigen::MatrixXd* yr) {
  const int g = st.g;
  xq->resize(st.nq(), g * g);
  yr->resize(st.nr(), g * g);
  auto sym_outer = [&](const Eigen::VectorXd& a, const Eigen::VectorXd& b, double scale, bool same, double* out) {
    Eigen::Map<Eigen::MatrixXd> m(out, g, g);
    if (same) {
      m.noalias() = scale * a * a.transpose();
    } else {
      m.noalias() = scale * (a * b.transpose() + b * a.transpose());
    }
  };
  Eigen::VectorXd row(g * g);
  int p = 0;
  auto put = [&](Eigen::MatrixXd* dst, int r) { dst->row(r) = row.transpose(); };
  if (st.factor) {
    const Eigen::MatrixXd w = U * u.f;  // transformed factor columns
    for (int k = 0; k < st.rank; ++k) {
      for (int i = k; i < g; ++i) {
        sym_outer(U.col(i), w.col(k), 1.0, false, row.data());
        put(xq, p++);
      }
    }
    for (int i = 0; i < g; ++i) {
      sym_outer(U.col(i), U.col(i), u.de(i), true, row.data());
      put(xq, p++);
    }
  } else {
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) {
        sym_outer(U.col(i), U.col(j), 1.0, i == j, row.data());
        put(xq, p++);
      }
    }
  }
  int q = 0;
  if (st.full_r) {
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) {
        sym_outer(U.col(i), U.col(j), 1.0, i == j, row.data());
        put(yr, q++);
      }
    }
  } else {
    for (int i = 0; i < g; ++i) {
      sym_outer(U.col(i), U.col(i), std::exp(th(st.nq() + i)), true, row.data());
      put(yr, q++);
    }
  }
}

// Jacobian of vech(Q) (P x nq) and vech(R) (P x nr) in the original coordinates.
void VechJacobians(const Structure& st, const Eigen::VectorXd& th, const Unpacked& u, Eigen::MatrixXd* jq,
                   Eigen::MatrixXd* jr) {
  const int g = st.g, P = g * (g + 1) / 2;
  *jq = Eigen::MatrixXd::Zero(P, st.nq());
  *jr = Eigen::MatrixXd::Zero(P, st.nr());
  int p = 0;
  if (st.factor) {
    for (int k = 0; k < st.rank; ++k) {
      for (int i = k; i < g; ++i) {
        // d(F F')/dF_ik = e_i f_k' + f_k e_i'
        for (int l = 0; l < g; ++l) (*jq)(VechIndex(i, l, g), p) += (l == i ? 2.0 : 1.0) * u.f(l, k);
        ++p;
      }
    }
    for (int i = 0; i < g; ++i) (*jq)(VechIndex(i, i, g), p++) = u.de(i);
  } else {
    for (int v = 0; v < P; ++v) (*jq)(v, v) = 1.0;
  }
  if (st.full_r) {
    for (int v = 0; v < P; ++v) (*jr)(v, v) = 1.0;
  } else {
    for (int i = 0; i < g; ++i) (*jr)(VechIndex(i, i, g), i) = std::exp(th(st.nq() + i));
  }
}

// The data in a reference basis: with L0_b = chol(S0_b) at the initial model, I0_b = L0^-1 I_b L0^-T.
// NLL relative to the reference, sum_b n_b [log det(L0^-1 S_b L0^-T) + tr(S_b^-1 I_b) - g], keeps the
// sums small (the absolute NLL is ~1e9 at N = 1e7, too large for 1e-6 comparisons in double).
struct Data {
  const WhittleSpectrum* sp = nullptr;
  int g = 0, nb = 0;
  std::vector<Eigen::MatrixXd> l0;  // lower Cholesky factors of S0_b
  std::vector<Eigen::MatrixXd> i0;  // L0^-1 I_b L0^-T
  // For the NLL in the basis where Q and R are diagonal together (Nll):
  Eigen::MatrixXd pvec;             // g^2 x nb: column b = vec(I_b)
  std::vector<double> ref;          // log det S0_b - log det R0 + g
  double log_det_r0 = 0.0;
  double count_total = 0.0;         // sum_b n_b
};

// log det R, or false when R is not positive definite.
bool LogDetR(const Eigen::MatrixXd& r, bool full_r, double* out) {
  double s = 0.0;
  if (full_r) {
    Eigen::LLT<Eigen::MatrixXd> llt(r);
    if (llt.info() != Eigen::Success) return false;
    for (Eigen::Index i = 0; i < r.rows(); ++i) {
      const double l = llt.matrixLLT()(i, i);
      if (!(l > 0.0)) return false;
      s += 2.0 * std::log(l);
    }
  } else {
    for (Eigen::Index i = 0; i < r.rows(); ++i) {
      if (!(r(i, i) > 0.0)) return false;
      s += std::log(r(i, i));
    }
  }
  *out = s;
  return std::isfinite(s);
}

// The NLL bin by bin through Cholesky factors of S_b (the reference computation; Nll's fallback).
double NllCholesky(const Data& data, const Structure& st, const Unpacked& u) {
  const int g = data.g;
  // An unstructured Q must be positive definite: with single-ordinate bins (rank-2 periodograms) and
  // g > 2 the Whittle likelihood of an indefinite Q is unbounded below (S_1 = Q + a_1 R can approach
  // singularity in a direction the lowest bin does not see while every other S_b stays positive
  // definite). A factor Q = F F' + diag(D), D = exp(delta), is positive semi-definite by construction,
  // so S_b >= a_b R stays positive definite and the likelihood bounded; a Cholesky test of F F' + D
  // would fail to rounding when some D_i is far below the factor variance, which is a legitimate
  // (if poorly determined) point, not an invalid one.
  if (st.factor) {
    if (!u.d.allFinite() || !(u.d.minCoeff() > 0.0)) return kInf;
  } else {
    Eigen::LLT<Eigen::MatrixXd> qllt(u.q);
    if (qllt.info() != Eigen::Success) return kInf;
  }
  double total = 0.0;
  Eigen::MatrixXd s(g, g);
  for (int b = 0; b < data.nb; ++b) {
    s = u.q + data.sp->a[b] * u.r;
    const auto l0 = data.l0[b].triangularView<Eigen::Lower>();
    Eigen::MatrixXd m = l0.solve(s);
    m = l0.solve(m.transpose()).eval();  // L0^-1 S L0^-T
    Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (m + m.transpose()));
    if (llt.info() != Eigen::Success) return kInf;
    double logdet = 0.0;
    const Eigen::MatrixXd& lm = llt.matrixLLT();
    for (int i = 0; i < g; ++i) {
      if (!(lm(i, i) > 0.0)) return kInf;
      logdet += 2.0 * std::log(lm(i, i));
    }
    const double tr = llt.solve(data.i0[b]).trace();
    total += data.sp->count[b] * (logdet + tr - g);
  }
  return std::isfinite(total) ? total : kInf;
}

// The same NLL in the basis that diagonalizes R and Q together: with L L' = R, L^-1 Q L^-T = X diag(lam) X'
// and V = L^-T X (V'RV = I, V'QV = diag(lam)), S_b = V^-T diag(lam + a_b) V^-1, so
//   log det S_b = log det R + sum_i log(lam_i + a_b),  tr(S_b^-1 I_b) = sum_i v_i' I_b v_i / (lam_i + a_b),
// one g x g eigendecomposition and one (g x g^2) (g^2 x nb) product per evaluation instead of nb Cholesky
// factorizations and triangular solves (the line searches' cost: 85% of the fit at g = 6). The reference
// terms (log det S0_b - log det R0) are per-bin constants, and n_total (log det R - log det R0) is small
// near the start and the optimum, so the sums stay as small as in NllCholesky.
double Nll(const Data& data, const Structure& st, const Unpacked& u) {
  const int g = data.g;
  if (!u.q.allFinite() || !u.r.allFinite()) return kInf;
  if (st.factor) {
    if (!u.d.allFinite() || !(u.d.minCoeff() > 0.0)) return kInf;
  } else {
    Eigen::LLT<Eigen::MatrixXd> qllt(u.q);
    if (qllt.info() != Eigen::Success) return kInf;
  }
  double log_det_r = 0.0;
  if (!LogDetR(u.r, st.full_r, &log_det_r)) return NllCholesky(data, st, u);
  Eigen::MatrixXd c(g, g), linv(g, g);  // C = L^-1 Q L^-T
  if (st.full_r) {
    Eigen::LLT<Eigen::MatrixXd> rllt(u.r);
    linv = rllt.matrixL().solve(Eigen::MatrixXd::Identity(g, g));
    c.noalias() = linv * u.q * linv.transpose();
  } else {
    const Eigen::VectorXd is = u.r.diagonal().cwiseSqrt().cwiseInverse();
    linv = is.asDiagonal();
    c = is.asDiagonal() * u.q * is.asDiagonal();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (c + c.transpose()));
  if (es.info() != Eigen::Success) return NllCholesky(data, st, u);
  const Eigen::VectorXd lam = es.eigenvalues();
  const Eigen::MatrixXd v = linv.transpose() * es.eigenvectors();
  Eigen::MatrixXd w(g * g, g);  // column i = vec(v_i v_i')
  for (int i = 0; i < g; ++i) {
    Eigen::Map<Eigen::MatrixXd>(w.col(i).data(), g, g).noalias() = v.col(i) * v.col(i).transpose();
  }
  const Eigen::MatrixXd t = w.transpose() * data.pvec;  // t(i, b) = v_i' I_b v_i
  double total = data.count_total * (log_det_r - data.log_det_r0);
  for (int b = 0; b < data.nb; ++b) {
    const double a = data.sp->a[b];
    double term = -data.ref[b];
    for (int i = 0; i < g; ++i) {
      const double s = lam(i) + a;
      if (!(s > 0.0)) return kInf;
      term += std::log(s) + t(i, b) / s;
    }
    total += data.sp->count[b] * term;
  }
  return std::isfinite(total) ? total : kInf;
}

struct ScoringWork {
  Eigen::VectorXd grad;
  Eigen::MatrixXd fisher;
};

// Gradient and Fisher information of the NLL at th, in the basis that diagonalizes R and Q together.
bool GradientAndFisher(const Data& data, const Structure& st, const Eigen::VectorXd& th, ScoringWork* w) {
  const int g = st.g;
  const Unpacked u = Unpack(st, th);
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(u.q, u.r);  // Q v = lambda R v, V'RV = I
  if (ges.info() != Eigen::Success) return false;
  const Eigen::VectorXd lam = ges.eigenvalues();
  const Eigen::MatrixXd V = ges.eigenvectors();
  const Eigen::MatrixXd U = V.transpose();
  Eigen::ArrayXXd c0 = Eigen::ArrayXXd::Zero(g, g), c1 = c0, c2 = c0, e0 = c0, e1 = c0;
  Eigen::ArrayXd s(g);
  for (int b = 0; b < data.nb; ++b) {
    const double a = data.sp->a[b], n = data.sp->count[b];
    s = lam.array() + a;
    if ((s <= 0.0).any()) return false;
    const Eigen::ArrayXXd wgt = n * (s.inverse().matrix() * s.inverse().matrix().transpose()).array();
    Eigen::ArrayXXd resid = -(V.transpose() * data.sp->periodogram[b] * V).array();  // S~ - J, S~ = diag(s)
    resid.matrix().diagonal() += s.matrix();
    c0 += wgt;
    c1 += a * wgt;
    c2 += a * a * wgt;
    e0 += wgt * resid;
    e1 += a * wgt * resid;
  }
  Eigen::MatrixXd xq, yr;
  TransformedDerivatives(st, th, u, U, &xq, &yr);
  const Eigen::Map<const Eigen::VectorXd> c0v(c0.data(), g * g), c1v(c1.data(), g * g), c2v(c2.data(), g * g),
      e0v(e0.data(), g * g), e1v(e1.data(), g * g);
  const int nq = st.nq(), nr = st.nr();
  w->grad.resize(nq + nr);
  w->grad.head(nq) = xq * e0v;
  w->grad.tail(nr) = yr * e1v;
  w->fisher.resize(nq + nr, nq + nr);
  const Eigen::MatrixXd xq0 = xq * c0v.asDiagonal();
  w->fisher.topLeftCorner(nq, nq).noalias() = xq0 * xq.transpose();
  w->fisher.topRightCorner(nq, nr).noalias() = xq * c1v.asDiagonal() * yr.transpose();
  w->fisher.bottomLeftCorner(nr, nq) = w->fisher.topRightCorner(nq, nr).transpose();
  w->fisher.bottomRightCorner(nr, nr).noalias() = yr * c2v.asDiagonal() * yr.transpose();
  return w->grad.allFinite() && w->fisher.allFinite();
}

// Solves (F + mu diag F) x = v with Jacobi scaling and a tiny ridge (a factor model can make F
// singular); mu > 0 is Levenberg-Marquardt damping.
Eigen::VectorXd SolveFisher(const Eigen::MatrixXd& f, const Eigen::VectorXd& v, double mu = 0.0) {
  const Eigen::VectorXd d = f.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  Eigen::MatrixXd fs = d.asDiagonal() * f * d.asDiagonal();
  fs.diagonal().array() += 1e-10 + mu;
  Eigen::LDLT<Eigen::MatrixXd> ldlt(fs);
  return d.asDiagonal() * ldlt.solve(d.asDiagonal() * v);
}

// Pseudo-inverse of the Fisher information (Jacobi scaled; eigenvalues below 1e-10 of the largest dropped).
Eigen::MatrixXd InverseFisher(const Eigen::MatrixXd& f) {
  const Eigen::VectorXd d = f.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd fs = d.asDiagonal() * f * d.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (fs + fs.transpose()));
  const double top = es.eigenvalues().maxCoeff();
  Eigen::VectorXd inv = es.eigenvalues();
  for (Eigen::Index i = 0; i < inv.size(); ++i) inv(i) = inv(i) > 1e-10 * top ? 1.0 / inv(i) : 0.0;
  return d.asDiagonal() * es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose() * d.asDiagonal();
}

struct FitOutcome {
  Structure st;
  Eigen::VectorXd th;
  double nll = kInf;
  int iterations = 0;
  bool converged = false;
  bool abandoned = false;  // stopped early: it could no longer beat the best criterion value (see Score)
  double decrement = 0.0;
};

// Factor models: delta_i >= delta_min_i (exp(delta) below 1e-6 of the resolution level a_min R_ii is
// immaterial next to the floor, and keeps exp(2 delta) in the Fisher information from underflowing).
Eigen::VectorXd Clamp(const Structure& st, Eigen::VectorXd th) {
  if (st.factor) {
    const int off = st.nq() - st.g;
    for (int i = 0; i < st.g; ++i) th(off + i) = std::max(th(off + i), st.delta_min(i));
  }
  return th;
}

// crit_to_beat: a candidate whose criterion 2 NLL / kappa + penalty p (AIC: penalty 2; BIC: ln K), even after
// a further decrease of 10 times the current Newton decrement (the quadratic model's prediction of what is
// left), stays above this value by more than 10 is abandoned (ranks that do not fit took 50-200 iterations
// to converge to a worse value).
FitOutcome Score(const Data& data, const Structure& st, Eigen::VectorXd th, const WhittleOptions& opt,
                 double crit_to_beat = kInf, double penalty = 2.0) {
  FitOutcome out;
  out.st = st;
  th = Clamp(st, th);
  double nll = Nll(data, st, Unpack(st, th));
  ScoringWork w;
  for (int it = 0; it < opt.max_iterations && std::isfinite(nll); ++it) {
    out.iterations = it + 1;
    if (!GradientAndFisher(data, st, th, &w)) break;
    if (st.factor) {
      // Active lower bounds: a delta_i at delta_min_i that the gradient pushes further down is held
      // fixed for this step (its Fisher row ~ exp(2 delta_i) underflows; the Jacobi-scaled solve would
      // otherwise send it to +-1e6 and stall the line search, measured on the 28-gyro design array).
      const int off = st.nq() - st.g;
      for (int i = 0; i < st.g; ++i) {
        const int p = off + i;
        if (th(p) <= st.delta_min(i) + 1e-9 && w.grad(p) > 0.0) {
          w.fisher.row(p).setZero();
          w.fisher.col(p).setZero();
          w.fisher(p, p) = 1.0;
          w.grad(p) = 0.0;
        }
      }
    }
    const Eigen::VectorXd step = -SolveFisher(w.fisher, w.grad);
    const double dec = -0.5 * w.grad.dot(step);  // expected NLL decrease of the full step
    out.decrement = dec;
    if (!std::isfinite(dec)) break;
    if (dec < opt.tolerance) {
      out.converged = true;
      break;
    }
    if (it >= 5 && std::isfinite(crit_to_beat) &&
        2.0 * (nll - 10.0 * dec) / data.sp->variance_inflation + penalty * st.n() > crit_to_beat + 10.0) {
      out.abandoned = true;
      break;
    }
    double t = 1.0;
    bool accepted = false;
    for (int h = 0; h < 30; ++h, t *= 0.5) {
      const Eigen::VectorXd cand = Clamp(st, th + t * step);
      const double v = Nll(data, st, Unpack(st, cand));
      if (v <= nll) {
        th = cand;
        nll = v;
        accepted = true;
        break;
      }
    }
    // Step halving failed: the scoring direction is poor (a nearly singular Fisher block, e.g. a
    // specific variance at its floor or a loading column near zero). Levenberg-Marquardt damping
    // turns the step towards the (Jacobi-scaled) gradient; mu grows tenfold per try.
    for (double mu = 1e-3; !accepted && mu <= 1e4; mu *= 10.0) {
      const Eigen::VectorXd dstep = -SolveFisher(w.fisher, w.grad, mu);
      double td = 1.0;
      for (int h = 0; h < 6; ++h, td *= 0.5) {
        const Eigen::VectorXd cand = Clamp(st, th + td * dstep);
        const double v = Nll(data, st, Unpack(st, cand));
        if (v < nll) {
          th = cand;
          nll = v;
          accepted = true;
          break;
        }
      }
    }
    if (!accepted) {
      // No decrease along the scoring direction: at the optimum to rounding (or stuck on a boundary).
      out.converged = dec < 1e3 * opt.tolerance;
      break;
    }
  }
  out.th = th;
  out.nll = nll;
  return out;
}

// Weighted least squares of y_b on [1, a_b] with weights w_b: the sums of the 2 x 2 normal equations, then
// intercept c0 and slope c1 (false, nothing written, when the normal matrix is not positive definite).
struct LineFit {
  double s00 = 0, s01 = 0, s11 = 0, t0 = 0, t1 = 0;
  void Add(double w, double a, double y) {
    s00 += w;
    s01 += w * a;
    s11 += w * a * a;
    t0 += w * y;
    t1 += w * a * y;
  }
  bool Solve(double* c0, double* c1) const {
    const double det = s00 * s11 - s01 * s01;
    if (!(det > 0.0)) return false;
    *c0 = (s11 * t0 - s01 * t1) / det;
    *c1 = (s00 * t1 - s01 * t0) / det;
    return true;
  }
};

// Start: per entry, weighted least squares of I_b,ij on [1, a_b] (IRLS on the diagonal).
Status Initialize(const WhittleSpectrum& sp, bool full_r, Eigen::MatrixXd* q0, Eigen::MatrixXd* r0) {
  const int g = sp.num_gyros(), nb = static_cast<int>(sp.count.size());
  Eigen::VectorXd q(g), r(g);
  // The white-noise start from the bins above 0.5 rad/sample, or above half the highest frequency when a
  // frequency mask (whittle_mask.h) has left out the top of the spectrum.
  const double w_white = std::min(0.5, 0.5 * *std::max_element(sp.omega.begin(), sp.omega.end()));
  for (int i = 0; i < g; ++i) {
    double num = 0.0, den = 0.0;
    for (int b = 0; b < nb; ++b) {
      if (sp.omega[b] > w_white) {
        num += sp.count[b] * sp.periodogram[b](i, i);
        den += sp.count[b] * sp.a[b];
      }
    }
    r(i) = den > 0.0 ? num / den : 0.0;
    if (!(r(i) > 0.0) || !std::isfinite(r(i))) {
      const std::string name = GyroNameOr(sp.gyro_names, i);
      return FailedPreconditionError("whittle: gyro " + name + " has no white noise (constant or degenerate record)");
    }
    double sl = 0.0, nl = 0.0;
    for (int b = 0; b < std::max(1, nb / 10); ++b) {
      sl += sp.count[b] * (sp.periodogram[b](i, i) - sp.a[b] * r(i));
      nl += sp.count[b];
    }
    const double tiny = 1e-12 * r(i);
    q(i) = std::max(sl / nl, tiny);
    for (int it = 0; it < 10; ++it) {
      LineFit fit;
      for (int b = 0; b < nb; ++b) {
        const double m = q(i) + sp.a[b] * r(i);
        fit.Add(sp.count[b] / (m * m), sp.a[b], sp.periodogram[b](i, i));
      }
      double qn = 0.0, rn = 0.0;
      if (!fit.Solve(&qn, &rn)) break;
      q(i) = std::max(qn, tiny);
      if (rn > 0.0) r(i) = rn;
    }
  }
  *q0 = q.asDiagonal();
  *r0 = r.asDiagonal();
  for (int i = 0; i < g; ++i) {
    for (int j = i + 1; j < g; ++j) {
      LineFit fit;
      for (int b = 0; b < nb; ++b) {
        const double a = sp.a[b];
        fit.Add(sp.count[b] / ((q(i) + a * r(i)) * (q(j) + a * r(j))), a, sp.periodogram[b](i, j));
      }
      double qij = 0.0, rij = 0.0;
      if (!fit.Solve(&qij, &rij)) continue;
      (*q0)(i, j) = (*q0)(j, i) = qij;
      if (full_r) (*r0)(i, j) = (*r0)(j, i) = rij;
    }
  }
  // Positive definite: eigenvalues of R^-1/2 Q R^-1/2 (and of R) clipped at small floors.
  auto clip = [](const Eigen::MatrixXd& m, double floor_frac) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(m);
    const double floor = floor_frac * m.diagonal().mean();
    return Eigen::MatrixXd(es.eigenvectors() * es.eigenvalues().cwiseMax(floor).asDiagonal() *
                           es.eigenvectors().transpose());
  };
  if (full_r) *r0 = clip(*r0, 1e-3);
  const Eigen::VectorXd rs = r0->diagonal().cwiseSqrt();
  const Eigen::MatrixXd qn = rs.cwiseInverse().asDiagonal() * *q0 * rs.cwiseInverse().asDiagonal();
  *q0 = rs.asDiagonal() * clip(qn, 1e-3) * rs.asDiagonal();
  return OkStatus();
}

// R's parameters into th from index *p on: vech of a full R, or the log variances of a diagonal one.
void PackR(const Structure& st, const Eigen::MatrixXd& r, Eigen::VectorXd* th, int* p) {
  const int g = st.g;
  if (st.full_r) {
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) (*th)((*p)++) = r(i, j);
    }
  } else {
    for (int i = 0; i < g; ++i) (*th)((*p)++) = std::log(r(i, i));
  }
}

Eigen::VectorXd PackFull(const Structure& st, const Eigen::MatrixXd& q, const Eigen::MatrixXd& r) {
  const int g = st.g;
  Eigen::VectorXd th(st.n());
  int p = 0;
  for (int j = 0; j < g; ++j) {
    for (int i = j; i < g; ++i) th(p++) = q(i, j);
  }
  PackR(st, r, &th, &p);
  return th;
}

// The factor part of th, from index 0: F (g x k) turned lower trapezoidal (F' = Qr Rr, so F Qr = Rr' has the same
// F F'; *f is replaced by it), its loadings column by column from the diagonal down, then log(max(d_i - floor_i,
// 1e-2 ref_i)). Returns the next index.
int PackFactorLoadings(const Structure& st, Eigen::MatrixXd* f, const Eigen::VectorXd& d, const Eigen::VectorXd& ref,
                       Eigen::VectorXd* th) {
  const int g = st.g, k = st.rank;
  if (k > 0) {
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(f->transpose());
    const Eigen::MatrixXd rr = qr.matrixQR().triangularView<Eigen::Upper>();
    *f = rr.transpose().leftCols(k);
  }
  int p = 0;
  for (int c = 0; c < k; ++c) {
    for (int i = c; i < g; ++i) (*th)(p++) = (*f)(i, c);
  }
  for (int i = 0; i < g; ++i) (*th)(p++) = std::log(std::max(d(i) - st.d_floor(i), 1e-2 * ref(i)));
  return p;
}

// Factor start from a full Q: principal-factor iterations, then F rotated to lower-trapezoidal form.
Eigen::VectorXd PackFactor(const Structure& st, const Eigen::MatrixXd& qfull, const Eigen::MatrixXd& r) {
  const int g = st.g, k = st.rank;
  const Eigen::VectorXd dq = qfull.diagonal().cwiseMax(1e-300);
  Eigen::VectorXd d = 0.5 * dq;
  Eigen::MatrixXd f = Eigen::MatrixXd::Zero(g, k);
  for (int it = 0; it < (k > 0 ? 30 : 0); ++it) {
    Eigen::MatrixXd m = qfull;
    m.diagonal() -= d;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(m);
    for (int c = 0; c < k; ++c) {
      const double l = std::max(es.eigenvalues()(g - 1 - c), 0.0);
      f.col(c) = es.eigenvectors().col(g - 1 - c) * std::sqrt(l);
    }
    d = (dq - f.rowwise().squaredNorm()).cwiseMax(1e-2 * dq);
  }
  if (k == 0) d = dq;
  Eigen::VectorXd th(st.n());
  int p = PackFactorLoadings(st, &f, d, d, &th);
  PackR(st, r, &th, &p);
  return th;
}

// Warm start of rank r + 1 from a rank-r fit: its loadings plus the leading eigenvector of the
// full-Q start's residual Q0 - (F F' + D) (at least a small column: a zero column is a saddle of the
// likelihood), its R; then rotated to lower-trapezoidal form. With the same parameters plus one
// column, the rank-(r+1) likelihood starts at (nearly) the rank-r optimum, so nested fits cannot
// end above each other.
Eigen::VectorXd PackFactorFrom(const Structure& st, const FitOutcome& prev, const Eigen::MatrixXd& qfull) {
  const int g = st.g, k = st.rank;
  const Unpacked u = Unpack(prev.st, prev.th);
  Eigen::MatrixXd m = qfull - u.q;
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(0.5 * (m + m.transpose()));
  const double l = std::max(es.eigenvalues()(g - 1), 0.1 * u.de.mean());
  Eigen::MatrixXd f(g, k);
  if (k > 1) f.leftCols(k - 1) = u.f;
  f.col(k - 1) = es.eigenvectors().col(g - 1) * std::sqrt(l);
  Eigen::VectorXd d = u.d - f.col(k - 1).cwiseAbs2();
  d = d.cwiseMax(st.d_floor + 0.5 * u.de);
  Eigen::VectorXd th(st.n());
  PackFactorLoadings(st, &f, d, u.de, &th);
  th.tail(st.nr()) = prev.th.tail(prev.st.nr());
  return th;
}

int LedermannBound(int g) {
  int r = 0;
  while ((g - (r + 1)) * (g - (r + 1)) >= g + (r + 1)) ++r;
  return r;
}

}  // namespace

StatusOr<WhittleFitResult> FitWhittle(const WhittleSpectrum& sp, const WhittleOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const auto t_start = std::chrono::steady_clock::now();
  const int g = sp.num_gyros(), nb = static_cast<int>(sp.count.size());
  if (g < 1 || nb < 8) return InvalidArgumentError("whittle: the spectrum is empty or has fewer than 8 bins");
  for (const auto& m : sp.periodogram) {
    if (m.rows() != g || m.cols() != g || !m.allFinite()) {
      return InvalidArgumentError("whittle: the binned periodograms are not all finite g x g matrices");
    }
  }
  // A duplicated channel: |correlation| > 1 - 1e-6 in every bin.
  for (int i = 0; i < g; ++i) {
    for (int j = i + 1; j < g; ++j) {
      bool dup = true;
      for (int b = 0; b < nb && dup; ++b) {
        const auto& m = sp.periodogram[b];
        dup = std::abs(m(i, j)) > (1.0 - 1e-6) * std::sqrt(m(i, i) * m(j, j));
      }
      if (dup) {
        return FailedPreconditionError("whittle: gyros " + std::to_string(i) + " and " + std::to_string(j) +
                                       " are perfectly correlated at every frequency (a duplicated channel?)");
      }
    }
  }
  Eigen::MatrixXd q0, r0;
  VGYRO_RETURN_IF_ERROR(Initialize(sp, options.full_r, &q0, &r0));

  Data data;
  data.sp = &sp;
  data.g = g;
  data.nb = nb;
  for (int b = 0; b < nb; ++b) {
    Eigen::LLT<Eigen::MatrixXd> llt(q0 + sp.a[b] * r0);
    if (llt.info() != Eigen::Success) return InternalError("whittle: the initial model is not positive definite");
    const Eigen::MatrixXd l = llt.matrixL();
    data.l0.push_back(l);
    Eigen::MatrixXd t = l.triangularView<Eigen::Lower>().solve(sp.periodogram[b]);
    data.i0.push_back(l.triangularView<Eigen::Lower>().solve(t.transpose()));
  }
  if (!LogDetR(r0, options.full_r, &data.log_det_r0)) {
    return InternalError("whittle: the initial R is not positive definite");
  }
  data.pvec.resize(g * g, nb);
  data.ref.resize(nb);
  for (int b = 0; b < nb; ++b) {
    data.pvec.col(b) = Eigen::Map<const Eigen::VectorXd>(sp.periodogram[b].data(), g * g);
    double ld = 0.0;
    for (int i = 0; i < g; ++i) ld += 2.0 * std::log(data.l0[b](i, i));
    data.ref[b] = ld - data.log_det_r0 + g;
    data.count_total += sp.count[b];
  }

  // Resolution floor of the specific variances: D_i >= specific_floor * a_min * R_ii (R from the
  // start, which the high-frequency bins determine to a fraction of a per cent). a_min R_ii is gyro
  // i's white-noise level in the lowest Fourier ordinate; a specific variance well below it changes no
  // expected periodogram entry, so the record cannot tell it from zero. Without the floor the maximum
  // likelihood often sits on that boundary (a Heywood case, D_i -> 0: measured on 28-gyro factor
  // arrays, half the D_i at 1e-296 of the truth with a likelihood p/2 below the truth's, i.e. a
  // genuine optimum), and the OLC weights of such a Q put unbounded weight on those gyros.
  const double a_min = *std::min_element(sp.a.begin(), sp.a.end());
  const Eigen::VectorXd d_floor = options.specific_floor * a_min * r0.diagonal();
  const Eigen::VectorXd delta_min = (1e-6 * a_min * r0.diagonal()).array().log().matrix();
  const double log_n = std::log(static_cast<double>(std::max<std::int64_t>(sp.num_frequencies, 2)));
  WhittleFitResult res;
  std::vector<FitOutcome> fits;
  auto add_candidate = [&](const FitOutcome& fo) {
    WhittleCandidate c;
    c.structure = fo.st.factor ? "factor" : "full";
    c.rank = fo.st.factor ? fo.st.rank : g;
    c.nll = fo.nll;
    c.num_parameters = fo.st.n() - (fo.st.factor ? 0 : 0);
    c.bic = 2.0 * fo.nll / sp.variance_inflation + c.num_parameters * log_n;
    c.aic = 2.0 * fo.nll / sp.variance_inflation + 2.0 * c.num_parameters;
    c.iterations = fo.iterations;
    c.converged = fo.converged;
    c.abandoned = fo.abandoned;
    if (std::isfinite(fo.nll)) {
      const Unpacked u = Unpack(fo.st, fo.th);
      if (fo.st.factor) {
        c.q_positive_definite = u.d.allFinite() && u.d.minCoeff() > 0.0;
      } else {
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(u.q, Eigen::EigenvaluesOnly);
        c.q_positive_definite = es.eigenvalues().minCoeff() > 0.0;
      }
    }
    res.candidates.push_back(c);
    fits.push_back(fo);
  };
  Structure full_st{g, false, 0, options.full_r, Eigen::VectorXd(), Eigen::VectorXd()};
  Eigen::MatrixXd q_base = q0, r_base = r0;
  const bool want_full = options.q_structure != QStructure::kFactor || options.factor_rank < 0;
  if (want_full) {
    FitOutcome fo = Score(data, full_st, PackFull(full_st, q0, r0), options);
    add_candidate(fo);
  }
  if (options.q_structure != QStructure::kFull) {
    const int rmax = std::min(options.max_factor_rank, LedermannBound(g));
    int r_lo = 0, r_hi = rmax;
    if (options.q_structure == QStructure::kFactor && options.factor_rank >= 0) {
      if (options.factor_rank > LedermannBound(g)) {
        return InvalidArgumentError("whittle: factor rank " + std::to_string(options.factor_rank) +
                                    " is not identifiable for " + std::to_string(g) + " gyros (at most " +
                                    std::to_string(LedermannBound(g)) + ")");
      }
      r_lo = r_hi = options.factor_rank;
    }
    const bool by_bic = options.rank_criterion == WhittleOptions::RankCriterion::kBic;
    const double penalty = by_bic ? log_n : 2.0;
    double best_crit = kInf;
    int worse = 0;
    const FitOutcome* prev = nullptr;
    FitOutcome prev_store;
    for (int r = r_lo; r <= r_hi; ++r) {
      Structure st{g, true, r, options.full_r, d_floor, delta_min};
      // Two starts (principal factors of the full-Q start; the rank r - 1 fit plus a column): the one
      // with the lower likelihood is scored.
      Eigen::VectorXd th0 = PackFactor(st, q_base, r_base);
      if (prev != nullptr && r > 0) {
        Eigen::VectorXd th1 = PackFactorFrom(st, *prev, q_base);
        if (Nll(data, st, Unpack(st, th1)) < Nll(data, st, Unpack(st, th0))) th0 = th1;
      }
      // The criterion here is relative (the NLL is relative to the start's reference), as in add_candidate.
      FitOutcome fo = Score(data, st, th0, options, best_crit, penalty);
      prev_store = fo;
      prev = &prev_store;
      add_candidate(fo);
      const double crit = by_bic ? res.candidates.back().bic : res.candidates.back().aic;
      if (crit < best_crit) {
        best_crit = crit;
        worse = 0;
      } else if (++worse >= 2) {
        break;  // the criterion rose twice in a row: larger ranks are not supported
      }
    }
  }
  // Selection, in two steps (docs/calibration.md section 7, "The rank criterion"; kappa the taper's
  // variance inflation, K the Fourier frequencies):
  // 1. the factor rank: the smallest BIC = 2 NLL / kappa + p ln K (RankCriterion::kAic: the smallest AIC).
  //    A factor model of rank r + 1 at a rank-r truth is not a regular extension: the extra column's
  //    direction is not identified at the truth, so its likelihood ratio is a maximum over directions and
  //    far exceeds the chi^2 of its parameter count on which AIC's penalty 2 p rests (measured on the 28-gyro
  //    factor array, N = 1e7: rank 3 against the true rank 2 gains 2 dNLL ~ 48 for 26 parameters, and AIC
  //    chose rank 4 on one seed of ten, costing 0.06 of efficiency). BIC's penalty grows with ln K.
  // 2. with kAuto, that factor model against the unstructured Q by AIC = 2 NLL / kappa + 2 p: a factor
  //    model is an interior point of the unstructured Q's space (a regular comparison), and BIC's ln K = 13
  //    per parameter picks rank 1 over the (true) unstructured Q of the 6-gyro array (efficiency 0.91
  //    against 0.94), because the information on Q grows with the low-frequency ordinates, not with K;
  //    AIC targets the prediction loss, which is what the OLC weights need.
  // The likelihood-ratio test against the unstructured Q is reported as evidence.
  int best = -1;
  int full_idx = -1;
  for (size_t k = 0; k < fits.size(); ++k) {
    if (!fits[k].st.factor && std::isfinite(res.candidates[k].nll)) full_idx = static_cast<int>(k);
  }
  if (full_idx >= 0) {
    const double nll_full = res.candidates[full_idx].nll;
    for (size_t k = 0; k < fits.size(); ++k) {
      WhittleCandidate& c = res.candidates[k];
      if (!fits[k].st.factor || !std::isfinite(c.nll)) continue;
      c.lrt_dof = res.candidates[full_idx].num_parameters - c.num_parameters;
      c.lrt_statistic = std::max(0.0, 2.0 * (c.nll - nll_full) / sp.variance_inflation);
      c.lrt_critical = c.lrt_dof > 0 ? ChiSquareUpperQuantile(options.lrt_alpha, c.lrt_dof) : 0.0;
    }
  }
  {
    const bool by_bic = options.rank_criterion == WhittleOptions::RankCriterion::kBic;
    auto eligible = [&](size_t k) {
      const WhittleCandidate& c = res.candidates[k];
      return std::isfinite(c.aic) && std::isfinite(c.bic) && c.q_positive_definite;
    };
    int best_factor = -1, best_full = -1;
    for (size_t k = 0; k < fits.size(); ++k) {
      if (!eligible(k)) continue;
      const WhittleCandidate& c = res.candidates[k];
      if (c.structure == "factor") {
        const double v = by_bic ? c.bic : c.aic;
        if (best_factor < 0 || v < (by_bic ? res.candidates[best_factor].bic : res.candidates[best_factor].aic)) {
          best_factor = static_cast<int>(k);
        }
      } else {
        best_full = static_cast<int>(k);
      }
    }
    if (options.q_structure == QStructure::kFactor) {
      best = best_factor;
    } else if (options.q_structure == QStructure::kFull) {
      best = best_full;
    } else {
      best = best_factor;
      if (best_full >= 0 && (best < 0 || res.candidates[best_full].aic < res.candidates[best].aic)) best = best_full;
    }
  }
  if (best < 0) return InternalError("whittle: no candidate model could be fitted");
  const FitOutcome& fo = fits[best];
  const Structure& st = fo.st;
  const Unpacked u = Unpack(st, fo.th);
  res.r_d = u.r;
  res.q_d = u.q;
  res.q_structure = st.factor ? "factor" : "full";
  res.factor_rank = st.factor ? st.rank : 0;
  if (st.factor) {
    res.factor_loadings_d = u.f;
    res.specific_d = u.d;
  }
  {
    std::ostringstream os;
    os.precision(6);
    os << "Q structure " << res.q_structure;
    if (st.factor) os << " rank " << st.rank;
    os << " selected (factor rank by "
       << (options.rank_criterion == WhittleOptions::RankCriterion::kBic ? "BIC" : "AIC")
       << ", factor against unstructured by AIC); per candidate dAIC (2 NLL/kappa + 2 p), dBIC (2 NLL/kappa + p ln "
       << sp.num_frequencies
       << ") relative to the selected one, and the likelihood-ratio statistic against the unstructured Q / its chi^2 "
          "critical value at level "
       << options.lrt_alpha << " (dof):";
    for (const auto& c : res.candidates) {
      os << " " << (c.structure == "full" ? std::string("full") : "r" + std::to_string(c.rank));
      os << " dAIC " << (c.aic - res.candidates[best].aic) << " dBIC " << (c.bic - res.candidates[best].bic);
      if (c.structure == "factor" && c.lrt_dof > 0) {
        os << " LR " << c.lrt_statistic << "/" << c.lrt_critical << " (" << c.lrt_dof << ")";
      }
      os << ";";
      if (c.abandoned) {
        os << " (abandoned: its criterion could not reach the best)";
      } else if (!c.converged) {
        os << " (not converged)";
      }
      if (!c.q_positive_definite) os << " (Q not positive definite: not eligible)";
    }
    for (const auto& c : res.candidates) {
      if (c.structure == "full" && (c.abandoned || !c.converged)) {
        os << " The unstructured fit stopped before its minimum, so its NLL is an upper bound and each factor "
              "candidate's LR above is a lower bound of the statistic at the minimum.";
      }
    }
    res.notes.push_back(os.str());
  }

  // Goodness of fit: whitened periodograms A_b = L^-1 I_b L^-T (L = chol S_b) have E A = I,
  // Var A_ii = 1/n_b, Var A_ij = 1/(2 n_b) under the model (complex Gaussian ordinates), times the
  // taper's variance inflation.
  double chi2 = 0.0;
  for (int b = 0; b < nb; ++b) {
    Eigen::LLT<Eigen::MatrixXd> llt(u.q + sp.a[b] * u.r);
    const Eigen::MatrixXd l = llt.matrixL();
    Eigen::MatrixXd t = l.triangularView<Eigen::Lower>().solve(sp.periodogram[b]);
    Eigen::MatrixXd a = l.triangularView<Eigen::Lower>().solve(t.transpose());
    a.diagonal().array() -= 1.0;
    // squaredNorm = sum_i (A_ii - 1)^2 + 2 sum_{i<j} A_ij^2: each term over its variance / n_b.
    chi2 += sp.count[b] * a.squaredNorm() / sp.variance_inflation;
  }
  res.summary.method = "whittle";
  res.summary.termination = fo.converged ? FitTermination::kConverged : FitTermination::kMaxReweightings;
  res.summary.reweightings = fo.iterations;
  res.summary.solver_iterations = 0;
  for (const auto& c : res.candidates) res.summary.solver_iterations += c.iterations;
  res.summary.initial_cost = 0.0;
  res.summary.final_cost = fo.nll;
  res.summary.chi2 = chi2;
  res.summary.num_residuals = nb * g * (g + 1) / 2;
  res.summary.num_parameters = st.n();
  res.summary.chi2_per_dof = chi2 / std::max(1, res.summary.num_residuals - res.summary.num_parameters);
  res.summary.last_relative_change = fo.decrement;
  if (!fo.converged) {
    res.summary.message = "Fisher scoring stopped before converging (expected decrease " +
                          std::to_string(fo.decrement) + ")";
    res.notes.push_back("whittle: " + res.summary.message);
  }

  const int P = g * (g + 1) / 2;
  res.r_d_stderr = Eigen::MatrixXd::Zero(g, g);
  res.q_d_stderr = Eigen::MatrixXd::Zero(g, g);
  res.q_d_cov = Eigen::MatrixXd::Zero(P, P);
  res.q_identified.assign(g, true);
  res.q_d_upper_bound.assign(g, 0.0);
  if (options.compute_standard_errors) {
    ScoringWork w;
    if (GradientAndFisher(data, st, fo.th, &w)) {
      const Eigen::MatrixXd cov = sp.variance_inflation * InverseFisher(w.fisher);
      Eigen::MatrixXd jq, jr;
      VechJacobians(st, fo.th, u, &jq, &jr);
      const int nq = st.nq(), nr = st.nr();
      res.q_d_cov = jq * cov.topLeftCorner(nq, nq) * jq.transpose();
      const Eigen::MatrixXd cov_r = jr * cov.bottomRightCorner(nr, nr) * jr.transpose();
      for (int j = 0; j < g; ++j) {
        for (int i = j; i < g; ++i) {
          const int v = VechIndex(i, j, g);
          res.q_d_stderr(i, j) = res.q_d_stderr(j, i) = std::sqrt(std::max(res.q_d_cov(v, v), 0.0));
          res.r_d_stderr(i, j) = res.r_d_stderr(j, i) = std::sqrt(std::max(cov_r(v, v), 0.0));
        }
      }
      res.standard_errors_available = true;
    } else {
      res.notes.push_back("whittle: the Fisher information could not be evaluated at the fit; no standard errors");
    }
  }
  for (int i = 0; i < g; ++i) {
    const double se = res.q_d_stderr(i, i);
    res.q_identified[i] = !res.standard_errors_available || res.q_d(i, i) > 2.0 * se;
    res.q_d_upper_bound[i] = res.q_d(i, i) + 2.0 * se;
  }
  auto c = OlcWeights(res.q_d);
  if (c.ok()) {
    res.olc_drift_d = 1.0 / (Eigen::VectorXd::Ones(g).dot(res.q_d.ldlt().solve(Eigen::VectorXd::Ones(g))));
    if (res.standard_errors_available) {
      // d d / d Q_kl = c_k c_l (d = 1/(1'Q^-1 1)); vech entries k != l count twice.
      Eigen::VectorXd grad(P);
      for (int j = 0; j < g; ++j) {
        for (int i = j; i < g; ++i) grad(VechIndex(i, j, g)) = (i == j ? 1.0 : 2.0) * (*c)(i) * (*c)(j);
      }
      res.olc_drift_d_stderr = std::sqrt(std::max(grad.dot(res.q_d_cov * grad), 0.0));
      auto pe = PredictedDriftEfficiency(res.q_d, res.q_d_cov);
      if (pe.ok()) res.predicted_efficiency = *pe;
      auto pd = PredictOlcDrift(res.q_d, res.q_d_cov);
      if (pd.ok()) {
        res.olc_drift_predicted_d = pd->predicted;
        res.olc_drift_predicted_d_stderr = pd->predicted_stderr;
      }
    }
  } else {
    res.notes.push_back("no OLC weights: " + c.status().message());
  }
  res.summary.fit_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  return res;
}

}  // namespace vgyro
