// vgyro/models/simulator.h: streaming, deterministic simulation of an array record.
//
// Per epoch k (MATH.md §1):  y_k = w(t_k) 1 + b_k + v_k + extra_k
//   v_k ~ N(0, R_d)  (full R_d = R/T, correlated white noise)
//   b_{k+1} = b_k + u_k,  u_k ~ N(0, Q_d)  (full Q_d = Q T, correlated random walk), b_0 = 0
// With RandomWalkSampling::kIntervalAverage (the default) the sample carries the average of the
// continuous random walk over its interval, so E[AC(tau)] = R/tau + Q tau/3 exactly; kPoint gives
// the plain discrete model above (adds Q T^2/(6 tau)), as the peer implementation uses. Interval
// averaging means y_k = b_k + u_k/2 + e_k + v_k with e_k ~ N(0, Q_d/12) independent of everything else
// (the Brownian bridge's mean over the interval), so consecutive samples' differences satisfy
// Cov(d) + 2 Cov(d_k, d_{k+1}) = Q_d in both modes.
// Extra per-gyro terms (quantization, bias instability, Gauss-Markov) come from the model's
// extra_terms() or SimulatorOptions::extra_terms.
// Deterministic for a given seed, whatever the chunk sizes used to pull the data. Correlation comes from
// PSD square roots (Cholesky, or an eigenvector factor for singular matrices) of the covariances.
// Cost: 2g normals and two g x g matrix products per epoch.
//
// Example:
//   auto sim = vgyro::ArraySimulator::Create(vgyro::ReferenceSixGyroModel(), {});
//   Eigen::MatrixXd chunk(6, 65536);
//   sim->Generate(chunk);            // next 65536 epochs, rad/s
#ifndef VGYRO_MODELS_SIMULATOR_H_
#define VGYRO_MODELS_SIMULATOR_H_

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/random_walk_sampling.h"

namespace vgyro {

// The true rate common to all gyros.
struct RateProfile {
  enum class Kind { kZero, kConstant, kSinusoid, kSteps };
  Kind kind = Kind::kZero;
  double value_rad_s = 0.0;        // kConstant: the rate; kSteps: the step size
  double amplitude_rad_s = 0.0;    // kSinusoid
  double frequency_hz = 0.0;       // kSinusoid
  double period_s = 0.0;           // kSteps: the rate alternates 0, +value every period_s
  double RateAt(double t_s) const;
  // "zero", "const:W", "sin:AMP:FREQ_HZ", "steps:SIZE:PERIOD_S" (rad/s, Hz, s).
  static StatusOr<RateProfile> Parse(const std::string& spec);
};

struct SimulatorOptions {
  std::uint64_t seed = 1;
  RateProfile profile;
  RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage;
  std::vector<ExtraNoiseTerms> extra_terms;  // empty: the model's own extra_terms()
  Status Validate() const;
};

// xoshiro256++ generator (seeded through SplitMix64) with an exact ziggurat normal sampler
// (256 layers; one 64-bit draw per normal on about 99 % of calls). Deterministic, no global state:
// the same seed gives the same sequence, and FillNormal(n) gives the same numbers as n calls of Normal().
class NormalRng {
 public:
  explicit NormalRng(std::uint64_t seed);
  std::uint64_t NextU64();
  double Uniform();            // [0, 1)
  double Normal();             // N(0, 1)
  void FillNormal(double* out, Eigen::Index n);

 private:
  double NormalSlow(std::uint64_t bits);  // the ziggurat's wedge, tail and retry paths
  std::array<std::uint64_t, 4> s_;
};

class ArraySimulator {
 public:
  static StatusOr<ArraySimulator> Create(const ArrayNoiseModel& model, const SimulatorOptions& options);

  int num_gyros() const { return g_; }
  double sample_period_s() const { return T_; }
  std::int64_t epochs_generated() const { return k_; }

  // Fills out (g x n) with the next n epochs, rad/s. If true_rate is given it receives w(t_k) (size n).
  void Generate(Eigen::Ref<Eigen::MatrixXd> out, Eigen::VectorXd* true_rate = nullptr);

 private:
  ArraySimulator(const ArrayNoiseModel& model, const SimulatorOptions& options);
  int g_ = 0;
  double T_ = 0.0;
  SimulatorOptions options_;
  Eigen::MatrixXd l_w_, l_q_;           // square roots (L L' = M) of the white covariance and of Q_d
  Eigen::VectorXd bias_;                // b_k
  std::vector<ExtraNoiseTerms> terms_;
  Eigen::VectorXd quant_prev_;          // previous angle-quantization noise per gyro
  Eigen::MatrixXd gm_state_;            // Gauss-Markov states: g x (1 + number of flicker poles)
  Eigen::VectorXd flicker_phi_, flicker_gain_;  // flicker approximated by a bank of Gauss-Markov poles
  std::int64_t k_ = 0;
  NormalRng rng_;
  Eigen::MatrixXd z_, u_;               // scratch: normals, random-walk increments
};

// Square root of a symmetric PSD matrix: L with L L' = M (Cholesky if positive definite, else
// an eigenvector factor with negative eigenvalues clipped to 0).
Eigen::MatrixXd PsdSquareRoot(const Eigen::MatrixXd& M);

}  // namespace vgyro

#endif  // VGYRO_MODELS_SIMULATOR_H_
