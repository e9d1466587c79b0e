// A g-gyro array driven by two common drift factors plus individual drifts (MATH.md §3's example):
// Q = F F' + diag(d), R diagonal; T = 0.01 s, SI units (rad^2/s for R, rad^2/s^3 for Q). Shared by the
// calibration tests and the Monte-Carlo program (tests/bench/calib_montecarlo_main.cc).
#ifndef VGYRO_TESTS_FACTOR_ARRAY_H_
#define VGYRO_TESTS_FACTOR_ARRAY_H_

#include <cstdlib>

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {

struct TwoFactorArray {
  double sample_period_s = 0.01;
  Eigen::VectorXd r;  // white-noise PSD per gyro, rad^2/s
  Eigen::MatrixXd f;  // g x 2 factor loadings, rad/s^1.5
  Eigen::VectorXd d;  // individual random-walk PSD, rad^2/s^3

  explicit TwoFactorArray(int g) : r(g), f(g, 2), d(g) {
    NormalRng rng(77);
    for (int i = 0; i < g; ++i) {
      r(i) = (0.5 + rng.Uniform()) * 1e-5;
      f(i, 0) = (0.8 + 0.4 * rng.Uniform()) * 1e-5;
      f(i, 1) = rng.Normal() * 1e-5;
      d(i) = (0.2 + 0.3 * rng.Uniform()) * 1e-10;
    }
  }

  ArrayNoiseModel Model() const {
    Eigen::MatrixXd q = f * f.transpose();
    q.diagonal() += d;
    auto m = ArrayNoiseModel::Create(sample_period_s, Eigen::MatrixXd(r.asDiagonal()), q);
    if (!m.ok()) std::abort();
    return *m;
  }
};

}  // namespace vgyro

#endif  // VGYRO_TESTS_FACTOR_ARRAY_H_
