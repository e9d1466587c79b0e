// vgyro/filters/kalman_allan.h: the exact Allan variance of the steady-state Kalman virtual gyro's output
// (issue 12 item 4; derivation in docs/fusion.md "Predicted Allan curve of the Kalman filter").
//
// The steady-state filter is LTI. With z = w 1 + b (what the gyros see), its estimate obeys
// z_hat_k = (I - K_z) z_hat_{k-1} + K_z y_k and w_hat accumulates gamma' K_z times the innovation, so the
// transfer from the measurements to the output is G(z) = gamma' K_z (I - (I - K_z) z^-1)^-1: stable, with
// impulse response h_j = gamma' K_z (I - K_z)^j = sum_i a_i d_i p_i^j beta_i' in the filter's modes
// (K_z = L U diag(d) U' L^-1, p_i = 1 - d_i, a = gamma' L U, beta_i' = row i of U' L^-1).
// The overlapping Allan variance at cluster size m is half the variance of the Allan filter f_m
// (1/m times m ones then m minus ones) applied to the output: for the white noise v (R_d = R/T) that is
// (1/2) sum_n (f_m * h)_n R_d (f_m * h)_n', for the random walk b (Q_d = Q T per step) the same with the
// cumulative sum F_m = f_m * step in place of f_m. Both are finite sums over the modes, in closed form
// except for sums of length 2m (O(s m) per scale, s = gyros): exact, no spectral quadrature. With interval-
// averaged random walk samples (the simulator's default) the random walk's samples are (b_k + b_{k+1})/2
// plus white N(0, Q_d/12): F_m is convolved with [1/2, 1/2] and R_d gains Q_d/12.
//
// The model's extra per-gyro terms and the filter's Gauss-Markov states (issue 12 item 4). When the filter
// carries Gauss-Markov states (FuserOptions::kalman_gauss_markov) its closed loop A_o = (I - K_o H_o) F_o
// is no longer symmetric in the modes above, and the extra terms add inputs the modes do not cover, so a
// general state-space evaluation is used instead (automatically when either applies, or on request), in
// two independent parts so that no sum cancels badly. (1) The stationary inputs: the white noise (R_d
// [+ Q_d/12 interval-averaged]), each Gauss-Markov term as its AR(1) state (exact), the bias instability
// as the simulator's bank of kFlickerRelaxations AR(1) relaxations (models/theory.h; within 1.5e-3 of the
// theory's 1/f shape below m = 4^8) and quantization ((q_k - q_{k-1}) / T) drive the joint state
// [o_k; AR states; eps_k], o_k = A_o o_{k-1} + K_o y_k; its stationary covariance Sigma (doubling Lyapunov
// solve) gives the output's autocovariance rho(delta) = C T^delta Sigma C', and AV_1(m) = sum_delta
// kappa_m(delta) rho(delta) / 2m^2 with kappa_m the autocorrelation of (-1 x m, +1 x m). (2) The random walks
// (Delta y_k = (u_k + u_{k-1})/2 interval-averaged or u_{k-1} point, and the true rate's) through the
// output's first differences: AV_2(m) = sum_delta tau_m(delta) gamma_d(delta) / 2m^2, tau_m the
// autocorrelation of the triangle (1, 2, .., m, .., 1) (closed form). Both are finite sums: exact. A rate
// ramp K adds (G(1) K)^2 tau^2 / 2 with G(1) = gamma' S_z (I - A_o)^-1 K_o the filter's DC gain.
// One pass over the lags 0 .. 2 max(m) - 1 serves every scale (no O(m) arrays).
// Cost O(n^3 log) once plus O(n_o n) per lag (n = the size of that state; 12 per gyro with flicker).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(auto av, vgyro::KalmanPredictedAllanVariance(model, q_w, all_gyros, {1, 2, 4}, {}));
#ifndef VGYRO_FILTERS_KALMAN_ALLAN_H_
#define VGYRO_FILTERS_KALMAN_ALLAN_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/random_walk_sampling.h"

namespace vgyro {

struct KalmanAllanOptions {
  // How the gyros' random walk is sampled in the data (the simulator's default: interval average).
  RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage;
  // PSD of a random walk of the true rate, rad^2/s^3: 0 = a static record (the output's own Allan
  // variance); the filter's q_w gives the Allan variance of the output error under the filter's model.
  double true_rate_q_w_rad2_per_s3 = 0.0;
  // The filter: Gauss-Markov states as in FuserOptions::kalman_gauss_markov (the fuser's default).
  KalmanGaussMarkov gauss_markov = KalmanGaussMarkov::kStates;
  // Add the model's extra terms of the measured gyros to the data (Gauss-Markov, bias instability,
  // quantization, rate ramp). false: R and Q only.
  bool include_extra_terms = true;
  // Use the general state-space evaluation even when the modal one applies (tests; same result).
  bool state_space = false;
};

// Allan variance, (rad/s)^2, of the steady-state Kalman output (gain of SolveKalmanSteadyState for
// `gyros`, q_w as there) at each cluster size m (>= 1, tau = m T). kInvalidArgument for bad m or options,
// kFailedPrecondition when the steady state cannot be solved.
StatusOr<std::vector<double>> KalmanPredictedAllanVariance(const ArrayNoiseModel& model, double q_w_rad2_per_s3,
                                                           const std::vector<int>& gyros,
                                                           const std::vector<std::int64_t>& m,
                                                           const KalmanAllanOptions& options = {});

// The general state-space evaluation above for any stable LTI filter of the measured gyros `gyros`:
// o_k = closed_loop o_{k-1} + gain y_S,k (gain: n_o x s), output `output` o_k (p x n_o; p rates). Used by
// KalmanPredictedAllanVariance (p = 1, output [gamma' 0]) and by the 3-axis Kalman filter's prediction
// (imu_kalman_allan.h; p = 3, output [Gamma 0]). Returns the p x p overlapping Allan covariance of the
// output, (rad/s)^2, at each cluster size m, on data drawn from `model` (options: sampling,
// include_extra_terms, true_rate_q_w (p = 1 only: the output is then the error against a random-walk true
// rate seen by every gyro)). kInvalidArgument for inconsistent dimensions or bad m, kFailedPrecondition
// when the filter is not stable.
StatusOr<std::vector<Eigen::MatrixXd>> LinearFilterAllanCovariance(const ArrayNoiseModel& model,
                                                                   const std::vector<int>& gyros,
                                                                   const Eigen::MatrixXd& gain,
                                                                   const Eigen::MatrixXd& closed_loop,
                                                                   const Eigen::MatrixXd& output,
                                                                   const std::vector<std::int64_t>& m,
                                                                   const KalmanAllanOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_FILTERS_KALMAN_ALLAN_H_
