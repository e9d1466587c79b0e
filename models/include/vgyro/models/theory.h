// vgyro/models/theory.h: theoretical Allan variance and covariance of an array model (MATH.md §2).
//
//   E[AC_ij(tau)] = R_ij / tau + Q_ij tau / 3            (rad/s)^2, tau = m T
// (exact for interval-averaged samples; a point-sampled random walk adds Q_ij T^2 / (6 tau)).
// Extra per-gyro terms add to the diagonal: quantization 3 q^2 / tau^2; bias instability
// (flicker) 2 ln2 B^2 / pi (the 0.664 B floor) times BiasInstabilityAllanShape(tau / T), which rolls off
// below about 16 samples; first-order Gauss-Markov (sigma, Tc) by its exact formula.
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
// The Allan variance at cluster size m of a sampled first-order Gauss-Markov process (AR(1) with
// phi = e^(-1/Tc), Tc in samples) of unit variance; it tends to GaussMarkovAllanShape(m / Tc) for Tc >> 1.
double SampledGaussMarkovAllanShape(double m, double tc_samples);
// Bias instability (flicker noise) of a sampled record, as the superposition of first-order relaxations
// (Gauss-Markov processes) with time constants Tc_j = 4^j T, j = 0, 1, 2, ... and equal variances
// (McWhorter's model of 1/f noise; log-uniform time constants give a 1/f spectrum between them).
// Relaxations faster than one sample period average into white noise, so the bank starts at T; each
// relaxation's Allan variance is that of its samples (SampledGaussMarkovAllanShape).
// The per-relaxation variance makes the Allan variance 2 ln2 B^2 / pi at m = 4^6 samples; the shape
// is AV(m) / (2 ln2 B^2 / pi) at cluster size m (samples): 0.935 at m = 1, 0.903 at 2, 0.928 at 4,
// 0.957 at 8, 0.976 at 16, 0.994 at 64, and 1 within 1.5e-3 (a log-periodic ripple) beyond 256. The simulator draws its
// flicker from the first kFlickerRelaxations of this bank (simulator.h), so below m = 4^8 the
// shape is also its exact Allan variance.
inline constexpr int kFlickerRelaxations = 12;
double BiasInstabilityAllanShape(double m);
// Variance of each relaxation of the bank per unit floor (2 ln2 B^2 / pi = 1).
double FlickerRelaxationVariance();
// The autocovariance at lag l >= 0 of the first differences y_k - y_{k-1} of the same flicker per unit
// floor: sum_j v (2 (1 - phi_j)) at l = 0 and -v phi_j^(l-1) (1 - phi_j)^2 at l >= 1, phi_j = e^(-4^-j).
// Its lag-0 value is 2 BiasInstabilityAllanShape(1) (AV(1) = gamma_d(0) / 2).
double BiasInstabilityDifferenceAutocovariance(int lag);
// The autocovariance at lag l of the first differences y_k - y_{k-1} that one extra-terms set adds to a
// record sampled at period T (s), (rad/s)^2: bias instability floor * BiasInstabilityDifferenceAutocovariance;
// Gauss-Markov (AR(1) samples, phi = e^(-T/Tc)) 2 s^2 (1 - phi) at l = 0, -s^2 phi^(l-1) (1 - phi)^2 beyond;
// quantization (differenced white angle noise of variance q^2: AV = 3 q^2 / tau^2) (6, -4, 1) q^2 / T^2 at
// l = 0, 1, 2 and 0 beyond. A rate ramp is deterministic and adds nothing (the differences' mean is removed).
double TermsDifferenceAutocovariance(const ExtraNoiseTerms& terms, int lag, double sample_period_s);
// Allan variance of one extra-terms set at tau (s), (rad/s)^2, in the continuous-time limit (T -> 0:
// the bias instability at its floor at every tau).
double ExtraTermsAllanVariance(const ExtraNoiseTerms& terms, double tau_s);
// The same for a record sampled at period T (s): the bias instability with BiasInstabilityAllanShape.
double ExtraTermsAllanVariance(const ExtraNoiseTerms& terms, double tau_s, double sample_period_s);
// The Allan variance of the virtual gyro c'y: c' AC(m) c.
double TheoreticalVirtualAllanVariance(const ArrayNoiseModel& model, const Eigen::VectorXd& c, double m,
                                       const TheoryOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_MODELS_THEORY_H_
