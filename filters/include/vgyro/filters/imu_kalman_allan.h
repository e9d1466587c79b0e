// vgyro/filters/imu_kalman_allan.h: the exact 3 x 3 Allan covariance of the steady-state 3-axis Kalman
// virtual IMU's output (issue 18 item 6; derivation in docs/array_description.md "Predicted Allan
// covariance of the 3-axis Kalman filter").
//
// The steady-state filter (imu_fuser.h, SolveImuKalmanSteadyState) is LTI. With z = H_S w + b_S what the
// gyros see, its estimate obeys z_hat_k = (I - K_z) z_hat_{k-1} + K_z y_k and w_hat_k = Gamma z_hat_k + const
// (the state moves by Lambda (z_hat_k - z_hat_{k-1}) with C Lambda = I), so the transfer from the
// measurements to the output is G(z) = Gamma K_z (I - (I - K_z) z^-1)^-1, the 3-axis form of
// kalman_allan.h. In the filter's modes (K_z = V diag(d) V^-1, V = mode_to_z, poles p_i = 1 - d_i) the
// output is w_hat = sum_i a_i xi_i with a = Gamma V (3 x s) and xi_i,k = p_i xi_i,k-1 + d_i (V^-1 y_k)_i.
// The overlapping Allan covariance at cluster size m is half the covariance of the Allan filter f_m (m
// samples of -1/m, m of +1/m) applied to the output:
//   A(m) = 1/2 a (Rt o S_f + Qt o S_F) a',  Rt = V^-1 R_d V^-T,  Qt = V^-1 Q_d V^-T   (o: entrywise)
// where S_f,ij = sum_n g_i(n) g_j(n), g_i = f_m * (d_i p_i^n) (the recursion g_i(n) = p_i g_i(n-1) + d_i f_n,
// geometric after 2m samples, so the tail is g_i g_j p_i p_j / (1 - p_i p_j) in closed form), and S_F the
// same with the cumulative sum F_m of f_m (the random walk's increments u ~ N(0, Q_d) enter through it).
// Interval-averaged random-walk samples (the simulator's default): F_m convolved with [1/2, 1/2] and R_d
// gains Q_d/12, as in kalman_allan.h. O(s^2 m) per scale (s gyros); exact, no spectral quadrature.
// A static record (constant true rate).
//
// The model's extra per-gyro terms and the filter's Gauss-Markov states (issue 12 item 4). A filter with
// Gauss-Markov states (ss.gauss_markov, imu_fuser.h) has no such modal form (its closed loop A_o =
// (I - K_o H_o) F_o on o = [z_S; c_S] is not I - K_z), and the extra terms of the data (Gauss-Markov, bias
// instability, quantization, rate ramp) are inputs the modes do not cover. Either case (or
// options.state_space) uses the general state-space evaluation of kalman_allan.h
// (LinearFilterAllanCovariance) on o_k = A_o o_{k-1} + K_o y_k with the output w_hat = [Gamma 0] o_k:
// K_o = observable_gain, A_o = observable_closed_loop with the states; K_z and I - K_z from the modes without
// them (kOff: the true Allan covariance of a filter that does not model the terms in its data). Exact in
// the same sense as the single-axis prediction (the bias instability as the simulator's AR(1) bank).
//
// Example:
//   auto kf = vgyro::KalmanImuFuser::Create(opt, model, H);
//   auto av = vgyro::ImuKalmanPredictedAllanCovariance((*kf)->full_steady_state(), model, {1, 64, 4096});
//   // (*av)[1] is the 3 x 3 Allan covariance at tau = 64 T, (rad/s)^2.
#ifndef VGYRO_FILTERS_IMU_KALMAN_ALLAN_H_
#define VGYRO_FILTERS_IMU_KALMAN_ALLAN_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/filters/imu_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/random_walk_sampling.h"

namespace vgyro {

struct ImuKalmanAllanOptions {
  // How the gyros' random walk is sampled in the data (the simulator's default: interval average).
  RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage;
  // Add the model's extra terms of the measured gyros to the data (Gauss-Markov, bias instability,
  // quantization, rate ramp). false: R and Q only (for a filter with Gauss-Markov states, data without the
  // terms it models).
  bool include_extra_terms = true;
  // Use the state-space evaluation even when the modal one applies (tests; same result).
  bool state_space = false;
};

// 3 x 3 Allan covariance, (rad/s)^2, of the output of the steady-state filter `ss` (its gyros, its modes)
// at each cluster size m (>= 1, and <= 2^31 for the state-space form; tau = m T). kInvalidArgument for a
// bad m or a steady state without modes (or, with Gauss-Markov states, without its observable filter),
// kFailedPrecondition when the filter is not stable.
StatusOr<std::vector<Eigen::Matrix3d>> ImuKalmanPredictedAllanCovariance(const ImuKalmanSteadyState& ss,
                                                                         const ArrayNoiseModel& model,
                                                                         const std::vector<std::int64_t>& m,
                                                                         const ImuKalmanAllanOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_FILTERS_IMU_KALMAN_ALLAN_H_
