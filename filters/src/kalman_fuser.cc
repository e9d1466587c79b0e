// The Kalman-filter virtual gyro (MATH.md §7). Derivation of the steady state: kalman_fuser.h and
// docs/fusion.md.
#include "vgyro/filters/kalman_fuser.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace vgyro {
namespace {

std::vector<int> MaskIndices(std::uint64_t mask, int g) {
  std::vector<int> idx;
  for (int i = 0; i < g; ++i) {
    if (mask & (std::uint64_t{1} << i)) idx.push_back(i);
  }
  return idx;
}
}  // namespace

double DefaultKalmanQw(const ArrayNoiseModel& model) {
  const double T = model.sample_period_s();
  return kDefaultKalmanQwFactor * model.R_rad2_per_s().diagonal().minCoeff() / (T * T);
}

std::vector<int> KalmanGaussMarkovGyros(const ArrayNoiseModel& model, KalmanGaussMarkov mode) {
  std::vector<int> out;
  if (mode != KalmanGaussMarkov::kStates) return out;
  const auto& terms = model.extra_terms();
  for (size_t i = 0; i < terms.size() && static_cast<int>(i) < model.num_gyros(); ++i) {
    if (terms[i].gauss_markov_sigma_rad_s > 0 && terms[i].gauss_markov_tau_s > 0) out.push_back(static_cast<int>(i));
  }
  return out;
}

std::string DescribeGaussMarkovStates(const ArrayNoiseModel& model, const std::vector<int>& gm_gyros) {
  std::string out;
  if (!gm_gyros.empty()) {
    out = ", Gauss-Markov states for";
    for (size_t j = 0; j < gm_gyros.size(); ++j) {
      out += (j ? ", " : " ") + model.gyro_names()[static_cast<size_t>(gm_gyros[j])];
    }
  } else if (!KalmanGaussMarkovGyros(model, KalmanGaussMarkov::kStates).empty()) {
    out = ", the model's Gauss-Markov terms ignored";
  }
  return out;
}

// The numerical steady state of the observable part of a filter with Gauss-Markov states (kalman_fuser.h):
// the DARE of o = [z_S; c_S], F_o = blkdiag(I, diag(phi)), W_o = blkdiag(Qz, diag(sigma^2 (1 - phi^2))),
// H_o = [I E], R_d, by the structure-preserving doubling algorithm (Chu, Fan, Lin 2005) for
// X = A'X(I + G X)^-1 A + H with A = F_o', G = H_o'R_d^-1 H_o, H = W_o; X is the prior covariance of o.
StatusOr<GaussMarkovObservableFilter> SolveGaussMarkovObservableFilter(const ArrayNoiseModel& model,
                                                                       const std::vector<int>& gyros,
                                                                       const std::vector<int>& filter_gm,
                                                                       const Eigen::MatrixXd& Qz,
                                                                       const Eigen::MatrixXd& R_d) {
  const double T = model.sample_period_s();
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  if (Qz.rows() != s || Qz.cols() != s || R_d.rows() != s || R_d.cols() != s) {
    return InvalidArgumentError("kalman: Qz and R_d must be s x s over the measured gyros");
  }
  GaussMarkovObservableFilter of;
  std::vector<int> col;   // per measured gyro: its c in o (or -1)
  for (Eigen::Index a = 0; a < s; ++a) {
    const bool has = std::binary_search(filter_gm.begin(), filter_gm.end(), gyros[a]);
    col.push_back(has ? static_cast<int>(of.gm_gyros.size()) : -1);
    if (has) of.gm_gyros.push_back(gyros[a]);
  }
  const Eigen::Index nc = static_cast<Eigen::Index>(of.gm_gyros.size());
  const Eigen::Index no = s + nc;
  Eigen::VectorXd F = Eigen::VectorXd::Ones(no);
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(no, no);
  W.topLeftCorner(s, s) = Qz;
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(s, no);
  H.leftCols(s).setIdentity();
  for (Eigen::Index a = 0; a < s; ++a) {
    if (col[a] < 0) continue;
    const auto& t = model.extra_terms()[static_cast<size_t>(gyros[a])];
    const double phi = std::exp(-T / t.gauss_markov_tau_s);
    F(s + col[a]) = phi;
    W(s + col[a], s + col[a]) = t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s * (1.0 - phi * phi);
    H(a, s + col[a]) = 1.0;
  }
  Eigen::LLT<Eigen::MatrixXd> rllt(R_d);
  if (rllt.info() != Eigen::Success) return FailedPreconditionError("kalman: R of the measured gyros is not positive definite");
  // Doubling: A_{k+1} = A_k (I + G_k H_k)^-1 A_k, G_{k+1} = G_k + A_k (I + G_k H_k)^-1 G_k A_k',
  // H_{k+1} = H_k + A_k' H_k (I + G_k H_k)^-1 A_k; H_k -> X (after 2^k steps of the Riccati recursion).
  Eigen::MatrixXd A = F.asDiagonal();
  Eigen::MatrixXd G = H.transpose() * rllt.solve(H);
  Eigen::MatrixXd X = W;
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(no, no);
  int it = 0;
  bool converged = false;
  for (; it < 200; ++it) {
    Eigen::PartialPivLU<Eigen::MatrixXd> lu(I + G * X);
    const Eigen::MatrixXd invA = lu.solve(A);          // (I + G X)^-1 A
    const Eigen::MatrixXd invG = lu.solve(G);          // (I + G X)^-1 G
    const Eigen::MatrixXd Xn = X + A.transpose() * X * invA;
    const Eigen::MatrixXd Gn = G + A * invG * A.transpose();
    const Eigen::MatrixXd An = A * invA;
    X = 0.5 * (Xn + Xn.transpose());
    G = 0.5 * (Gn + Gn.transpose());
    A = An;
    if (!X.allFinite() || !A.allFinite()) break;
    // A_k is the closed loop over 2^k epochs: once it is negligible, further steps add |A_k|^2 X.
    if (A.lpNorm<Eigen::Infinity>() < 1e-12) {
      converged = true;
      ++it;
      break;
    }
  }
  if (!converged) {
    return FailedPreconditionError("kalman: the steady state of the Gauss-Markov filter did not converge (" +
                                   std::to_string(it) + " doubling steps)");
  }
  of.doubling_iterations = it;
  const Eigen::MatrixXd XHt = X * H.transpose();                     // no x s
  Eigen::MatrixXd S = H * XHt + R_d;
  S = 0.5 * (S + S.transpose()).eval();
  Eigen::LLT<Eigen::MatrixXd> sllt(S);
  if (sllt.info() != Eigen::Success) return FailedPreconditionError("kalman: innovation covariance not positive definite");
  const Eigen::MatrixXd Ko = sllt.solve(XHt.transpose()).transpose();  // X H' S^-1
  Eigen::MatrixXd Pplus = X - Ko * H * X;
  Pplus = 0.5 * (Pplus + Pplus.transpose()).eval();
  const Eigen::MatrixXd Acl = (I - Ko * H) * F.asDiagonal();
  of.phi = F;
  of.H = H;
  of.gain = Ko;
  of.posterior = Pplus;
  of.closed_loop = Acl;
  const Eigen::EigenSolver<Eigen::MatrixXd> es(Acl, false);
  of.spectral_radius = es.info() == Eigen::Success ? es.eigenvalues().cwiseAbs().maxCoeff() : 1.0;
  return of;
}

namespace {

// The single-axis filter's Gauss-Markov steady state: the observable filter (SolveGaussMarkovObservableFilter,
// shared with the 3-axis filter), then the full gain with Lambda, the weights and the noise of `ss`.
Status SolveGaussMarkovSteadyState(const ArrayNoiseModel& model, double q_w, const std::vector<int>& gyros,
                                   const std::vector<int>& filter_gm, const Eigen::MatrixXd& Lambda,
                                   double one_minus_sum, const Eigen::MatrixXd& R_d, const Eigen::MatrixXd& Qz,
                                   const Eigen::MatrixXd& Qss, KalmanSteadyState* ss) {
  const int g = model.num_gyros();
  const double T = model.sample_period_s();
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  VGYRO_ASSIGN_OR_RETURN(GaussMarkovObservableFilter of, SolveGaussMarkovObservableFilter(model, gyros, filter_gm, Qz, R_d));
  ss->gm_gyros = of.gm_gyros;
  const Eigen::Index nc = static_cast<Eigen::Index>(ss->gm_gyros.size());
  const Eigen::Index no = s + nc;
  ss->doubling_iterations = of.doubling_iterations;
  const Eigen::MatrixXd& Ko = of.gain;
  const Eigen::MatrixXd& Pplus = of.posterior;
  const Eigen::MatrixXd& Acl = of.closed_loop;
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(no, no);
  ss->observable_gain = Ko;
  ss->observable_closed_loop = Acl;
  const std::vector<int> all_gm = filter_gm;
  ss->gain = Eigen::MatrixXd::Zero(g + 1 + static_cast<Eigen::Index>(all_gm.size()), s);
  ss->gain.topRows(g + 1) = Lambda * Ko.topRows(s);
  for (Eigen::Index j = 0; j < nc; ++j) {
    const auto pos = std::lower_bound(all_gm.begin(), all_gm.end(), ss->gm_gyros[static_cast<size_t>(j)]) - all_gm.begin();
    ss->gain.row(g + 1 + pos) = Ko.row(s + j);
  }
  ss->dc_weights = Lambda.row(0).transpose();
  Eigen::RowVectorXd gz = Eigen::RowVectorXd::Zero(no);
  gz.head(s) = ss->dc_weights.transpose();
  ss->nyquist_weights = (I + Acl).transpose().partialPivLu().solve(gz.transpose()).transpose() * Ko;
  ss->z_covariance = Pplus.topLeftCorner(s, s);
  ss->stationary_variance_rad2_per_s2 = ss->dc_weights.dot(ss->z_covariance * ss->dc_weights);
  ss->static_drift_psd_rad2_per_s3 = ss->dc_weights.dot(Qss * ss->dc_weights);
  ss->noise.rrw_psd_rad2_per_s3 = one_minus_sum * one_minus_sum * q_w + ss->static_drift_psd_rad2_per_s3;
  const Eigen::MatrixXd L = Eigen::LLT<Eigen::MatrixXd>(R_d).matrixL();
  ss->noise.arw_psd_rad2_per_s = T * (ss->nyquist_weights * L).squaredNorm();
  // Slowest pole: the spectral radius of the closed loop; the Riccati error contracts by rho^2 per epoch.
  const double rho = of.spectral_radius;
  const double gap = 1.0 - rho;
  ss->slowest_time_constant_s = gap > 0 ? T / gap : std::numeric_limits<double>::infinity();
  const double conv = gap > 0 ? std::ceil(10.0 / gap) : static_cast<double>(kMaxKalmanWarmupEpochs);
  ss->convergence_epochs = static_cast<std::int64_t>(std::min(conv, static_cast<double>(kMaxKalmanWarmupEpochs)));
  return OkStatus();
}

}  // namespace

StatusOr<KalmanSteadyState> SolveKalmanSteadyState(const ArrayNoiseModel& model, double q_w,
                                                   const std::vector<int>& gyros, KalmanGaussMarkov gm) {
  const int g = model.num_gyros();
  const double T = model.sample_period_s();
  if (!(q_w > 0) || !std::isfinite(q_w)) return InvalidArgumentError("kalman steady state: q_w must be finite and > 0");
  if (gyros.empty()) return InvalidArgumentError("kalman steady state: no gyros");
  for (size_t a = 0; a < gyros.size(); ++a) {
    if (gyros[a] < 0 || gyros[a] >= g || (a > 0 && gyros[a] <= gyros[a - 1])) {
      return InvalidArgumentError("kalman steady state: gyro indices must be ascending and in [0, g)");
    }
  }
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  const Eigen::MatrixXd& R = model.R_rad2_per_s();
  const Eigen::MatrixXd& Q = model.Q_rad2_per_s3();
  Eigen::MatrixXd R_d(s, s), Qz(s, s), WHt(g + 1, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      R_d(a, b) = R(gyros[a], gyros[b]) / T;
      Qz(a, b) = (q_w + Q(gyros[a], gyros[b])) * T;   // Cov(H u) = q_w T 11' + Q_SS T
    }
    WHt(0, a) = q_w * T;                                // Cov(u, H u) = [q_w T 1'; Q_{:,S} T]
    for (int i = 0; i < g; ++i) WHt(1 + i, a) = Q(i, gyros[a]) * T;
  }
  Eigen::LLT<Eigen::MatrixXd> llt(R_d);
  if (llt.info() != Eigen::Success) {
    return FailedPreconditionError("kalman: R of the measured gyros is not positive definite");
  }
  const Eigen::MatrixXd L = llt.matrixL();
  // Whitened process noise Qw = L^-1 Qz L^-T = U diag(q) U'.
  const Eigen::MatrixXd A = L.triangularView<Eigen::Lower>().solve(Qz);            // L^-1 Qz
  Eigen::MatrixXd Qw = L.triangularView<Eigen::Lower>().solve(A.transpose());       // L^-1 Qz L^-T
  Qw = 0.5 * (Qw + Qw.transpose()).eval();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Qw);
  if (es.info() != Eigen::Success) return FailedPreconditionError("kalman: eigen-decomposition failed");
  const Eigen::VectorXd q = es.eigenvalues().cwiseMax(0.0);
  // Closed form of the DARE with F = H = I: x^2 / (1 + x) = q.
  const Eigen::ArrayXd x = (q.array() + (q.array().square() + 4.0 * q.array()).sqrt()) / 2.0;
  const Eigen::ArrayXd d = x / (1.0 + x);                    // z gain per whitened direction
  const Eigen::MatrixXd LU = L * es.eigenvectors();          // L U
  const Eigen::MatrixXd LtinvU = L.transpose().triangularView<Eigen::Upper>().solve(es.eigenvectors());  // L^-T U
  const Eigen::MatrixXd Kz = LU * d.matrix().asDiagonal() * LtinvU.transpose();

  // Lambda = Cov(u, Hu) Qz^-1: the regression of the state increment on its observed part.
  // Qz = a 11' + A (a = q_w T, A = Q_SS T) is dominated by the rank-one term when q_w is large, so it
  // is not factored directly: Sherman-Morrison on an LDLT of A keeps 1 - sum(gamma) = 1/(1 + a 1'A^-1 1)
  // free of cancellation. If A is singular (a rank-deficient Q) a pseudo-inverse of Qz is used instead.
  Eigen::MatrixXd Qss(s, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) Qss(a, b) = Q(gyros[a], gyros[b]);
  }
  const double aw = q_w * T;
  Eigen::MatrixXd Lambda(g + 1, s);
  double one_minus_sum = 0.0;   // 1 - sum(gamma)
  Eigen::LDLT<Eigen::MatrixXd> qldlt(Qss * T);
  const Eigen::VectorXd piv = qldlt.vectorD().cwiseAbs();
  const bool a_regular = qldlt.info() == Eigen::Success && piv.maxCoeff() > 0 && piv.minCoeff() > 1e-12 * piv.maxCoeff();
  const Eigen::VectorXd u = a_regular ? Eigen::VectorXd(qldlt.solve(Eigen::VectorXd::Ones(s))) : Eigen::VectorXd();
  if (a_regular && u.sum() > 0) {
    const double sA = u.sum();                       // 1'A^-1 1
    one_minus_sum = 1.0 / (1.0 + aw * sA);
    Lambda.row(0) = (aw * one_minus_sum) * u.transpose();
    // Rows of the biases: Q_{:,S} T (A^-1 - a u u' / (1 + a sA)).
    const Eigen::MatrixXd QsT = WHt.bottomRows(g);   // g x s
    const Eigen::MatrixXd QsTAinv = qldlt.solve(QsT.transpose()).transpose();
    Lambda.bottomRows(g) = QsTAinv - (QsT * u) * ((aw * one_minus_sum) * u.transpose());
  } else {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ez(Qz);
    if (ez.info() != Eigen::Success) return FailedPreconditionError("kalman: eigen-decomposition failed");
    const double zmax = ez.eigenvalues().cwiseAbs().maxCoeff();
    Eigen::VectorXd zinv(s);
    for (Eigen::Index a = 0; a < s; ++a) {
      const double e = ez.eigenvalues()(a);
      zinv(a) = e > 1e-13 * zmax ? 1.0 / e : 0.0;
    }
    Lambda = (WHt * ez.eigenvectors()) * zinv.asDiagonal() * ez.eigenvectors().transpose();
    one_minus_sum = 1.0 - Lambda.row(0).sum();
  }

  KalmanSteadyState ss;
  ss.gyros = gyros;
  const std::vector<int> filter_gm = KalmanGaussMarkovGyros(model, gm);
  if (!filter_gm.empty()) {
    VGYRO_RETURN_IF_ERROR(
        SolveGaussMarkovSteadyState(model, q_w, gyros, filter_gm, Lambda, one_minus_sum, R_d, Qz, Qss, &ss));
    return ss;
  }
  ss.gain = Lambda * Kz;
  ss.dc_weights = Lambda.row(0).transpose();
  const Eigen::ArrayXd dn = d / (2.0 - d);                   // (2I - K_z)^-1 K_z per direction
  ss.nyquist_weights = Lambda.row(0) * (LU * dn.matrix().asDiagonal() * LtinvU.transpose());
  ss.z_covariance = LU * d.matrix().asDiagonal() * LU.transpose();  // posterior: L U diag(x/(1+x)) U' L'
  ss.stationary_variance_rad2_per_s2 = ss.dc_weights.dot(ss.z_covariance * ss.dc_weights);
  ss.static_drift_psd_rad2_per_s3 = ss.dc_weights.dot(Qss * ss.dc_weights);
  // Increment of w - gamma'z_S: (1 - sum gamma) u_w - gamma'u_b, so the error of w walks with PSD
  // (1 - sum gamma)^2 q_w + gamma'Q_SS gamma (= (1/q_w + 1'Q_SS^-1 1)^-1 for a regular Q_SS).
  ss.noise.rrw_psd_rad2_per_s3 = one_minus_sum * one_minus_sum * q_w + ss.static_drift_psd_rad2_per_s3;
  // The slowest closed-loop pole of the z filter is 1 - min(d); the Riccati error contracts by
  // (1 - d)^2 per epoch, so 10 / min(d) epochs leave a relative gain error of about e^-20.
  const double dmin = d.minCoeff();
  ss.slowest_time_constant_s = dmin > 0 ? T / dmin : std::numeric_limits<double>::infinity();
  const double conv = dmin > 0 ? std::ceil(10.0 / dmin) : static_cast<double>(kMaxKalmanWarmupEpochs);
  ss.convergence_epochs = static_cast<std::int64_t>(std::min(conv, static_cast<double>(kMaxKalmanWarmupEpochs)));
  ss.noise.arw_psd_rad2_per_s = T * (ss.nyquist_weights * L).squaredNorm();
  ss.observable_gain = Kz;
  ss.observable_closed_loop = Eigen::MatrixXd::Identity(s, s) - Kz;
  return ss;
}

StatusOr<std::unique_ptr<KalmanFuser>> KalmanFuser::Create(const FuserOptions& options, const ArrayNoiseModel& model) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (options.kind != FuserKind::kKalman) return InvalidArgumentError("KalmanFuser needs kind kalman");
  if (model.num_gyros() < 1 || model.num_gyros() > kMaxFuserGyros) {
    return InvalidArgumentError("a fuser takes 1 to " + std::to_string(kMaxFuserGyros) + " gyros, model has " +
                                std::to_string(model.num_gyros()));
  }
  if (!model.is_psd()) {
    return FailedPreconditionError(
        "kalman: the model's Q is not positive semidefinite (an unconstrained fit?); the filter needs a valid "
        "covariance (use a PSD-constrained fit, or a static fuser such as olc-reg)");
  }
  std::unique_ptr<KalmanFuser> f(new KalmanFuser(options, model));
  VGYRO_RETURN_IF_ERROR(f->Init());
  return f;
}

Status KalmanFuser::Init() {
  g_ = model_.num_gyros();
  const double T = model_.sample_period_s();
  R_d_ = model_.R_per_sample();
  Eigen::LLT<Eigen::MatrixXd> llt(R_d_);
  if (llt.info() != Eigen::Success) {
    return FailedPreconditionError("kalman: R is not positive definite (every gyro needs white noise)");
  }
  q_w_ = options_.kalman_q_w_rad2_per_s3 > 0 ? options_.kalman_q_w_rad2_per_s3 : DefaultKalmanQw(model_);
  if (!(q_w_ > 0) || !std::isfinite(q_w_)) return FailedPreconditionError("kalman: q_w must be > 0");
  const double sw = options_.initial_rate_std_rad_s > 0 ? options_.initial_rate_std_rad_s
                                                        : 1e3 * std::sqrt(R_d_.diagonal().maxCoeff());
  const double sb = options_.initial_bias_std_rad_s;
  gm_gyros_ = KalmanGaussMarkovGyros(model_, options_.kalman_gauss_markov);
  const int nc = static_cast<int>(gm_gyros_.size());
  gm_col_.assign(static_cast<size_t>(g_), -1);
  gm_sigma2_.resize(nc);
  gm_tau_s_.resize(nc);
  for (int j = 0; j < nc; ++j) {
    const auto& t = model_.extra_terms()[static_cast<size_t>(gm_gyros_[static_cast<size_t>(j)])];
    gm_col_[static_cast<size_t>(gm_gyros_[static_cast<size_t>(j)])] = g_ + 1 + j;
    gm_sigma2_(j) = t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s;
    gm_tau_s_(j) = t.gauss_markov_tau_s;
  }
  P0_ = Eigen::MatrixXd::Zero(g_ + 1 + nc, g_ + 1 + nc);
  P0_(0, 0) = sw * sw;
  P0_.diagonal().segment(1, g_).setConstant(sb * sb);
  if (nc > 0) P0_.diagonal().tail(nc) = gm_sigma2_;   // the Gauss-Markov states start stationary
  std::vector<int> all(static_cast<size_t>(g_));
  for (int i = 0; i < g_; ++i) all[static_cast<size_t>(i)] = i;
  VGYRO_ASSIGN_OR_RETURN(full_ss_, SolveKalmanSteadyState(model_, q_w_, all, options_.kalman_gauss_markov));
  predicted_ = full_ss_.noise;
  (void)T;
  idx_.reserve(static_cast<size_t>(g_));
  DoReset();
  return OkStatus();
}

void KalmanFuser::DoReset() {
  started_ = false;
  x_ = Eigen::VectorXd::Zero(P0_.rows());
  P_ = P0_;
  switched_ = false;
  tv_epochs_ = 0;
  rw_variance_ = 0.0;
  last_used_ = 0;
}

std::string KalmanFuser::Describe() const {
  std::ostringstream os;
  os.precision(3);
  os << name_ << " (" << (options_.kalman_steady_state ? "steady-state gain" : "time-varying") << ", q_w = " << q_w_
     << " rad^2/s^3";
  os << DescribeGaussMarkovStates(model_, gm_gyros_);
  os << ")";
  return os.str();
}

Eigen::MatrixXd KalmanFuser::LastGain() const {
  if (last_used_ == 0) return Eigen::MatrixXd();
  return Kt_.topRows(last_used_).transpose();
}

const KalmanSteadyState* KalmanFuser::LookupSteadyState(std::uint64_t mask) {
  if (mask == FullGyroMask(g_)) return &full_ss_;
  auto it = ss_cache_.find(mask);
  if (it != ss_cache_.end()) return &it->second;
  if (ss_failed_.count(mask)) return nullptr;
  if (static_cast<int>(ss_cache_.size()) >= options_.max_cached_subsets) ss_cache_.clear();
  auto ss = SolveKalmanSteadyState(model_, q_w_, MaskIndices(mask, g_), options_.kalman_gauss_markov);
  if (!ss.ok()) {
    if (static_cast<int>(ss_failed_.size()) >= options_.max_cached_subsets) ss_failed_.clear();
    ss_failed_[mask] = true;
    return nullptr;
  }
  return &ss_cache_.emplace(mask, std::move(*ss)).first->second;
}

StatusOr<PredictedNoise> KalmanFuser::DoPredictedForSubset(std::uint64_t mask) {
  if (mask == FullGyroMask(g_)) return full_ss_.noise;
  VGYRO_ASSIGN_OR_RETURN(KalmanSteadyState ss,
                         SolveKalmanSteadyState(model_, q_w_, MaskIndices(mask, g_), options_.kalman_gauss_markov));
  return ss.noise;
}

FuseResult KalmanFuser::DoUpdate(double t_s, const double* rates, std::uint64_t mask) {
  double dt = 0.0;
  const bool first = !started_;
  if (started_) dt = t_s - last_t_s_;
  started_ = true;
  last_t_s_ = t_s;
  if (!first && switched_) return SteadyStateUpdate(dt, rates, mask);
  return TimeVaryingUpdate(first ? -1.0 : dt, rates, mask);
}

const Eigen::VectorXd& KalmanFuser::GaussMarkovPhi(double dt_s) {
  if (dt_s != gm_phi_dt_) {
    gm_phi_dt_ = dt_s;
    gm_phi_ = (-dt_s / gm_tau_s_.array()).exp().matrix();
  }
  return gm_phi_;
}

FuseResult KalmanFuser::TimeVaryingUpdate(double dt_s, const double* rates, std::uint64_t mask) {
  const Eigen::Index n = P_.rows();
  const Eigen::Index nc = static_cast<Eigen::Index>(gm_gyros_.size());
  if (dt_s > 0) {
    P_(0, 0) += q_w_ * dt_s;
    P_.block(1, 1, g_, g_).noalias() += model_.Q_rad2_per_s3() * dt_s;
    const Eigen::VectorXd& phis = nc > 0 ? GaussMarkovPhi(dt_s) : gm_phi_;
    for (Eigen::Index j = 0; j < nc; ++j) {   // c = phi c + eta
      const Eigen::Index cj = g_ + 1 + j;
      const double phi = phis(j);
      x_(cj) *= phi;
      P_.row(cj) *= phi;
      P_.col(cj) *= phi;
      P_(cj, cj) += gm_sigma2_(j) * (1.0 - phi * phi);
    }
  }
  FuseResult r;
  if (mask == 0) {
    last_used_ = 0;
    return r;  // every gyro missing: the prediction stands, the output is NaN (kNoGyros)
  }
  idx_.clear();
  for (int i = 0; i < g_; ++i) {
    if (mask & (std::uint64_t{1} << i)) idx_.push_back(i);
  }
  const Eigen::Index s = static_cast<Eigen::Index>(idx_.size());
  if (B_.rows() != g_ || B_.cols() != n) {
    B_.resize(g_, n);       // H P (rows used: s)
    S_.resize(g_, g_);
    Kt_.resize(g_, n);      // K' = S^-1 H P
    M_.resize(n, n);
    C_.resize(n, g_);       // M H' - K R
    r_.resize(g_);
  }
  // Row a of H: e_0 + e_{1+i} (+ e_{c_i} for a gyro with a Gauss-Markov state), i = idx_[a].
  auto HP = B_.topRows(s);
  for (Eigen::Index a = 0; a < s; ++a) {
    HP.row(a) = P_.row(0) + P_.row(1 + idx_[a]);
    if (nc > 0 && gm_col_[static_cast<size_t>(idx_[a])] >= 0) HP.row(a) += P_.row(gm_col_[static_cast<size_t>(idx_[a])]);
  }
  auto S = S_.topLeftCorner(s, s);
  for (Eigen::Index b = 0; b < s; ++b) {
    for (Eigen::Index a = 0; a < s; ++a) {
      S(a, b) = HP(a, 0) + HP(a, 1 + idx_[b]) + R_d_(idx_[a], idx_[b]);
      if (nc > 0 && gm_col_[static_cast<size_t>(idx_[b])] >= 0) S(a, b) += HP(a, gm_col_[static_cast<size_t>(idx_[b])]);
    }
  }
  auto nu = r_.head(s);
  for (Eigen::Index a = 0; a < s; ++a) {
    nu(a) = rates[idx_[a]] - x_(0) - x_(1 + idx_[a]);
    if (nc > 0 && gm_col_[static_cast<size_t>(idx_[a])] >= 0) nu(a) -= x_(gm_col_[static_cast<size_t>(idx_[a])]);
  }
  llt_.compute(S);
  auto Kt = Kt_.topRows(s);
  Kt = llt_.solve(HP);
  x_.noalias() += Kt.transpose() * nu;
  // Joseph form: P = (I - KH) P (I - KH)' + K R K' = M - (M H' - K R) K', with M = P - K H P.
  M_ = P_;
  M_.noalias() -= Kt.transpose() * HP;
  auto MHt_KR = C_.leftCols(s);
  for (Eigen::Index a = 0; a < s; ++a) {
    MHt_KR.col(a) = M_.col(0) + M_.col(1 + idx_[a]);
    if (nc > 0 && gm_col_[static_cast<size_t>(idx_[a])] >= 0) MHt_KR.col(a) += M_.col(gm_col_[static_cast<size_t>(idx_[a])]);
  }
  Eigen::MatrixXd& Rs = W_;
  Rs.resize(s, s);
  for (Eigen::Index b = 0; b < s; ++b) {
    for (Eigen::Index a = 0; a < s; ++a) Rs(a, b) = R_d_(idx_[a], idx_[b]);
  }
  MHt_KR.noalias() -= Kt.transpose() * Rs;
  P_ = M_;
  P_.noalias() -= MHt_KR * Kt;
  P_ = 0.5 * (P_ + P_.transpose()).eval();
  last_used_ = static_cast<int>(s);
  r.rate_rad_s = x_(0);
  r.variance_rad2_per_s2 = P_(0, 0);
  r.gyros_used_mask = mask;
  r.gyros_used = static_cast<int>(s);
  r.status = mask == FullGyroMask(g_) ? FuseStatus::kAllGyros : FuseStatus::kSubset;
  if (options_.kalman_steady_state) {
    // Switch to the constant gain once the gain of the gyros measured now has converged; keep the
    // variance continuous (that set's stationary part + random walk). With a subset measured from the
    // start this is exactly the switch of a filter built on the subset model.
    ++tv_epochs_;
    const KalmanSteadyState* now = LookupSteadyState(mask);
    if (now != nullptr && tv_epochs_ >= now->convergence_epochs) {
      switched_ = true;
      rw_variance_ = std::max(0.0, P_(0, 0) - now->stationary_variance_rad2_per_s2);
    }
  }
  return r;
}

FuseResult KalmanFuser::SteadyStateUpdate(double dt_s, const double* rates, std::uint64_t mask) {
  FuseResult r;
  const Eigen::Index nc = static_cast<Eigen::Index>(gm_gyros_.size());
  if (nc > 0) x_.tail(nc).array() *= GaussMarkovPhi(dt_s).array();   // c's prediction
  if (mask == 0) {
    rw_variance_ += full_ss_.noise.rrw_psd_rad2_per_s3 * dt_s;
    return r;
  }
  const KalmanSteadyState* ss = LookupSteadyState(mask);
  if (ss == nullptr) {
    rw_variance_ += full_ss_.noise.rrw_psd_rad2_per_s3 * dt_s;
    r.status = FuseStatus::kFallback;   // cannot happen for a positive definite R; NaN output, flagged
    return r;
  }
  rw_variance_ += ss->noise.rrw_psd_rad2_per_s3 * dt_s;
  const Eigen::Index s = static_cast<Eigen::Index>(ss->gyros.size());
  if (r_.size() < g_) r_.resize(g_);
  auto nu = r_.head(s);
  if (s == g_) {
    nu = Eigen::Map<const Eigen::VectorXd>(rates, g_) - x_.segment(1, g_);
    nu.array() -= x_(0);
  } else {
    for (Eigen::Index a = 0; a < s; ++a) nu(a) = rates[ss->gyros[a]] - x_(0) - x_(1 + ss->gyros[a]);
  }
  for (Eigen::Index j = 0; j < nc; ++j) {
    const Eigen::Index i = gm_gyros_[static_cast<size_t>(j)];
    if (s == g_) {
      nu(i) -= x_(g_ + 1 + j);
    } else {
      const auto it = std::lower_bound(ss->gyros.begin(), ss->gyros.end(), static_cast<int>(i));
      if (it != ss->gyros.end() && *it == i) nu(it - ss->gyros.begin()) -= x_(g_ + 1 + j);
    }
  }
  x_.noalias() += ss->gain * nu;
  r.rate_rad_s = x_(0);
  r.variance_rad2_per_s2 = ss->stationary_variance_rad2_per_s2 + rw_variance_;
  r.gyros_used_mask = mask;
  r.gyros_used = static_cast<int>(s);
  r.status = s == g_ ? FuseStatus::kAllGyros : FuseStatus::kSubset;
  return r;
}

}  // namespace vgyro
