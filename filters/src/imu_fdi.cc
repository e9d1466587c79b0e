#include "vgyro/filters/imu_fdi.h"

#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

namespace vgyro {

Status FdiOptions::Validate() const {
  if (!(false_alarm_per_epoch > 0 && false_alarm_per_epoch < 1)) {
    return InvalidArgumentError("fdi: false_alarm_per_epoch must be in (0, 1)");
  }
  if (window_epochs < 1 || window_epochs > (1 << 20)) return InvalidArgumentError("fdi: window_epochs must be 1 .. 2^20");
  return OkStatus();
}

StatusOr<ParityFdi> ParityFdi::Create(const ArrayNoiseModel& model, const Eigen::MatrixXd& H, const FdiOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const Eigen::Index m = model.num_gyros();
  if (H.rows() != m || H.cols() < 1 || !H.allFinite()) return InvalidArgumentError("fdi: H must be m x r and finite");
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(H, Eigen::ComputeFullU);
  const Eigen::VectorXd& sv = svd.singularValues();
  const Eigen::Index r = H.cols();
  if (!(sv(r - 1) > 1e-6 * sv(0))) return FailedPreconditionError("fdi: H does not have full column rank");
  if (m - r < 1) {
    return FailedPreconditionError("fdi: " + std::to_string(m) + " gyros for " + std::to_string(r) +
                                   " axes leave no redundancy (parity space is empty)");
  }
  ParityFdi f;
  f.options_ = options;
  f.P_ = svd.matrixU().rightCols(m - r).transpose();   // orthonormal rows, P H = 0
  const Eigen::Index k = m - r;
  const Eigen::MatrixXd Rp = f.P_ * model.R_per_sample() * f.P_.transpose();
  const Eigen::MatrixXd Qp = f.P_ * model.Q_per_sample() * f.P_.transpose();
  Eigen::LLT<Eigen::MatrixXd> llt(Rp);
  if (llt.info() != Eigen::Success) return FailedPreconditionError("fdi: P R P' is not positive definite");
  f.Rp_ = Rp;
  f.Qp_ = options.track_bias ? Qp : Eigen::MatrixXd::Zero(k, k);
  if (options.track_bias) {
    // Steady-state filter on beta (F = I, H = I): in coordinates whitened by Rp = L L', Qw = U diag(q) U',
    // the prior covariance is L U diag(x) U' L' with x^2/(1+x) = q, the gain L U diag(x/(1+x)) U' L^-1.
    const Eigen::MatrixXd L = llt.matrixL();
    const Eigen::MatrixXd A = L.triangularView<Eigen::Lower>().solve(Qp);
    Eigen::MatrixXd Qw = L.triangularView<Eigen::Lower>().solve(A.transpose());
    Qw = 0.5 * (Qw + Qw.transpose()).eval();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(Qw);
    const Eigen::VectorXd q = es.eigenvalues().cwiseMax(0.0);
    const Eigen::ArrayXd x = (q.array() + (q.array().square() + 4.0 * q.array()).sqrt()) / 2.0;
    const Eigen::MatrixXd LU = L * es.eigenvectors();
    const Eigen::MatrixXd LtinvU = L.transpose().triangularView<Eigen::Upper>().solve(es.eigenvectors());
    f.K_ = LU * (x / (1.0 + x)).matrix().asDiagonal() * LtinvU.transpose();
    f.Pss_ = LU * x.matrix().asDiagonal() * LU.transpose();
    f.S_ = f.Pss_ + Rp;   // prior + measurement noise
  } else {
    f.K_ = Eigen::MatrixXd::Zero(k, k);
    f.Pss_ = Eigen::MatrixXd::Zero(k, k);
    f.S_ = Rp;
  }
  f.S_ = 0.5 * (f.S_ + f.S_.transpose()).eval();
  Eigen::LLT<Eigen::MatrixXd> sl(f.S_);
  if (sl.info() != Eigen::Success) return FailedPreconditionError("fdi: innovation covariance not positive definite");
  // Isolation needs every pair of signatures to be distinguishable (not collinear in the S^-1 metric).
  f.can_isolate_ = k >= 2;
  if (f.can_isolate_) {
    const Eigen::MatrixXd G = f.P_.transpose() * sl.solve(f.P_);   // a_i' S^-1 a_j
    for (Eigen::Index i = 0; i < m && f.can_isolate_; ++i) {
      for (Eigen::Index j = i + 1; j < m; ++j) {
        const double c = G(i, j) / std::sqrt(G(i, i) * G(j, j));
        if (std::abs(c) > 0.999) {
          f.can_isolate_ = false;
          break;
        }
      }
    }
  }
  f.steady_llt_.compute(static_cast<double>(options.window_epochs) * f.S_);
  f.steady_CinvA_ = f.steady_llt_.solve(f.P_);
  f.steady_anorm_ = (f.P_.array() * f.steady_CinvA_.array()).colwise().sum().transpose();
  f.threshold_ = ChiSquareUpperQuantile(options.false_alarm_per_epoch, static_cast<double>(k));
  f.window_ = Eigen::MatrixXd::Zero(k, options.window_epochs);
  f.window_S_.assign(static_cast<size_t>(options.window_epochs), Eigen::MatrixXd::Zero(k, k));
  f.Reset();
  return f;
}

void ParityFdi::Reset() {
  const Eigen::Index k = P_.rows();
  sum_ = Eigen::VectorXd::Zero(k);
  beta_ = Eigen::VectorXd::Zero(k);
  sum_S_ = Eigen::MatrixXd::Zero(k, k);
  window_.setZero();
  for (auto& S : window_S_) S.setZero();
  Pprior_ = Rp_ + Qp_;   // after the first epoch sets beta = p (error covariance Rp)
  steady_ = !options_.track_bias;
  steady_in_window_ = 0;
  window_steady_.assign(static_cast<size_t>(window_.cols()), false);
  head_ = 0;
  filled_ = 0;
  started_ = false;
}

StatusOr<FdiResult> ParityFdi::Update(const Eigen::Ref<const Eigen::VectorXd>& y) {
  if (y.size() != P_.cols() || !y.allFinite()) {
    return InvalidArgumentError("fdi: an epoch needs " + std::to_string(P_.cols()) + " finite rates");
  }
  const Eigen::VectorXd p = P_ * y;
  FdiResult r;
  r.threshold = threshold_;
  if (!started_ && options_.track_bias) {
    beta_ = p;   // the first epoch sets the bias level (its innovation is not tested)
    started_ = true;
    r.glr = Eigen::VectorXd::Zero(P_.cols());
    return r;
  }
  started_ = true;
  const Eigen::VectorXd nu = p - beta_;
  const Eigen::MatrixXd& S_now = steady_ ? S_ : Eigen::MatrixXd(Pprior_ + Rp_);
  sum_ += nu - window_.col(head_);
  window_.col(head_) = nu;
  const int L = static_cast<int>(window_.cols());
  const size_t slot = static_cast<size_t>(head_);
  if (window_steady_[slot]) --steady_in_window_;
  window_steady_[slot] = steady_;
  if (steady_) ++steady_in_window_;
  sum_S_ += S_now - window_S_[slot];
  window_S_[slot] = S_now;
  head_ = (head_ + 1) % L;
  filled_ = std::min<int>(filled_ + 1, L);
  const bool use_steady = steady_in_window_ == L;   // the window holds L steady-state innovations: C = L S
  if (!use_steady) c_llt_.compute(sum_S_);
  const Eigen::LLT<Eigen::MatrixXd>& C = use_steady ? steady_llt_ : c_llt_;
  const Eigen::VectorXd Cinv_s = C.solve(sum_);
  r.statistic = sum_.dot(Cinv_s);
  r.alarm = r.statistic > threshold_;
  // GLR per gyro: (a_j'C^-1 s)^2 / (a_j'C^-1 a_j).
  if (use_steady) {
    r.glr = (P_.transpose() * Cinv_s).array().square() / steady_anorm_.array();
  } else {
    const Eigen::MatrixXd CinvA = c_llt_.solve(P_);
    r.glr = (P_.transpose() * Cinv_s).array().square() / (P_.array() * CinvA.array()).colwise().sum().transpose();
  }
  if (r.alarm && can_isolate_) r.glr.maxCoeff(&r.isolated_gyro);
  if (!options_.track_bias) return r;
  if (steady_) {
    if (!r.alarm) beta_.noalias() += K_ * nu;   // frozen during an alarm
    return r;
  }
  // Time-varying phase: K = P^- S^-1, P^+ = P^- - K P^-, next prior P^+ + Qp.
  if (!r.alarm) {
    Eigen::LLT<Eigen::MatrixXd> sl(S_now);
    const Eigen::MatrixXd Kt = sl.solve(Pprior_);   // K' (S and P symmetric)
    beta_.noalias() += Kt.transpose() * nu;
    Pprior_ -= Pprior_ * Kt;
    Pprior_ = 0.5 * (Pprior_ + Pprior_.transpose()).eval();
  }
  Pprior_ += Qp_;
  if ((Pprior_ - Pss_).norm() < 1e-6 * Pss_.norm()) steady_ = true;
  return r;
}

}  // namespace vgyro
