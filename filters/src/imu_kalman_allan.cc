// The exact Allan covariance of the 3-axis steady-state Kalman output. Derivation: imu_kalman_allan.h and
// docs/array_description.md ("Predicted Allan covariance of the 3-axis Kalman filter").
#include "vgyro/filters/imu_kalman_allan.h"

#include <algorithm>
#include <string>

#include "vgyro/filters/kalman_allan.h"

namespace vgyro {
namespace {

// S_ij = sum_{n >= 0} x_i(n) x_j(n) for x_i(n) = p_i x_i(n-1) + d_i e(n), e zero from e.size() on: the
// first e.size() terms in blocks, the geometric tail in closed form.
Eigen::MatrixXd ModeSums(const Eigen::VectorXd& d, const std::vector<double>& e) {
  constexpr Eigen::Index kBlock = 2048;
  const Eigen::Index s = d.size();
  const Eigen::ArrayXd p = 1.0 - d.array();
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(s, s);
  Eigen::MatrixXd X(s, kBlock);
  Eigen::ArrayXd x = Eigen::ArrayXd::Zero(s);
  const Eigen::Index n = static_cast<Eigen::Index>(e.size());
  for (Eigen::Index start = 0; start < n; start += kBlock) {
    const Eigen::Index len = std::min(kBlock, n - start);
    for (Eigen::Index c = 0; c < len; ++c) {
      x = p * x + d.array() * e[static_cast<size_t>(start + c)];
      X.col(c) = x.matrix();
    }
    S.noalias() += X.leftCols(len) * X.leftCols(len).transpose();
  }
  const Eigen::MatrixXd pp = p.matrix() * p.matrix().transpose();
  const Eigen::MatrixXd tail = (x.matrix() * x.matrix().transpose()).cwiseProduct(pp).cwiseQuotient(
      (Eigen::MatrixXd::Ones(s, s) - pp));
  return S + tail;
}

}  // namespace

StatusOr<std::vector<Eigen::Matrix3d>> ImuKalmanPredictedAllanCovariance(const ImuKalmanSteadyState& ss,
                                                                         const ArrayNoiseModel& model,
                                                                         const std::vector<std::int64_t>& m,
                                                                         const ImuKalmanAllanOptions& options) {
  const Eigen::Index s = static_cast<Eigen::Index>(ss.gyros.size());
  bool extra = false;
  if (options.include_extra_terms && !model.extra_terms().empty()) {
    for (int i : ss.gyros) {
      if (i < 0 || i >= model.num_gyros()) {
        return InvalidArgumentError("imu kalman allan: bad gyro index in the steady state");
      }
      extra = extra || model.extra_terms()[static_cast<size_t>(i)].any();
    }
  }
  if (ss.gauss_markov || extra || options.state_space) {
    // The state-space evaluation (header): o_k = A_o o_{k-1} + K_o y_k, w_hat = [Gamma 0] o_k.
    Eigen::MatrixXd K, A;
    if (ss.gauss_markov) {
      K = ss.observable_gain;
      A = ss.observable_closed_loop;
      if (s == 0 || K.cols() != s || K.rows() < s || A.rows() != K.rows() || A.cols() != K.rows() ||
          ss.dc_weights.cols() != s || ss.dc_weights.rows() != 3) {
        return InvalidArgumentError("imu kalman allan: the steady state has no observable filter");
      }
    } else {
      if (s == 0 || ss.mode_gains.size() != s || ss.mode_to_z.rows() != s || ss.z_to_mode.rows() != s ||
          ss.dc_weights.cols() != s || ss.dc_weights.rows() != 3) {
        return InvalidArgumentError("imu kalman allan: the steady state has no modal decomposition");
      }
      K = ss.mode_to_z * ss.mode_gains.asDiagonal() * ss.z_to_mode;
      A = Eigen::MatrixXd::Identity(s, s) - K;
    }
    Eigen::MatrixXd out = Eigen::MatrixXd::Zero(3, A.rows());
    out.leftCols(s) = ss.dc_weights;
    KalmanAllanOptions ko;
    ko.sampling = options.sampling;
    ko.include_extra_terms = options.include_extra_terms;
    VGYRO_ASSIGN_OR_RETURN(const std::vector<Eigen::MatrixXd> av,
                           LinearFilterAllanCovariance(model, ss.gyros, K, A, out, m, ko));
    std::vector<Eigen::Matrix3d> res;
    res.reserve(av.size());
    for (const Eigen::MatrixXd& a : av) res.push_back(a);
    return res;
  }
  if (s == 0 || ss.mode_gains.size() != s || ss.mode_to_z.rows() != s || ss.z_to_mode.rows() != s ||
      ss.dc_weights.cols() != s) {
    return InvalidArgumentError("imu kalman allan: the steady state has no modal decomposition");
  }
  if (!(ss.mode_gains.minCoeff() > 0.0) || !(ss.mode_gains.maxCoeff() < 2.0)) {
    return InvalidArgumentError("imu kalman allan: the steady-state filter is not stable (mode gains outside (0, 2))");
  }
  for (std::int64_t mk : m) {
    if (mk < 1) return InvalidArgumentError("imu kalman allan: cluster size " + std::to_string(mk) + " < 1");
  }
  const double T = model.sample_period_s();
  Eigen::MatrixXd R_d(s, s), Q_d(s, s);
  for (Eigen::Index a = 0; a < s; ++a) {
    for (Eigen::Index b = 0; b < s; ++b) {
      const int i = ss.gyros[static_cast<size_t>(a)], j = ss.gyros[static_cast<size_t>(b)];
      R_d(a, b) = model.R_rad2_per_s()(i, j) / T;
      Q_d(a, b) = model.Q_rad2_per_s3()(i, j) * T;
    }
  }
  const bool averaged = options.sampling == RandomWalkSampling::kIntervalAverage;
  if (averaged) R_d += Q_d / 12.0;
  const Eigen::MatrixXd Rt = ss.z_to_mode * R_d * ss.z_to_mode.transpose();
  const Eigen::MatrixXd Qt = ss.z_to_mode * Q_d * ss.z_to_mode.transpose();
  const Eigen::MatrixXd a = ss.dc_weights * ss.mode_to_z;   // 3 x s

  std::vector<Eigen::Matrix3d> out;
  out.reserve(m.size());
  for (std::int64_t mk : m) {
    const size_t len = static_cast<size_t>(2 * mk);
    const double inv = 1.0 / static_cast<double>(mk);
    std::vector<double> f(len), F(len + (averaged ? 1 : 0), 0.0);
    for (size_t n = 0; n < len; ++n) f[n] = n < static_cast<size_t>(mk) ? -inv : inv;
    double cum = 0.0;
    for (size_t n = 0; n + 1 < len; ++n) {   // F_{2m-1} = 0: f sums to zero
      cum += f[n];
      F[n] = cum;
    }
    if (averaged) {   // F * [1/2, 1/2]
      for (size_t n = F.size() - 1; n > 0; --n) F[n] = 0.5 * (F[n] + F[n - 1]);
      F[0] *= 0.5;
    }
    const Eigen::MatrixXd M = Rt.cwiseProduct(ModeSums(ss.mode_gains, f)) + Qt.cwiseProduct(ModeSums(ss.mode_gains, F));
    Eigen::Matrix3d A = 0.5 * a * M * a.transpose();
    out.push_back(0.5 * (A + A.transpose()));
  }
  return out;
}

}  // namespace vgyro
