// The virtual IMU (3-axis fusers). Derivations: imu_fuser.h and docs/fusion.md (section "Virtual IMU").
#include "vgyro/filters/imu_fuser.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/filters/target_tau_weights.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::MatrixXd Sub(const Eigen::MatrixXd& M, const std::vector<int>& r, const std::vector<int>& c) {
  Eigen::MatrixXd S(static_cast<Eigen::Index>(r.size()), static_cast<Eigen::Index>(c.size()));
  for (size_t a = 0; a < r.size(); ++a) {
    for (size_t b = 0; b < c.size(); ++b) S(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) = M(r[a], c[b]);
  }
  return S;
}

Eigen::MatrixXd Rows(const Eigen::MatrixXd& M, const std::vector<int>& r) {
  Eigen::MatrixXd S(static_cast<Eigen::Index>(r.size()), M.cols());
  for (size_t a = 0; a < r.size(); ++a) S.row(static_cast<Eigen::Index>(a)) = M.row(r[a]);
  return S;
}

// Rank of H_S relative to the full H's largest singular value.
bool FullColumnRank(const Eigen::MatrixXd& Hs, double scale) {
  if (Hs.rows() < Hs.cols()) return false;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(Hs);
  return svd.singularValues()(Hs.cols() - 1) > 1e-6 * scale;
}

}  // namespace

const char* ImuFuseStatusName(ImuFuseStatus status) {
  switch (status) {
    case ImuFuseStatus::kAllGyros: return "all";
    case ImuFuseStatus::kSubset: return "subset";
    case ImuFuseStatus::kRankDeficient: return "rank-deficient";
    case ImuFuseStatus::kNoGyros: return "none";
  }
  return "unknown";
}

void ImuFuseBatch::Resize(Eigen::Index n) {
  if (rate_rad_s.cols() != n) rate_rad_s.resize(3, n);
  if (variance_rad2_per_s2.cols() != n) variance_rad2_per_s2.resize(3, n);
  gyros_used_mask.resize(static_cast<size_t>(n));
  status.resize(static_cast<size_t>(n));
}

StatusOr<Eigen::MatrixXd> MinimumVarianceUnbiasedWeights(const Eigen::MatrixXd& M, const Eigen::MatrixXd& H) {
  if (M.rows() != M.cols() || M.rows() != H.rows() || H.cols() < 1) {
    return InvalidArgumentError("minimum-variance weights: M must be m x m and H m x r");
  }
  Eigen::LDLT<Eigen::MatrixXd> ldlt(M);
  const Eigen::VectorXd d = ldlt.vectorD();
  const double dmax = d.cwiseAbs().maxCoeff();
  if (ldlt.info() != Eigen::Success || !(dmax > 0) || !(d.minCoeff() > 1e-14 * dmax)) {
    return FailedPreconditionError("the weighting matrix is singular or not positive definite (use olc-reg)");
  }
  if (!FullColumnRank(H, H.norm())) {
    return FailedPreconditionError("the gyros span fewer than " + std::to_string(H.cols()) + " independent axes");
  }
  const Eigen::MatrixXd X = ldlt.solve(H);          // M^-1 H
  const Eigen::MatrixXd A = H.transpose() * X;      // H'M^-1 H
  Eigen::LLT<Eigen::MatrixXd> llt(A);
  if (llt.info() != Eigen::Success) return FailedPreconditionError("H'M^-1 H is not positive definite");
  return Eigen::MatrixXd(llt.solve(X.transpose()));  // (H'M^-1 H)^-1 H'M^-1
}

ImuFuser::ImuFuser(const FuserOptions& options, const ArrayNoiseModel& model, const Eigen::MatrixXd& H)
    : model_(model), options_(options), H_(H), name_(FuserKindName(options.kind)) {}

std::vector<int> ImuFuser::Indices(std::uint64_t mask) const {
  std::vector<int> idx;
  for (int i = 0; i < num_gyros(); ++i) {
    if (mask & (std::uint64_t{1} << i)) idx.push_back(i);
  }
  return idx;
}

Status ImuFuser::CheckEpoch(double t_s, const double* rates, Eigen::Index epoch, double prev, bool has_prev) const {
  if (!std::isfinite(t_s)) return InvalidArgumentError(name_ + ": epoch " + std::to_string(epoch) + ": time is not finite");
  if (has_prev && !(t_s > prev)) {
    return InvalidArgumentError(name_ + ": epoch " + std::to_string(epoch) + ": time is not after the previous epoch's");
  }
  for (int i = 0; i < num_gyros(); ++i) {
    if (std::isinf(rates[i])) {
      return InvalidArgumentError(name_ + ": epoch " + std::to_string(epoch) + ", gyro " + std::to_string(i) +
                                  ": rate is infinite (use NaN for a missing sample)");
    }
  }
  return OkStatus();
}

StatusOr<ImuFuseResult> ImuFuser::Update(double t_s, const Eigen::Ref<const Eigen::VectorXd>& rates) {
  if (rates.size() != num_gyros()) {
    return InvalidArgumentError(name_ + ": epoch has " + std::to_string(rates.size()) + " rates for " +
                                std::to_string(num_gyros()) + " gyros");
  }
  VGYRO_RETURN_IF_ERROR(CheckEpoch(t_s, rates.data(), epochs_, last_t_s_, has_last_t_));
  std::uint64_t mask = 0;
  for (int i = 0; i < num_gyros(); ++i) {
    if (!std::isnan(rates(i))) mask |= std::uint64_t{1} << i;
  }
  const ImuFuseResult r = DoUpdate(t_s, rates.data(), mask & ~excluded_);
  has_last_t_ = true;
  last_t_s_ = t_s;
  ++epochs_;
  return r;
}

Status ImuFuser::UpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                             ImuFuseBatch* out) {
  if (out == nullptr) return InvalidArgumentError(name_ + ": UpdateBatch needs an output");
  if (rates.rows() != num_gyros() || t_s.size() != rates.cols()) {
    return InvalidArgumentError(name_ + ": batch must be m x N with N times");
  }
  const bool all_finite = rates.allFinite();
  double prev = last_t_s_;
  bool has_prev = has_last_t_;
  for (Eigen::Index k = 0; k < rates.cols(); ++k) {
    if (!std::isfinite(t_s(k)) || (has_prev && !(t_s(k) > prev))) {
      return CheckEpoch(t_s(k), rates.col(k).data(), epochs_ + k, prev, has_prev);
    }
    if (!all_finite) VGYRO_RETURN_IF_ERROR(CheckEpoch(t_s(k), rates.col(k).data(), epochs_ + k, prev, has_prev));
    prev = t_s(k);
    has_prev = true;
  }
  out->Resize(rates.cols());
  if (rates.cols() == 0) return OkStatus();
  DoUpdateBatch(t_s, rates, all_finite, out);
  has_last_t_ = true;
  last_t_s_ = t_s(t_s.size() - 1);
  epochs_ += rates.cols();
  return OkStatus();
}

void ImuFuser::DoUpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                             bool /*all_finite*/, ImuFuseBatch* out) {
  const int m = num_gyros();
  for (Eigen::Index k = 0; k < rates.cols(); ++k) {
    const double* col = rates.data() + k * rates.outerStride();
    std::uint64_t mask = 0;
    for (int i = 0; i < m; ++i) {
      if (!std::isnan(col[i])) mask |= std::uint64_t{1} << i;
    }
    const ImuFuseResult r = DoUpdate(t_s(k), col, mask & ~excluded_);
    out->rate_rad_s.col(k) = r.rate_rad_s;
    out->variance_rad2_per_s2.col(k) = r.covariance_rad2_per_s2.diagonal();
    out->gyros_used_mask[static_cast<size_t>(k)] = r.gyros_used_mask;
    out->status[static_cast<size_t>(k)] = r.status;
  }
}

void ImuFuser::Reset() {
  has_last_t_ = false;
  last_t_s_ = 0.0;
  epochs_ = 0;
  DoReset();
}

// ---------------------------------------------------------------------------------------------------------
// Static combiners.

StatusOr<std::unique_ptr<StaticImuFuser>> StaticImuFuser::Create(const FuserOptions& options,
                                                                  const ArrayNoiseModel& model,
                                                                  const Eigen::MatrixXd& H) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (options.kind == FuserKind::kOlcPinv) {
    return InvalidArgumentError("olc-pinv has no 3-axis form (use olc or olc-reg)");
  }
  if (options.kind == FuserKind::kKalman) return InvalidArgumentError("kalman is not a static combiner");
  if (options.kind == FuserKind::kOlcTau && !(options.target_tau_s > 0.0)) {
    return InvalidArgumentError("olc-tau needs target_tau_s > 0 (the design averaging time, s)");
  }
  std::unique_ptr<StaticImuFuser> f(new StaticImuFuser(options, model, H));
  if (options.target_tau_s > 0.0) {
    VGYRO_ASSIGN_OR_RETURN(f->allan_cov_, TargetTauAllanCovariance(model, options.target_tau_s));
  }
  f->full_mask_ = FullGyroMask(model.num_gyros());
  f->full_ = f->MakeCombination(f->full_mask_);
  if (!f->full_.ok) return FailedPreconditionError(std::string(FuserKindName(options.kind)) + " (3-axis): " + f->full_.why);
  f->weights_ = f->full_.W;
  f->predicted_.arw_psd_rad2_per_s = f->full_.arw_psd;
  f->predicted_.rrw_psd_rad2_per_s3 = f->full_.drift_psd;
  return f;
}

StaticImuFuser::Combination StaticImuFuser::MakeCombination(std::uint64_t mask) const {
  Combination c;
  c.gyros = Indices(mask);
  const Eigen::MatrixXd Hs = Rows(H_, c.gyros);
  const Eigen::MatrixXd Qs = Sub(model_.Q_rad2_per_s3(), c.gyros, c.gyros);
  const Eigen::MatrixXd Rs = Sub(model_.R_rad2_per_s(), c.gyros, c.gyros);
  const Eigen::Index s = Hs.rows();
  if (!FullColumnRank(Hs, H_.norm() / std::sqrt(static_cast<double>(H_.rows())))) {
    c.why = "the " + std::to_string(s) + " gyros left span fewer than 3 independent axes";
    return c;
  }
  Eigen::MatrixXd M;
  switch (options_.kind) {
    case FuserKind::kAverage: M = Eigen::MatrixXd::Identity(s, s); break;
    case FuserKind::kDiagonal: M = Qs.diagonal().asDiagonal(); break;
    case FuserKind::kOlcRegularized:
      M = Qs;
      M.diagonal().array() += options_.regularization * Qs.trace() / static_cast<double>(s);
      break;
    case FuserKind::kOlcTau: M = Sub(allan_cov_, c.gyros, c.gyros); break;
    default: M = Qs; break;
  }
  auto W = MinimumVarianceUnbiasedWeights(M, Hs);
  if (!W.ok()) {
    c.why = W.status().message();
    return c;
  }
  c.W = *W;
  const double T = model_.sample_period_s();
  const double pb0 = options_.initial_bias_std_rad_s * options_.initial_bias_std_rad_s;
  c.arw_psd = c.W * Rs * c.W.transpose();
  c.drift_psd = c.W * Qs * c.W.transpose();
  c.white_cov = c.arw_psd / T + pb0 * c.W * c.W.transpose();
  c.ok = true;
  return c;
}

const StaticImuFuser::Combination& StaticImuFuser::Lookup(std::uint64_t mask) {
  if (mask == full_mask_) return full_;
  auto it = cache_.find(mask);
  if (it != cache_.end()) return it->second;
  if (static_cast<int>(cache_.size()) >= options_.max_cached_subsets) cache_.clear();
  return cache_.emplace(mask, MakeCombination(mask)).first->second;
}

StatusOr<ImuPredictedNoise> StaticImuFuser::PredictedForSubset(std::uint64_t mask) {
  if (mask == 0 || (mask & ~full_mask_) != 0) return InvalidArgumentError(name_ + ": bad gyro subset mask");
  const Combination& c = Lookup(mask);
  if (!c.ok) return FailedPreconditionError(name_ + " (3-axis): " + c.why);
  ImuPredictedNoise p;
  p.arw_psd_rad2_per_s = c.arw_psd;
  p.rrw_psd_rad2_per_s3 = c.drift_psd;
  return p;
}

StatusOr<Eigen::MatrixXd> StaticImuFuser::SubsetWeights(std::uint64_t mask) {
  if (mask == 0 || (mask & ~full_mask_) != 0) return InvalidArgumentError(name_ + ": bad gyro subset mask");
  const Combination& c = Lookup(mask);
  if (!c.ok) return FailedPreconditionError(name_ + " (3-axis): " + c.why);
  Eigen::MatrixXd W = Eigen::MatrixXd::Zero(3, num_gyros());
  for (size_t a = 0; a < c.gyros.size(); ++a) W.col(c.gyros[a]) = c.W.col(static_cast<Eigen::Index>(a));
  return W;
}

std::string StaticImuFuser::Describe() const {
  std::ostringstream os;
  os << name_ << " (3-axis";
  if (options_.kind == FuserKind::kOlcRegularized) os << ", lambda = " << options_.regularization;
  if (options_.kind == FuserKind::kOlcTau) os << ", minimum Allan variance at tau = " << options_.target_tau_s << " s";
  os << ")";
  return os.str();
}

Eigen::Matrix3d StaticImuFuser::PredictedAllanCovarianceAtTarget() const {
  if (allan_cov_.size() == 0) return Eigen::Matrix3d::Constant(kNaN);
  return full_.W * allan_cov_ * full_.W.transpose();
}

ImuFuseResult StaticImuFuser::DoUpdate(double t_s, const double* rates, std::uint64_t mask) {
  if (!started_) {
    started_ = true;
    t0_s_ = t_s;
  }
  ImuFuseResult r;
  if (mask == 0) return r;
  const Combination& c = Lookup(mask);
  r.gyros_used_mask = mask;
  r.gyros_used = PopCount(mask);
  if (!c.ok) {
    r.status = ImuFuseStatus::kRankDeficient;
    return r;
  }
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  for (size_t a = 0; a < c.gyros.size(); ++a) w += c.W.col(static_cast<Eigen::Index>(a)) * rates[c.gyros[a]];
  r.rate_rad_s = w;
  r.covariance_rad2_per_s2 = c.white_cov + c.drift_psd * (t_s - t0_s_);
  r.status = mask == full_mask_ ? ImuFuseStatus::kAllGyros : ImuFuseStatus::kSubset;
  return r;
}

void StaticImuFuser::DoUpdateBatch(const Eigen::Ref<const Eigen::VectorXd>& t_s, const Eigen::Ref<const Eigen::MatrixXd>& rates,
                                   bool all_finite, ImuFuseBatch* out) {
  if (!all_finite || excluded_ != 0) {
    ImuFuser::DoUpdateBatch(t_s, rates, all_finite, out);
    return;
  }
  if (!started_) {
    started_ = true;
    t0_s_ = t_s(0);
  }
  out->rate_rad_s.noalias() = full_.W * rates;   // one 3 x m by m x N product
  const Eigen::Vector3d w0 = full_.white_cov.diagonal(), q = full_.drift_psd.diagonal();
  for (Eigen::Index k = 0; k < rates.cols(); ++k) out->variance_rad2_per_s2.col(k) = w0 + q * (t_s(k) - t0_s_);
  std::fill(out->gyros_used_mask.begin(), out->gyros_used_mask.end(), full_mask_);
  std::fill(out->status.begin(), out->status.end(), ImuFuseStatus::kAllGyros);
}

// ---------------------------------------------------------------------------------------------------------
// Kalman filter with a 3-vector rate state.

StatusOr<ImuKalmanSteadyState> SolveImuKalmanSteadyState(const ArrayNoiseModel& model, const Eigen::MatrixXd& H,
                                                         double q_w, const std::vector<int>& gyros,
                                                         KalmanGaussMarkov gm) {
  const int m = model.num_gyros();
  const double T = model.sample_period_s();
  if (!(q_w > 0) || !std::isfinite(q_w)) return InvalidArgumentError("kalman (3-axis): q_w must be finite and > 0");
  if (gyros.empty()) return InvalidArgumentError("kalman (3-axis): no gyros");
  const Eigen::Index s = static_cast<Eigen::Index>(gyros.size());
  std::vector<int> all(static_cast<size_t>(m));
  for (int i = 0; i < m; ++i) all[static_cast<size_t>(i)] = i;
  const Eigen::MatrixXd Hs = Rows(H, gyros);
  if (!FullColumnRank(Hs, H.norm() / std::sqrt(static_cast<double>(H.rows())))) {
    return FailedPreconditionError("kalman (3-axis): the measured gyros span fewer than 3 independent axes");
  }
  const Eigen::MatrixXd R_d = Sub(model.R_rad2_per_s(), gyros, gyros) / T;
  const Eigen::MatrixXd Qss = Sub(model.Q_rad2_per_s3(), gyros, gyros);
  const Eigen::MatrixXd QsT = Sub(model.Q_rad2_per_s3(), all, gyros) * T;   // m x s: Cov(u_b, u_b,S)
  const double a = q_w * T;
  const Eigen::MatrixXd A = Qss * T;
  const Eigen::MatrixXd Qz = a * Hs * Hs.transpose() + A;
  Eigen::LLT<Eigen::MatrixXd> llt(R_d);
  if (llt.info() != Eigen::Success) return FailedPreconditionError("kalman (3-axis): R of the measured gyros is not positive definite");
  const Eigen::MatrixXd L = llt.matrixL();
  const Eigen::MatrixXd LiQz = L.triangularView<Eigen::Lower>().solve(Qz);
  Eigen::MatrixXd Qw = L.triangularView<Eigen::Lower>().solve(LiQz.transpose());
  Qw = 0.5 * (Qw + Qw.transpose()).eval();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Qw);
  if (es.info() != Eigen::Success) return FailedPreconditionError("kalman (3-axis): eigen-decomposition failed");
  const Eigen::VectorXd q = es.eigenvalues().cwiseMax(0.0);
  const Eigen::ArrayXd x = (q.array() + (q.array().square() + 4.0 * q.array()).sqrt()) / 2.0;
  const Eigen::ArrayXd d = x / (1.0 + x);
  const Eigen::MatrixXd LU = L * es.eigenvectors();
  const Eigen::MatrixXd LtinvU = L.transpose().triangularView<Eigen::Upper>().solve(es.eigenvectors());
  const Eigen::MatrixXd Kz = LU * d.matrix().asDiagonal() * LtinvU.transpose();

  // Lambda = [a H_S'; Q_{:,S} T] Qz^-1 by Woodbury on A = Q_SS T (Qz = a H H' + A):
  //   Qz^-1 = A^-1 - X (I/a + G)^-1 X',  X = A^-1 H_S, G = H_S' X, so the rate rows are
  //   Gamma = a H_S' Qz^-1 = (I/a + G)^-1 X' and I - Gamma H_S = (I/a + G)^-1 / a (no cancellation).
  Eigen::MatrixXd Lambda(3 + m, s);
  Eigen::Matrix3d I_GH;   // I - Gamma H_S
  Eigen::LDLT<Eigen::MatrixXd> aldlt(A);
  const Eigen::VectorXd piv = aldlt.vectorD();
  const bool regular = aldlt.info() == Eigen::Success && piv.maxCoeff() > 0 && piv.minCoeff() > 1e-12 * piv.maxCoeff();
  if (regular) {
    const Eigen::MatrixXd X = aldlt.solve(Hs);
    Eigen::Matrix3d Mg = Hs.transpose() * X;
    Mg.diagonal().array() += 1.0 / a;
    Eigen::LLT<Eigen::Matrix3d> mllt(Mg);
    const Eigen::MatrixXd Gamma = mllt.solve(X.transpose());          // 3 x s
    I_GH = mllt.solve(Eigen::Matrix3d::Identity()) / a;
    Lambda.topRows(3) = Gamma;
    const Eigen::MatrixXd QsTAinv = aldlt.solve(QsT.transpose()).transpose();   // m x s
    Lambda.bottomRows(m) = QsTAinv - (QsT * X) * Gamma;
  } else {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ez(Qz);
    if (ez.info() != Eigen::Success) return FailedPreconditionError("kalman (3-axis): eigen-decomposition failed");
    const double zmax = ez.eigenvalues().cwiseAbs().maxCoeff();
    Eigen::VectorXd zinv(s);
    for (Eigen::Index k = 0; k < s; ++k) zinv(k) = ez.eigenvalues()(k) > 1e-13 * zmax ? 1.0 / ez.eigenvalues()(k) : 0.0;
    Eigen::MatrixXd WHt(3 + m, s);
    WHt.topRows(3) = a * Hs.transpose();
    WHt.bottomRows(m) = QsT;
    Lambda = (WHt * ez.eigenvectors()) * zinv.asDiagonal() * ez.eigenvectors().transpose();
    I_GH = Eigen::Matrix3d::Identity() - Lambda.topRows(3) * Hs;
  }
  ImuKalmanSteadyState ss;
  ss.gyros = gyros;
  const std::vector<int> filter_gm = KalmanGaussMarkovGyros(model, gm);
  if (!filter_gm.empty()) {
    // The observable filter o = [z_S; c_S] numerically; [w; b] move by Lambda times the z update.
    VGYRO_ASSIGN_OR_RETURN(GaussMarkovObservableFilter of, SolveGaussMarkovObservableFilter(model, gyros, filter_gm, Qz, R_d));
    const Eigen::Index nc = static_cast<Eigen::Index>(of.gm_gyros.size());
    const Eigen::Index no = s + nc;
    ss.gauss_markov = true;
    ss.gm_gyros = of.gm_gyros;
    ss.doubling_iterations = of.doubling_iterations;
    ss.gain = Eigen::MatrixXd::Zero(3 + m + static_cast<Eigen::Index>(filter_gm.size()), s);
    ss.gain.topRows(3 + m) = Lambda * of.gain.topRows(s);
    for (Eigen::Index j = 0; j < nc; ++j) {
      const auto pos = std::lower_bound(filter_gm.begin(), filter_gm.end(), ss.gm_gyros[static_cast<size_t>(j)]) - filter_gm.begin();
      ss.gain.row(3 + m + pos) = of.gain.row(s + j);
    }
    ss.dc_weights = Lambda.topRows(3);
    // G(-1) = Gamma S_z (I + A_o)^-1 K_o: the output's response at the Nyquist frequency.
    Eigen::MatrixXd Gz = Eigen::MatrixXd::Zero(3, no);
    Gz.leftCols(s) = ss.dc_weights;
    const Eigen::MatrixXd IA = Eigen::MatrixXd::Identity(no, no) + of.closed_loop;
    ss.nyquist_weights = IA.transpose().partialPivLu().solve(Gz.transpose()).transpose() * of.gain;
    ss.z_covariance = of.posterior.topLeftCorner(s, s);
    ss.stationary_covariance = ss.dc_weights * ss.z_covariance * ss.dc_weights.transpose();
    ss.static_drift_psd = ss.dc_weights * Qss * ss.dc_weights.transpose();
    ss.noise.rrw_psd_rad2_per_s3 = q_w * I_GH * I_GH.transpose() + ss.static_drift_psd;
    ss.noise.arw_psd_rad2_per_s = T * ss.nyquist_weights * R_d * ss.nyquist_weights.transpose();
    ss.observable_gain = of.gain;
    ss.observable_closed_loop = of.closed_loop;
    // The Riccati error contracts by rho^2 per epoch (rho: spectral radius of the closed loop).
    const double gap = 1.0 - of.spectral_radius;
    const double conv = gap > 0 ? std::ceil(10.0 / gap) : static_cast<double>(kMaxKalmanWarmupEpochs);
    ss.convergence_epochs = static_cast<std::int64_t>(std::min(conv, static_cast<double>(kMaxKalmanWarmupEpochs)));
    return ss;
  }
  ss.gain = Lambda * Kz;
  ss.dc_weights = Lambda.topRows(3);
  const Eigen::ArrayXd dn = d / (2.0 - d);
  ss.nyquist_weights = ss.dc_weights * (LU * dn.matrix().asDiagonal() * LtinvU.transpose());
  const Eigen::MatrixXd Pz = LU * d.matrix().asDiagonal() * LU.transpose();
  ss.stationary_covariance = ss.dc_weights * Pz * ss.dc_weights.transpose();
  ss.z_covariance = Pz;
  ss.static_drift_psd = ss.dc_weights * Qss * ss.dc_weights.transpose();
  // Increment of w - Gamma z_S: (I - Gamma H_S) u_w - Gamma u_b,S.
  ss.noise.rrw_psd_rad2_per_s3 = q_w * I_GH * I_GH.transpose() + ss.static_drift_psd;
  ss.noise.arw_psd_rad2_per_s = T * ss.nyquist_weights * R_d * ss.nyquist_weights.transpose();
  ss.mode_gains = d.matrix();
  ss.mode_to_z = LU;
  ss.z_to_mode = LtinvU.transpose();
  const double dmin = d.minCoeff();
  const double conv = dmin > 0 ? std::ceil(10.0 / dmin) : static_cast<double>(kMaxKalmanWarmupEpochs);
  ss.convergence_epochs = static_cast<std::int64_t>(std::min(conv, static_cast<double>(kMaxKalmanWarmupEpochs)));
  return ss;
}

StatusOr<std::unique_ptr<KalmanImuFuser>> KalmanImuFuser::Create(const FuserOptions& options,
                                                                  const ArrayNoiseModel& model,
                                                                  const Eigen::MatrixXd& H) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (options.kind != FuserKind::kKalman) return InvalidArgumentError("KalmanImuFuser needs kind kalman");
  if (!model.is_psd()) return FailedPreconditionError("kalman (3-axis): the model's Q is not positive semidefinite");
  std::unique_ptr<KalmanImuFuser> f(new KalmanImuFuser(options, model, H));
  VGYRO_RETURN_IF_ERROR(f->Init());
  return f;
}

Status KalmanImuFuser::Init() {
  m_ = model_.num_gyros();
  R_d_ = model_.R_per_sample();
  q_w_ = options_.kalman_q_w_rad2_per_s3 > 0 ? options_.kalman_q_w_rad2_per_s3 : DefaultKalmanQw(model_);
  std::vector<int> all(static_cast<size_t>(m_));
  for (int i = 0; i < m_; ++i) all[static_cast<size_t>(i)] = i;
  VGYRO_ASSIGN_OR_RETURN(full_ss_, SolveImuKalmanSteadyState(model_, H_, q_w_, all, options_.kalman_gauss_markov));
  predicted_ = full_ss_.noise;
  gm_gyros_ = KalmanGaussMarkovGyros(model_, options_.kalman_gauss_markov);
  const int nc = static_cast<int>(gm_gyros_.size());
  gm_col_.assign(static_cast<size_t>(m_), -1);
  gm_sigma2_.resize(nc);
  gm_tau_s_.resize(nc);
  for (int j = 0; j < nc; ++j) {
    const auto& t = model_.extra_terms()[static_cast<size_t>(gm_gyros_[static_cast<size_t>(j)])];
    gm_col_[static_cast<size_t>(gm_gyros_[static_cast<size_t>(j)])] = 3 + m_ + j;
    gm_sigma2_(j) = t.gauss_markov_sigma_rad_s * t.gauss_markov_sigma_rad_s;
    gm_tau_s_(j) = t.gauss_markov_tau_s;
  }
  const double sw = options_.initial_rate_std_rad_s > 0 ? options_.initial_rate_std_rad_s
                                                        : 1e3 * std::sqrt(R_d_.diagonal().maxCoeff());
  const double sb = options_.initial_bias_std_rad_s;
  P0_ = Eigen::MatrixXd::Zero(3 + m_ + nc, 3 + m_ + nc);
  P0_.diagonal().head(3).setConstant(sw * sw);
  P0_.diagonal().segment(3, m_).setConstant(sb * sb);
  if (nc > 0) P0_.diagonal().tail(nc) = gm_sigma2_;   // the Gauss-Markov states start stationary
  nu_.resize(m_);
  DoReset();
  return OkStatus();
}

void KalmanImuFuser::DoReset() {
  started_ = false;
  switched_ = false;
  tv_epochs_ = 0;
  rw_cov_.setZero();
  x_ = Eigen::VectorXd::Zero(P0_.rows());
  P_ = P0_;
}

const Eigen::VectorXd& KalmanImuFuser::GaussMarkovPhi(double dt_s) {
  if (dt_s != gm_phi_dt_) {
    gm_phi_dt_ = dt_s;
    gm_phi_ = (-dt_s / gm_tau_s_.array()).exp().matrix();
  }
  return gm_phi_;
}

std::string KalmanImuFuser::Describe() const {
  std::ostringstream os;
  os.precision(3);
  os << name_ << " (3-axis, " << (options_.kalman_steady_state ? "steady-state gain" : "time-varying")
     << ", q_w = " << q_w_ << " rad^2/s^3";
  os << DescribeGaussMarkovStates(model_, gm_gyros_);
  os << ")";
  return os.str();
}

StatusOr<ImuPredictedNoise> KalmanImuFuser::PredictedForSubset(std::uint64_t mask) {
  if (mask == 0 || (mask & ~FullGyroMask(m_)) != 0) return InvalidArgumentError(name_ + ": bad gyro subset mask");
  VGYRO_ASSIGN_OR_RETURN(ImuKalmanSteadyState ss,
                         SolveImuKalmanSteadyState(model_, H_, q_w_, Indices(mask), options_.kalman_gauss_markov));
  return ss.noise;
}

ImuFuseResult KalmanImuFuser::DoUpdate(double t_s, const double* rates, std::uint64_t mask) {
  const bool first = !started_;
  const double dt = first ? -1.0 : t_s - last_t_s_;
  started_ = true;
  last_t_s_ = t_s;
  if (!first && switched_) return SteadyState(dt, rates, mask);
  return TimeVarying(dt, rates, mask);
}

ImuFuseResult KalmanImuFuser::TimeVarying(double dt_s, const double* rates, std::uint64_t mask) {
  if (dt_s > 0) {
    P_.topLeftCorner(3, 3).diagonal().array() += q_w_ * dt_s;
    P_.block(3, 3, m_, m_).noalias() += model_.Q_rad2_per_s3() * dt_s;
    const Eigen::Index nc = static_cast<Eigen::Index>(gm_gyros_.size());
    if (nc > 0) {
      const Eigen::VectorXd& phis = GaussMarkovPhi(dt_s);
      for (Eigen::Index j = 0; j < nc; ++j) {   // c = phi c + eta
        const Eigen::Index cj = 3 + m_ + j;
        const double phi = phis(j);
        x_(cj) *= phi;
        P_.row(cj) *= phi;
        P_.col(cj) *= phi;
        P_(cj, cj) += gm_sigma2_(j) * (1.0 - phi * phi);
      }
    }
  }
  ImuFuseResult r;
  if (mask == 0) return r;
  const std::vector<int> idx = Indices(mask);
  const Eigen::Index s = static_cast<Eigen::Index>(idx.size());
  const Eigen::Index n = P_.rows();
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(s, n);
  Eigen::VectorXd nu(s);
  for (Eigen::Index a = 0; a < s; ++a) {
    C.row(a).head(3) = H_.row(idx[static_cast<size_t>(a)]);
    C(a, 3 + idx[static_cast<size_t>(a)]) = 1.0;
    if (!gm_gyros_.empty() && gm_col_[static_cast<size_t>(idx[static_cast<size_t>(a)])] >= 0) {
      C(a, gm_col_[static_cast<size_t>(idx[static_cast<size_t>(a)])]) = 1.0;   // + c_i
    }
  }
  const Eigen::MatrixXd Rs = Sub(R_d_, idx, idx);
  for (Eigen::Index a = 0; a < s; ++a) nu(a) = rates[idx[static_cast<size_t>(a)]];
  nu.noalias() -= C * x_;
  const Eigen::MatrixXd HP = C * P_;                       // s x n
  Eigen::MatrixXd S = HP * C.transpose() + Rs;
  Eigen::LLT<Eigen::MatrixXd> llt(S);
  const Eigen::MatrixXd Kt = llt.solve(HP);                // K' (s x n)
  x_.noalias() += Kt.transpose() * nu;
  // Joseph form: P = M - (M C' - K R) K', M = P - K C P.
  Eigen::MatrixXd M = P_;
  M.noalias() -= Kt.transpose() * HP;
  Eigen::MatrixXd MCt = M * C.transpose();
  MCt.noalias() -= Kt.transpose() * Rs;
  P_ = M;
  P_.noalias() -= MCt * Kt;
  P_ = 0.5 * (P_ + P_.transpose()).eval();
  last_gain_ = Kt.transpose();
  r.gyros_used_mask = mask;
  r.gyros_used = static_cast<int>(s);
  const Eigen::MatrixXd Hs = Rows(H_, idx);
  if (!FullColumnRank(Hs, H_.norm() / std::sqrt(static_cast<double>(H_.rows())))) {
    r.status = ImuFuseStatus::kRankDeficient;   // the state is updated, but the rate is not observable
    return r;
  }
  r.rate_rad_s = x_.head(3);
  r.covariance_rad2_per_s2 = P_.topLeftCorner(3, 3);
  r.status = mask == FullGyroMask(m_) ? ImuFuseStatus::kAllGyros : ImuFuseStatus::kSubset;
  if (options_.kalman_steady_state && ++tv_epochs_ >= full_ss_.convergence_epochs) {
    switched_ = true;
    rw_cov_ = P_.topLeftCorner(3, 3) - full_ss_.stationary_covariance;
  }
  return r;
}

ImuFuseResult KalmanImuFuser::SteadyState(double dt_s, const double* rates, std::uint64_t mask) {
  ImuFuseResult r;
  const ImuKalmanSteadyState* ss = nullptr;
  if (mask == FullGyroMask(m_)) {
    ss = &full_ss_;
  } else if (mask != 0) {
    auto it = ss_cache_.find(mask);
    if (it == ss_cache_.end()) {
      auto solved = SolveImuKalmanSteadyState(model_, H_, q_w_, Indices(mask), options_.kalman_gauss_markov);
      if (solved.ok()) {
        if (static_cast<int>(ss_cache_.size()) >= options_.max_cached_subsets) ss_cache_.clear();
        ss = &ss_cache_.emplace(mask, std::move(*solved)).first->second;
      }
    } else {
      ss = &it->second;
    }
  }
  rw_cov_ += (ss ? ss->noise.rrw_psd_rad2_per_s3 : full_ss_.noise.rrw_psd_rad2_per_s3) * dt_s;
  const Eigen::Index nc = static_cast<Eigen::Index>(gm_gyros_.size());
  if (nc > 0) x_.tail(nc).array() *= GaussMarkovPhi(dt_s).array();   // c's prediction
  if (mask == 0) return r;
  r.gyros_used_mask = mask;
  r.gyros_used = PopCount(mask);
  if (ss == nullptr) {
    r.status = ImuFuseStatus::kRankDeficient;
    return r;
  }
  const Eigen::Index s = static_cast<Eigen::Index>(ss->gyros.size());
  auto nu = nu_.head(s);
  for (Eigen::Index a = 0; a < s; ++a) {
    const int j = ss->gyros[static_cast<size_t>(a)];
    nu(a) = rates[j] - H_.row(j).dot(x_.head<3>()) - x_(3 + j);
    if (nc > 0 && gm_col_[static_cast<size_t>(j)] >= 0) nu(a) -= x_(gm_col_[static_cast<size_t>(j)]);
  }
  x_.noalias() += ss->gain * nu;
  r.rate_rad_s = x_.head(3);
  r.covariance_rad2_per_s2 = ss->stationary_covariance + rw_cov_;
  r.status = s == m_ ? ImuFuseStatus::kAllGyros : ImuFuseStatus::kSubset;
  return r;
}

StatusOr<std::unique_ptr<ImuFuser>> MakeImuFuser(const FuserOptions& options, const ArrayNoiseModel& model,
                                                 const Eigen::MatrixXd& H) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int m = model.num_gyros();
  if (m < 3 || m > kMaxFuserGyros) {
    return InvalidArgumentError("a 3-axis fuser takes 3 to " + std::to_string(kMaxFuserGyros) + " gyros, model has " +
                                std::to_string(m));
  }
  if (H.rows() != m || H.cols() != 3 || !H.allFinite()) {
    return InvalidArgumentError("a 3-axis fuser needs H of " + std::to_string(m) + " x 3 finite entries, got " +
                                std::to_string(H.rows()) + " x " + std::to_string(H.cols()));
  }
  if (options.kind == FuserKind::kKalman) {
    VGYRO_ASSIGN_OR_RETURN(auto k, KalmanImuFuser::Create(options, model, H));
    return std::unique_ptr<ImuFuser>(std::move(k));
  }
  VGYRO_ASSIGN_OR_RETURN(auto s, StaticImuFuser::Create(options, model, H));
  return std::unique_ptr<ImuFuser>(std::move(s));
}

}  // namespace vgyro
