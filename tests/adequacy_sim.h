// Shared by tests/calib/adequacy_test.cc and tests/bench/adequacy_montecarlo_main.cc: records simulated
// from a white + random-walk array, optionally with one term outside that family on gyro 0 (a first-order
// Gauss-Markov process, a flicker floor, or a tone), sized by the relative change it makes to gyro 0's
// Allan variance at its most affected octave scale, then calibrated.
#ifndef VGYRO_TESTS_ADEQUACY_SIM_H_
#define VGYRO_TESTS_ADEQUACY_SIM_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/calib/adequacy.h"
#include "vgyro/allan/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro::testing {

enum class OutsideTerm { kNone, kGaussMarkov, kBiasInstability, kTone };

inline const char* OutsideTermName(OutsideTerm t) {
  switch (t) {
    case OutsideTerm::kNone: return "none";
    case OutsideTerm::kGaussMarkov: return "gauss-markov";
    case OutsideTerm::kBiasInstability: return "bias-instability";
    case OutsideTerm::kTone: return "tone";
  }
  return "?";
}

// g gyros at 100 Hz: ARW about 0.3 deg/sqrt(h) (gyro-dependent), tau0 = sqrt(3R/Q) = 30 s, drift
// correlation 0.5 between neighbours, white noise independent.
inline ArrayNoiseModel AdequacyTestModel(int g) {
  const double T = 0.01;
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(g, g), Q(g, g);
  Eigen::VectorXd r(g), q(g);
  for (int i = 0; i < g; ++i) {
    const double arw_rad_sqrt_s = (0.3 + 0.05 * i) * M_PI / 180.0 / 60.0;
    r(i) = arw_rad_sqrt_s * arw_rad_sqrt_s;
    q(i) = 3.0 * r(i) / (30.0 * 30.0);
    R(i, i) = r(i);
  }
  for (int i = 0; i < g; ++i) {
    for (int j = 0; j < g; ++j) Q(i, j) = std::pow(0.5, std::abs(i - j)) * std::sqrt(q(i) * q(j));
  }
  auto m = ArrayNoiseModel::Create(T, R, Q);
  return *m;
}

// Allan variance of the outside term with unit size parameter at tau (SI). Gauss-Markov: sigma = 1 rad/s,
// correlation time tc_s; bias instability: B = 1 rad/s; tone: amplitude 1 rad/s at freq_hz
// (AV = A^2 sin^4(pi f tau) / (pi f tau)^2).
inline double UnitTermAllanVariance(OutsideTerm t, double tau_s, double tc_s, double freq_hz) {
  ExtraNoiseTerms e;
  switch (t) {
    case OutsideTerm::kNone: return 0.0;
    case OutsideTerm::kGaussMarkov:
      e.gauss_markov_sigma_rad_s = 1.0;
      e.gauss_markov_tau_s = tc_s;
      return ExtraTermsAllanVariance(e, tau_s);
    case OutsideTerm::kBiasInstability:
      e.bias_instability_rad_s = 1.0;
      return ExtraTermsAllanVariance(e, tau_s);
    case OutsideTerm::kTone: {
      const double x = M_PI * freq_hz * tau_s, s = std::sin(x);
      return s * s * s * s / (x * x);
    }
  }
  return 0.0;
}

struct OutsideTermSpec {
  OutsideTerm kind = OutsideTerm::kNone;
  double relative_change = 0.0;  // max over the octave scales of AV_term / AV_model (gyro 0)
  double tc_s = 1.0;             // Gauss-Markov correlation time
  double freq_hz = 1.0;          // tone frequency
};

// The size parameter (sigma, B or amplitude, rad/s) that makes max_k AV_term(tau_k)/AV_model,0(tau_k) equal
// to spec.relative_change over the octave scales of an overlapping set of n samples.
inline double OutsideTermSize(const ArrayNoiseModel& model, std::int64_t n, const OutsideTermSpec& spec) {
  if (spec.kind == OutsideTerm::kNone || spec.relative_change <= 0.0) return 0.0;
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  double worst = 0.0;
  for (std::int64_t mk : *m) {
    const double tau = static_cast<double>(mk) * model.sample_period_s();
    const double av = model.R_rad2_per_s()(0, 0) / tau + model.Q_rad2_per_s3()(0, 0) * tau / 3.0;
    worst = std::max(worst, UnitTermAllanVariance(spec.kind, tau, spec.tc_s, spec.freq_hz) / av);
  }
  return std::sqrt(spec.relative_change / worst);
}

inline GyroRecord SimulateWithOutsideTerm(const ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed,
                                          const OutsideTermSpec& spec) {
  const double size = OutsideTermSize(model, n, spec);
  SimulatorOptions so;
  so.seed = seed;
  if (spec.kind == OutsideTerm::kGaussMarkov || spec.kind == OutsideTerm::kBiasInstability) {
    so.extra_terms.assign(static_cast<size_t>(model.num_gyros()), ExtraNoiseTerms{});
    if (spec.kind == OutsideTerm::kGaussMarkov) {
      so.extra_terms[0].gauss_markov_sigma_rad_s = size;
      so.extra_terms[0].gauss_markov_tau_s = spec.tc_s;
    } else {
      so.extra_terms[0].bias_instability_rad_s = size;
    }
  }
  auto sim = ArraySimulator::Create(model, so);
  GyroRecord rec;
  rec.samples.resize(model.num_gyros(), n);
  rec.sample_period_s = model.sample_period_s();
  rec.gyro_names = model.gyro_names();
  sim->Generate(rec.samples);
  if (spec.kind == OutsideTerm::kTone) {
    // A random phase per seed (from the seed itself), so the tone's AV is not a fixed draw.
    const double phase = 2.0 * M_PI * std::fmod(0.6180339887 * static_cast<double>(seed), 1.0);
    for (std::int64_t k = 0; k < n; ++k) {
      rec.samples(0, k) += size * std::sin(2.0 * M_PI * spec.freq_hz * static_cast<double>(k) * rec.sample_period_s + phase);
    }
  }
  return rec;
}

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_ADEQUACY_SIM_H_
