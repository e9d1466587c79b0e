#include "vgyro/filters/imu_fdi.h"

#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>

namespace vgyro {
namespace {

// Regularized lower incomplete gamma P(a, x) by its power series (x < a + 1).
double GammaPSeries(double a, double x) {
  double term = 1.0 / a, sum = term;
  for (int n = 1; n < 10000; ++n) {
    term *= x / (a + n);
    sum += term;
    if (std::abs(term) < std::abs(sum) * 1e-16) break;
  }
  return sum * std::exp(-x + a * std::log(x) - std::lgamma(a));
}

// Regularized upper incomplete gamma Q(a, x) by the Lentz continued fraction (x >= a + 1).
double GammaQFraction(double a, double x) {
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 10000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1.0) < 1e-16) break;
  }
  return std::exp(-x + a * std::log(x) - std::lgamma(a)) * h;
}

}  // namespace

double ChiSquareSurvival(int dof, double x) {
  if (!(x > 0)) return 1.0;
  const double a = 0.5 * dof, z = 0.5 * x;
  return z < a + 1.0 ? 1.0 - GammaPSeries(a, z) : GammaQFraction(a, z);
}

double ChiSquareUpperQuantile(int dof, double alpha) {
  double lo = 0.0, hi = std::max(1.0, static_cast<double>(dof));
  while (ChiSquareSurvival(dof, hi) > alpha) hi *= 2.0;
  for (int it = 0; it < 200; ++it) {   // bisection on log survival
    const double mid = 0.5 * (lo + hi);
    if (ChiSquareSurvival(dof, mid) > alpha) lo = mid; else hi = mid;
    if (hi - lo < 1e-12 * hi) break;
  }
  return 0.5 * (lo + hi);
}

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
    f.S_ = LU * x.matrix().asDiagonal() * LU.transpose() + Rp;   // prior + measurement noise
  } else {
    f.K_ = Eigen::MatrixXd::Zero(k, k);
    f.S_ = Rp;
  }
  f.S_ = 0.5 * (f.S_ + f.S_.transpose()).eval();
  f.s_llt_.compute(f.S_);
  if (f.s_llt_.info() != Eigen::Success) return FailedPreconditionError("fdi: innovation covariance not positive definite");
  f.Sinv_A_ = f.s_llt_.solve(f.P_);
  f.a_norm_ = (f.P_.array() * f.Sinv_A_.array()).colwise().sum().transpose();
  // Isolation needs every pair of signatures to be distinguishable (not collinear in the S^-1 metric).
  f.can_isolate_ = k >= 2;
  if (f.can_isolate_) {
    const Eigen::MatrixXd G = f.P_.transpose() * f.Sinv_A_;   // a_i' S^-1 a_j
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
  f.threshold_ = ChiSquareUpperQuantile(static_cast<int>(k), options.false_alarm_per_epoch);
  f.window_ = Eigen::MatrixXd::Zero(k, options.window_epochs);
  f.Reset();
  return f;
}

void ParityFdi::Reset() {
  sum_ = Eigen::VectorXd::Zero(P_.rows());
  beta_ = Eigen::VectorXd::Zero(P_.rows());
  window_.setZero();
  head_ = 0;
  filled_ = 0;
  started_ = false;
}

StatusOr<FdiResult> ParityFdi::Update(const Eigen::Ref<const Eigen::VectorXd>& y) {
  if (y.size() != P_.cols() || !y.allFinite()) {
    return InvalidArgumentError("fdi: an epoch needs " + std::to_string(P_.cols()) + " finite rates");
  }
  const Eigen::VectorXd p = P_ * y;
  if (!started_ && options_.track_bias) {
    beta_ = p;   // the first epoch sets the bias level (its innovation is not tested)
    started_ = true;
    FdiResult r;
    r.threshold = threshold_;
    r.glr = Eigen::VectorXd::Zero(P_.cols());
    return r;
  }
  started_ = true;
  const Eigen::VectorXd nu = p - beta_;
  sum_ += nu - window_.col(head_);
  window_.col(head_) = nu;
  head_ = (head_ + 1) % static_cast<int>(window_.cols());
  filled_ = std::min<int>(filled_ + 1, static_cast<int>(window_.cols()));
  const double Lw = static_cast<double>(filled_);
  FdiResult r;
  r.threshold = threshold_;
  const Eigen::VectorXd Sinv_s = s_llt_.solve(sum_);
  r.statistic = sum_.dot(Sinv_s) / Lw;
  r.alarm = r.statistic > threshold_;
  r.glr = (Sinv_A_.transpose() * sum_).array().square() / (Lw * a_norm_.array());
  if (r.alarm && can_isolate_) r.glr.maxCoeff(&r.isolated_gyro);
  if (!r.alarm) beta_.noalias() += K_ * nu;   // frozen during an alarm
  return r;
}

}  // namespace vgyro
