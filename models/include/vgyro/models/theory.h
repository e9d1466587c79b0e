// vgyro/models/theory.h: theoretical Allan variance and covariance of an array model (MATH.md §2).
//
//   E[AC_ij(tau)] = R_ij / tau + Q_ij tau / 3            (rad/s)^2, tau = m T
// (exact for interval-averaged samples; a point-sampled random walk adds Q_ij T^2 / (6 tau)).
// Extra per-gyro terms add to the diagonal: quantization 3 q^2 / tau^2; bias instability
// (flicker) 2 ln2 B^2 / pi (the 0.664 B floor); first-order Gauss-Markov (sigma, Tc) by its exact formula.
//
// Example:
//   Eigen::MatrixXd ac = vgyro::TheoreticalAllanCovariance(model, 64.0);   // at m = 64
#ifndef VGYRO_MODELS_THEORY_H_
#define VGYRO_MODELS_THEORY_H_

#include <vector>

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"

namespace vgyro {

struct TheoryOptions {
  bool point_sampled_random_walk = false;  // add Q T^2 / (6 tau)
  bool include_extra_terms = true;         // add the model's ExtraNoiseTerms to the diagonal
};

// g x g expected Allan covariance at cluster size m (samples, m >= 1), (rad/s)^2.
Eigen::MatrixXd TheoreticalAllanCovariance(const ArrayNoiseModel& model, double m, const TheoryOptions& options = {});
// The Allan variance of a first-order Gauss-Markov process of unit variance at x = tau / Tc:
// (2x - 3 + 4 e^-x - e^-2x) / x^2 (IEEE Std 952), by its power series below x = 0.5 (no cancellation).
double GaussMarkovAllanShape(double x);
// Allan variance of one extra-terms set at tau (s), (rad/s)^2.
double ExtraTermsAllanVariance(const ExtraNoiseTerms& terms, double tau_s);
// The Allan variance of the virtual gyro c'y: c' AC(m) c.
double TheoreticalVirtualAllanVariance(const ArrayNoiseModel& model, const Eigen::VectorXd& c, double m,
                                       const TheoryOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_MODELS_THEORY_H_
