// vgyro/filters/target_tau_weights.h: static weights that minimize the virtual gyro's Allan variance at a
// chosen averaging time (issue 12 item 4; docs/fusion.md "Target-tau weights").
//
// With A(tau) the model's g x g expected Allan covariance at tau (models/theory.h: R/tau + Q tau/3 plus
// the model's extra per-gyro terms on the diagonal), the virtual gyro c'y has Allan variance c'A(tau)c.
// Its minimum under 1'c = 1 is
//   c(tau) = A(tau)^-1 1 / (1'A(tau)^-1 1),   min c'A(tau)c = 1 / (1'A(tau)^-1 1)
// (Lagrange, as for Eq. 43), computed by MinimumDriftWeights (one LDLT, the library's singularity rule:
// a singular or indefinite A(tau) is kFailedPrecondition). Limits: A(tau)/tau -> Q/3 as tau -> inf
// (OLC, c = Q^-1 1/(1'Q^-1 1), when Q is positive definite; the flicker floor is constant and a
// Gauss-Markov term decays like 1/tau, so neither moves the limit), and tau A(tau) -> R as tau -> 0
// without quantization (the R^-1 weights of the ARW bound).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::MinimumDrift w, vgyro::TargetTauWeights(model, 100.0));
//   double av = 1.0 / w.ones_inv_ones;   // the output's Allan variance at 100 s, (rad/s)^2
#ifndef VGYRO_FILTERS_TARGET_TAU_WEIGHTS_H_
#define VGYRO_FILTERS_TARGET_TAU_WEIGHTS_H_

#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/min_drift_weights.h"

namespace vgyro {

// A(tau) of the model, (rad/s)^2 (TheoreticalAllanCovariance at m = tau / T, extra terms included,
// interval-averaged random walk). kInvalidArgument unless tau_s is finite and >= the sample period.
StatusOr<Eigen::MatrixXd> TargetTauAllanCovariance(const ArrayNoiseModel& model, double tau_s);

// The weights c(tau) and 1'A(tau)^-1 1 (the minimum Allan variance at tau is its inverse).
StatusOr<MinimumDrift> TargetTauWeights(const ArrayNoiseModel& model, double tau_s);

}  // namespace vgyro

#endif  // VGYRO_FILTERS_TARGET_TAU_WEIGHTS_H_
