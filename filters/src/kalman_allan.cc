#include "vgyro/filters/kalman_allan.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

// Sums over one finite filter f (support 0..n-1, sum 0) against the geometric modes p_i (p = 1 - d).
struct FilterSums {
  Eigen::MatrixXd S;   // S_ij = sum_n g_i(n) g_j(n), g_i = f * p_i^n (causal)
  Eigen::VectorXd C;   // C_i = sum_n F_n g_i(n), F = cumsum f
  double FF = 0.0;     // sum_n F_n^2
};

// S_ij = (r(0) + P(p_i) + P(p_j)) / (1 - p_i p_j) with r the autocorrelation of f and
// P(p) = sum_{delta >= 1} r(delta) p^delta = sum_l f_l A_l, A_l = p (A_{l-1} + f_{l-1}) (no r needed).
FilterSums Sums(const std::vector<double>& f, const Eigen::VectorXd& d) {
  const Eigen::Index k = d.size();
  const size_t n = f.size();
  FilterSums out;
  double r0 = 0.0;
  for (double v : f) r0 += v * v;
  Eigen::VectorXd P(k);
  out.C.resize(k);
  for (Eigen::Index i = 0; i < k; ++i) {
    const double p = 1.0 - d(i);
    double A = 0.0, sum = 0.0, gi = 0.0, F = 0.0, c = 0.0;
    for (size_t l = 0; l < n; ++l) {
      if (l > 0) A = p * (A + f[l - 1]);
      sum += f[l] * A;
      gi = p * gi + f[l];
      F += f[l];
      c += F * gi;
    }
    P(i) = sum;
    out.C(i) = c;   // F is 0 from n - 1 on (sum f = 0), so the tail adds nothing
  }
  double F = 0.0;
  for (double v : f) {
    F += v;
    out.FF += F * F;
  }
  out.S.resize(k, k);
  for (Eigen::Index i = 0; i < k; ++i) {
    for (Eigen::Index j = 0; j < k; ++j) {
      const double one_minus_pp = d(i) + d(j) - d(i) * d(j);   // 1 - p_i p_j without cancellation
      out.S(i, j) = (r0 + P(i) + P(j)) / one_minus_pp;
    }
  }
  return out;
}

// sum_n phi_n Qc phi_n', phi_n = gc' F_n - sum_i at_i bc_i' g_i(n) (bc: k x c, gc: c, Qc: c x c).
double RandomWalkSum(const FilterSums& fs, const Eigen::VectorXd& at, const Eigen::MatrixXd& bc,
                     const Eigen::VectorXd& gc, const Eigen::MatrixXd& Qc) {
  const double direct = gc.dot(Qc * gc) * fs.FF;
  const Eigen::VectorXd bq = bc * (Qc * gc);                   // bc_i' Qc gc
  const double cross = (at.array() * bq.array() * fs.C.array()).sum();
  const Eigen::MatrixXd B = bc * Qc * bc.transpose();
  const double modal = (at.asDiagonal() * B * at.asDiagonal()).cwiseProduct(fs.S).sum();
  return direct - 2.0 * cross + modal;
}

// tau_m(delta) = sum_l t_l t_{l+delta} (0 <= delta <= 2m - 2), t = (1, 2, .., m, .., 1) (length 2m - 1): the
// four-fold convolution of a box of length m at n = 2m - 2 + delta, i.e. the coefficient of x^n in
// ((1 - x^m) / (1 - x))^4 = sum_j (-1)^j C(4, j) C(n - j m + 3, 3) over n - j m >= 0.
double TriangleAutocorrelation(std::int64_t m, std::int64_t delta) {
  static constexpr double kBinom4[5] = {1.0, 4.0, 6.0, 4.0, 1.0};
  const std::int64_t n = 2 * m - 2 + delta;
  double sum = 0.0;
  for (int j = 0; j <= 4 && n - j * m >= 0; ++j) {
    const double k = static_cast<double>(n - j * m + 3);
    const double c3 = k * (k - 1.0) * (k - 2.0) / 6.0;
    sum += (j % 2 ? -1.0 : 1.0) * kBinom4[j] * c3;
  }
  return sum;
}

// A stationary linear system X_k = Tm X_{k-1} + G xi_k (xi white, covariance W) with Tm = [A B; 0 D]
// (the filter's no states first, then the noise states), output C X_k (p rows) with C nonzero on the
// filter's states only. Next() gives its autocovariance at lags 0, 1, 2, ..: Cov(C X_{k+delta}, C X_k) =
// C Tm^delta Sigma C' (p x p), Sigma by doubling.
class Autocovariance {
 public:
  Status Init(const Eigen::MatrixXd& Tm, const Eigen::MatrixXd& G, const Eigen::MatrixXd& W, const Eigen::MatrixXd& C,
              Eigen::Index no) {
    const Eigen::Index n = Tm.rows();
    no_ = no;
    nr_ = n - no;
    Eigen::MatrixXd Sigma = G * W * G.transpose();
    Eigen::MatrixXd Tk = Tm;
    bool converged = false;
    for (int it = 0; it < 80; ++it) {
      Sigma += Tk * Sigma * Tk.transpose();
      Tk = (Tk * Tk).eval();
      if (!Sigma.allFinite() || !Tk.allFinite()) break;
      if (Tk.lpNorm<Eigen::Infinity>() < 1e-14) {
        converged = true;
        break;
      }
    }
    if (!converged) return FailedPreconditionError("kalman Allan variance: the output's state-space model is not stable");
    Sigma = 0.5 * (Sigma + Sigma.transpose()).eval();
    A_ = Tm.topLeftCorner(no, no);
    B_ = Tm.topRightCorner(no, nr_);
    D_ = Tm.bottomRightCorner(nr_, nr_);
    diag_ = D_.isDiagonal(0.0);
    dd_ = D_.diagonal();
    c_ = C.leftCols(no);
    v_ = Sigma * C.transpose();
    vn_.resize(n, C.rows());
    return OkStatus();
  }
  // The autocovariance at the next lag into *out (p x p).
  void Next(Eigen::MatrixXd* out) {
    if (v_.cols() == 1) {   // one output (the single-axis filter): vector operations
      (*out)(0, 0) = c_.row(0).dot(v_.col(0).head(no_));
      auto v = v_.col(0);
      auto vn = vn_.col(0);
      vn.head(no_).noalias() = A_ * v.head(no_);
      if (nr_ > 0) {
        vn.head(no_).noalias() += B_ * v.tail(nr_);
        if (diag_) {
          vn.tail(nr_) = dd_.cwiseProduct(v.tail(nr_));
        } else {
          vn.tail(nr_).noalias() = D_ * v.tail(nr_);
        }
      }
      v_.swap(vn_);
      return;
    }
    out->noalias() = c_ * v_.topRows(no_);
    vn_.topRows(no_).noalias() = A_ * v_.topRows(no_);
    if (nr_ > 0) {
      vn_.topRows(no_).noalias() += B_ * v_.bottomRows(nr_);
      if (diag_) {
        vn_.bottomRows(nr_) = dd_.asDiagonal() * v_.bottomRows(nr_);
      } else {
        vn_.bottomRows(nr_).noalias() = D_ * v_.bottomRows(nr_);
      }
    }
    v_.swap(vn_);
  }

 private:
  Eigen::Index no_ = 0, nr_ = 0;
  Eigen::MatrixXd A_, B_, D_;
  bool diag_ = false;
  Eigen::VectorXd dd_;
  Eigen::MatrixXd c_, v_, vn_;
};

}  // namespace

// The general state-space evaluation (kalman_allan.h), in two independent parts so that no sum cancels
// badly: the stationary inputs (white noise, Gauss-Markov, flicker, quantization) through the output's
// own autocovariance rho with the Allan filter's autocorrelation kappa (|kappa| <= 2m), and the random
// walks (the gyros' and the true rate's) through the output's first differences with tau_m.

StatusOr<std::vector<Eigen::MatrixXd>> LinearFilterAllanCovariance(const ArrayNoiseModel& model,
                                                                   const std::vector<int>& gyros,
                                                                   const Eigen::MatrixXd& K, const Eigen::MatrixXd& A,
                                                                   const Eigen::MatrixXd& output,
                                                                   const std::vector<std::int64_t>& m,
                                                                   const KalmanAllanOptions& options) {
  const double T = model.sample_period_s();
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  const Eigen::Index no = A.rows();
  const Eigen::Index p = output.rows();
  if (s == 0 || A.cols() != no || K.rows() != no || K.cols() != s || output.cols() != no || p == 0) {
    return InvalidArgumentError("linear filter Allan covariance: inconsistent filter dimensions");
  }
  for (int i : gyros) {
    if (i < 0 || i >= model.num_gyros()) return InvalidArgumentError("linear filter Allan covariance: bad gyro index");
  }
  if (!(options.true_rate_q_w_rad2_per_s3 >= 0) || !std::isfinite(options.true_rate_q_w_rad2_per_s3) ||
      (options.true_rate_q_w_rad2_per_s3 > 0 && p != 1)) {
    return InvalidArgumentError("linear filter Allan covariance: true_rate_q_w must be finite, >= 0, and 0 unless "
                                "the output is one rate");
  }
  for (std::int64_t mm : m) {
    if (mm < 1 || mm > (std::int64_t{1} << 31)) {
      return InvalidArgumentError("linear filter Allan covariance: cluster sizes must be in [1, 2^31], got " +
                                  std::to_string(mm));
    }
  }
  Eigen::MatrixXd R_d(s, s), Q_d(s, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      R_d(a, b) = model.R_rad2_per_s()(gyros[a], gyros[b]) / T;
      Q_d(a, b) = model.Q_rad2_per_s3()(gyros[a], gyros[b]) * T;
    }
  }
  const bool interval = options.sampling == RandomWalkSampling::kIntervalAverage;
  const bool extra = options.include_extra_terms && !model.extra_terms().empty();
  auto terms_of = [&](Eigen::Index a) -> ExtraNoiseTerms {
    return extra ? model.extra_terms()[static_cast<size_t>(gyros[a])] : ExtraNoiseTerms{};
  };
  std::int64_t m_max = 1;
  for (std::int64_t mm : m) m_max = std::max(m_max, mm);
  const Eigen::MatrixXd& gz = output;   // the output C o_k (e.g. w_hat = gamma' z_hat (+ const))

  // Part 1, stationary inputs. y_k = E_ar c_k + v_k (+ e_k) + (q_k - q_{k-1}) / T, c_k = Phi c_{k-1} + eta_k.
  // X = [o (no); c (nar); eps_k = (v + e, q) (ne)], o_k = A o_{k-1} + K y_k.
  std::vector<Eigen::Index> ar_row, q_rows;
  std::vector<double> ar_phi, ar_var;
  Eigen::VectorXd ramp = Eigen::VectorXd::Zero(s);
  const double flicker_var = 2.0 * std::log(2.0) / 3.14159265358979323846 * FlickerRelaxationVariance();
  for (Eigen::Index a = 0; a < s; ++a) {
    const ExtraNoiseTerms t = terms_of(a);
    if (t.gauss_markov_sigma_rad_s > 0 && t.gauss_markov_tau_s > 0) {
      ar_row.push_back(a);
      ar_phi.push_back(std::exp(-T / t.gauss_markov_tau_s));
      ar_var.push_back(t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s);
    }
    if (t.bias_instability_rad_s > 0) {   // the simulator's bank: tc_j = 4^j T, equal variances
      for (int j = 0; j < kFlickerRelaxations; ++j) {
        ar_row.push_back(a);
        ar_phi.push_back(std::exp(-std::pow(4.0, -j)));
        ar_var.push_back(flicker_var * t.bias_instability_rad_s * t.bias_instability_rad_s);
      }
    }
    if (t.quantization_rad > 0) q_rows.push_back(a);
    ramp(a) = t.rate_ramp_rad_s2;
  }
  const Eigen::Index nar = static_cast<Eigen::Index>(ar_row.size());
  const Eigen::Index nq = static_cast<Eigen::Index>(q_rows.size());
  const Eigen::Index ne = s + nq;
  Eigen::MatrixXd V = Eigen::MatrixXd::Zero(ne, ne), M0 = Eigen::MatrixXd::Zero(s, ne), M1 = M0;
  V.topLeftCorner(s, s) = interval ? Eigen::MatrixXd(R_d + Q_d / 12.0) : R_d;
  M0.leftCols(s).setIdentity();
  for (Eigen::Index j = 0; j < nq; ++j) {
    const Eigen::Index a = q_rows[static_cast<size_t>(j)];
    const double q = terms_of(a).quantization_rad;
    V(s + j, s + j) = q * q;
    M0(a, s + j) = 1.0 / T;
    M1(a, s + j) = -1.0 / T;
  }
  Eigen::MatrixXd Ear = Eigen::MatrixXd::Zero(s, nar);
  Eigen::VectorXd phi(nar), eta_var(nar);
  for (Eigen::Index j = 0; j < nar; ++j) {
    Ear(ar_row[static_cast<size_t>(j)], j) = 1.0;
    phi(j) = ar_phi[static_cast<size_t>(j)];
    eta_var(j) = ar_var[static_cast<size_t>(j)] * (1.0 - phi(j) * phi(j));
  }
  const Eigen::Index n1 = no + nar + ne;
  Eigen::MatrixXd T1 = Eigen::MatrixXd::Zero(n1, n1), G1 = Eigen::MatrixXd::Zero(n1, nar + ne);
  T1.topLeftCorner(no, no) = A;
  T1.block(0, no, no, nar) = K * Ear * phi.asDiagonal();
  T1.block(0, no + nar, no, ne) = K * M1;
  T1.block(no, no, nar, nar) = phi.asDiagonal();
  G1.block(0, 0, no, nar) = K * Ear;
  G1.block(0, nar, no, ne) = K * M0;
  G1.block(no, 0, nar, nar).setIdentity();
  G1.block(no + nar, nar, ne, ne).setIdentity();
  Eigen::MatrixXd W1 = Eigen::MatrixXd::Zero(nar + ne, nar + ne);
  W1.topLeftCorner(nar, nar) = eta_var.asDiagonal();
  W1.bottomRightCorner(ne, ne) = V;
  Eigen::MatrixXd C1 = Eigen::MatrixXd::Zero(p, n1);
  C1.leftCols(no) = gz;
  Autocovariance rho;
  VGYRO_RETURN_IF_ERROR(rho.Init(T1, G1, W1, C1, no));

  // Part 2, random walks, on first differences: Delta y_k = (u_k + u_{k-1}) / 2 (interval) or u_{k-1}
  // (point), + u_w,{k-1} 1 for the true rate; output d_k = gamma' Delta z_hat_k - u_w,{k-1}.
  // X = [Delta o (no); eps_k = (u, u_w) (n2); eps_{k-1} (n2)].
  const bool rate = options.true_rate_q_w_rad2_per_s3 > 0;
  const Eigen::Index n2 = s + (rate ? 1 : 0);
  Eigen::MatrixXd V2 = Eigen::MatrixXd::Zero(n2, n2), N0 = Eigen::MatrixXd::Zero(s, n2), N1 = N0;
  V2.topLeftCorner(s, s) = Q_d;
  if (interval) {
    N0.leftCols(s) = 0.5 * Eigen::MatrixXd::Identity(s, s);
    N1.leftCols(s) = 0.5 * Eigen::MatrixXd::Identity(s, s);
  } else {
    N1.leftCols(s).setIdentity();
  }
  if (rate) {
    V2(s, s) = options.true_rate_q_w_rad2_per_s3 * T;
    N1.col(s).setOnes();
  }
  const Eigen::Index nt = no + 2 * n2;
  Eigen::MatrixXd T2 = Eigen::MatrixXd::Zero(nt, nt), G2 = Eigen::MatrixXd::Zero(nt, n2);
  T2.topLeftCorner(no, no) = A;
  T2.block(0, no, no, n2) = K * N1;
  T2.block(no + n2, no, n2, n2).setIdentity();
  G2.topRows(no) = K * N0;
  G2.block(no, 0, n2, n2).setIdentity();
  Eigen::MatrixXd C2 = Eigen::MatrixXd::Zero(p, nt);
  C2.leftCols(no) = gz;
  Autocovariance gd;
  if (rate) {
    // The output reads u_w,{k-1} from the second slot: fold it into the filter block by one more state.
    Eigen::MatrixXd T3 = Eigen::MatrixXd::Zero(nt + 1, nt + 1), G3 = Eigen::MatrixXd::Zero(nt + 1, n2);
    // state [Delta o; w_lag; eps_k; eps_{k-1}] with w_lag_k = u_w,{k-1} (the previous eps's last entry)
    T3.topLeftCorner(no, no) = A;
    T3.block(0, no + 1, no, n2) = K * N1;
    T3(no, no + 1 + s) = 1.0;
    T3.block(no + 1 + n2, no + 1, n2, n2).setIdentity();
    G3.topRows(no) = K * N0;
    G3.block(no + 1, 0, n2, n2).setIdentity();
    Eigen::MatrixXd C3 = Eigen::MatrixXd::Zero(1, nt + 1);
    C3.leftCols(no) = gz;
    C3(0, no) = -1.0;
    VGYRO_RETURN_IF_ERROR(gd.Init(T3, G3, V2, C3, no + 1));
  } else {
    VGYRO_RETURN_IF_ERROR(gd.Init(T2, G2, V2, C2, no));
  }

  // Rate ramp: the mean of d is G(1) K T.
  const Eigen::VectorXd mu =
      (ramp.array() != 0.0).any()
          ? Eigen::VectorXd(gz * (Eigen::MatrixXd::Identity(no, no) - A).partialPivLu().solve(K * (ramp * T)))
          : Eigen::VectorXd::Zero(p);
  // One pass over the lags for every scale: scale m needs lags below 2m (rho) and 2m - 1 (gd).
  //   AV(m) = [sum_delta kappa_m(delta) rho(delta) + sum_delta tau_m(delta) gd(delta)] / (2 m^2) + m^2 mu^2 / 2,
  // kappa_m(delta) = sum_l f_l f_{l+delta}, f = (-1 x m, +1 x m): 2m - 3 delta up to m, delta - 2m to 2m.
  // s1, s2: the p x p sums of each scale (column-major, p^2 each), plain loops in the hot path.
  const size_t pp = static_cast<size_t>(p * p);
  std::vector<double> s1(m.size() * pp, 0.0), s2(m.size() * pp, 0.0);
  Eigen::MatrixXd r(p, p), d(p, p);
  std::vector<size_t> order(m.size());
  for (size_t k = 0; k < m.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return m[a] < m[b]; });
  size_t lo = 0;   // order[lo..] are the scales that still need this lag
  for (std::int64_t dl = 0; dl < 2 * m_max; ++dl) {
    rho.Next(&r);
    gd.Next(&d);
    const double twice = dl == 0 ? 1.0 : 2.0;
    const double x = static_cast<double>(dl);
    while (lo < order.size() && dl >= 2 * m[order[lo]]) ++lo;
    for (size_t o = lo; o < order.size(); ++o) {
      const size_t k = order[o];
      const std::int64_t mm = m[k];
      const double md = static_cast<double>(mm);
      const double kappa = dl <= mm ? 2.0 * md - 3.0 * x : x - 2.0 * md;
      double* a1 = s1.data() + k * pp;
      const double w1 = twice * kappa;
      for (size_t e = 0; e < pp; ++e) a1[e] += w1 * r.data()[e];
      if (dl <= 2 * mm - 2) {
        double* a2 = s2.data() + k * pp;
        const double w2 = twice * TriangleAutocorrelation(mm, dl);
        for (size_t e = 0; e < pp; ++e) a2[e] += w2 * d.data()[e];
      }
    }
  }
  // Lags delta >= 1 stand for +-delta: rho(-delta) = rho(delta)', so the sums are symmetrized.
  std::vector<Eigen::MatrixXd> out;
  out.reserve(m.size());
  for (size_t k = 0; k < m.size(); ++k) {
    const double md = static_cast<double>(m[k]);
    const Eigen::MatrixXd S = Eigen::Map<const Eigen::MatrixXd>(s1.data() + k * pp, p, p) +
                              Eigen::Map<const Eigen::MatrixXd>(s2.data() + k * pp, p, p);
    out.push_back(0.5 * (S + S.transpose()) / (2.0 * md * md) + 0.5 * md * md * mu * mu.transpose());
  }
  return out;
}

StatusOr<std::vector<double>> KalmanPredictedAllanVariance(const ArrayNoiseModel& model, double q_w,
                                                           const std::vector<int>& gyros,
                                                           const std::vector<std::int64_t>& m,
                                                           const KalmanAllanOptions& options) {
  if (!(options.true_rate_q_w_rad2_per_s3 >= 0) || !std::isfinite(options.true_rate_q_w_rad2_per_s3)) {
    return InvalidArgumentError("kalman Allan variance: true_rate_q_w must be finite and >= 0");
  }
  for (std::int64_t mm : m) {
    if (mm < 1 || mm > (std::int64_t{1} << 31)) {
      return InvalidArgumentError("kalman Allan variance: cluster sizes must be in [1, 2^31], got " + std::to_string(mm));
    }
  }
  VGYRO_ASSIGN_OR_RETURN(const KalmanSteadyState ss, SolveKalmanSteadyState(model, q_w, gyros, options.gauss_markov));
  bool extra = false;
  if (options.include_extra_terms && !model.extra_terms().empty()) {
    for (int i : gyros) extra = extra || model.extra_terms()[static_cast<size_t>(i)].any();
  }
  if (options.state_space || extra || !ss.gm_gyros.empty()) {
    const Eigen::Index no = ss.observable_closed_loop.rows();
    Eigen::MatrixXd out = Eigen::MatrixXd::Zero(1, no);
    out.leftCols(static_cast<Eigen::Index>(gyros.size())) = ss.dc_weights.transpose();   // w_hat = gamma' z_hat
    VGYRO_ASSIGN_OR_RETURN(const std::vector<Eigen::MatrixXd> av,
                           LinearFilterAllanCovariance(model, ss.gyros, ss.observable_gain, ss.observable_closed_loop,
                                                       out, m, options));
    std::vector<double> scalar;
    scalar.reserve(av.size());
    for (const Eigen::MatrixXd& a : av) scalar.push_back(a(0, 0));
    return scalar;
  }
  const double T = model.sample_period_s();
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  Eigen::MatrixXd R_d(s, s), Q_d(s, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      R_d(a, b) = model.R_rad2_per_s()(gyros[a], gyros[b]) / T;
      Q_d(a, b) = model.Q_rad2_per_s3()(gyros[a], gyros[b]) * T;
    }
  }
  // The modes of K_z, as in SolveKalmanSteadyState: R_d = L L', L^-1 Qz L^-T = U diag(q) U'.
  const Eigen::LLT<Eigen::MatrixXd> llt(R_d);
  if (llt.info() != Eigen::Success) return FailedPreconditionError("kalman: R of the measured gyros is not positive definite");
  const Eigen::MatrixXd L = llt.matrixL();
  const Eigen::MatrixXd Qz = Eigen::MatrixXd::Constant(s, s, q_w * T) + Q_d;
  Eigen::MatrixXd Qw = L.triangularView<Eigen::Lower>().solve(
      L.triangularView<Eigen::Lower>().solve(Qz).transpose());
  Qw = 0.5 * (Qw + Qw.transpose()).eval();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Qw);
  if (es.info() != Eigen::Success) return FailedPreconditionError("kalman: eigen-decomposition failed");
  const Eigen::ArrayXd q = es.eigenvalues().cwiseMax(0.0).array();
  const Eigen::ArrayXd x = (q + (q.square() + 4.0 * q).sqrt()) / 2.0;
  const Eigen::VectorXd d = (x / (1.0 + x)).matrix();
  if (!(d.minCoeff() > 0.0)) return FailedPreconditionError("kalman Allan variance: a filter mode does not decay");
  const Eigen::MatrixXd& U = es.eigenvectors();
  const Eigen::VectorXd& gamma = ss.dc_weights;
  const Eigen::VectorXd a = (gamma.transpose() * L * U).transpose();            // a_i
  const Eigen::MatrixXd beta = L.triangularView<Eigen::Lower>().solve(U).transpose();  // row i: (U' L^-1)_i
  const Eigen::VectorXd alpha = a.cwiseProduct(d);                               // white-noise mode weights
  const Eigen::VectorXd alpha_rw = a.cwiseProduct((Eigen::VectorXd::Ones(s) - d));  // a_i p_i (random walk)
  const bool interval = options.sampling == RandomWalkSampling::kIntervalAverage;
  const Eigen::MatrixXd R_eff = interval ? Eigen::MatrixXd(R_d + Q_d / 12.0) : R_d;
  const Eigen::MatrixXd Wm = beta * R_eff * beta.transpose();
  // The true rate's random walk enters all gyros (column 1) and leaves through -1 directly.
  const Eigen::MatrixXd beta_w = beta * Eigen::VectorXd::Ones(s);
  const Eigen::VectorXd gamma_w = Eigen::VectorXd::Constant(1, gamma.sum() - 1.0);
  const Eigen::MatrixXd Qw_rate = Eigen::MatrixXd::Constant(1, 1, options.true_rate_q_w_rad2_per_s3 * T);

  std::vector<double> out;
  out.reserve(m.size());
  for (std::int64_t mm : m) {
    const size_t M = static_cast<size_t>(mm);
    std::vector<double> f(2 * M);
    for (size_t l = 0; l < 2 * M; ++l) f[l] = (l < M ? 1.0 : -1.0) / static_cast<double>(mm);
    const FilterSums fw = Sums(f, d);
    const double white = (alpha.asDiagonal() * Wm * alpha.asDiagonal()).cwiseProduct(fw.S).sum();
    double rw;
    if (interval) {
      std::vector<double> fi(2 * M + 1, 0.0);
      for (size_t l = 0; l < 2 * M; ++l) {
        fi[l] += 0.5 * f[l];
        fi[l + 1] += 0.5 * f[l];
      }
      rw = RandomWalkSum(Sums(fi, d), alpha_rw, beta, gamma, Q_d);
    } else {
      rw = RandomWalkSum(fw, alpha_rw, beta, gamma, Q_d);
    }
    double rate = 0.0;
    if (options.true_rate_q_w_rad2_per_s3 > 0) rate = RandomWalkSum(fw, alpha_rw, beta_w, gamma_w, Qw_rate);
    out.push_back(0.5 * (white + rw + rate));
  }
  return out;
}

}  // namespace vgyro
