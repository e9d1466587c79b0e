// A g-gyro array driven by two common drift factors plus individual drifts: the library's
// ReferenceFactorArrayModel (Q = F F' + diag(d), R diagonal; T = 0.01 s, SI units: rad^2/s for R, rad^2/s^3
// for Q) with its parts at hand. Shared by the calibration tests and the Monte-Carlo program
// (tests/bench/calib_montecarlo_main.cc).
#ifndef VGYRO_TESTS_FACTOR_ARRAY_H_
#define VGYRO_TESTS_FACTOR_ARRAY_H_

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {

struct TwoFactorArray {
  double sample_period_s = 0.01;
  Eigen::VectorXd r;  // white-noise PSD per gyro, rad^2/s
  Eigen::MatrixXd f;  // g x 2 factor loadings, rad/s^1.5
  Eigen::VectorXd d;  // individual random-walk PSD, rad^2/s^3

  explicit TwoFactorArray(int g) : model_(ReferenceFactorArrayModel(g, &f, &d)) {
    r = model_.R_rad2_per_s().diagonal();
  }

  ArrayNoiseModel Model() const { return model_; }

 private:
  ArrayNoiseModel model_;
};

}  // namespace vgyro

#endif  // VGYRO_TESTS_FACTOR_ARRAY_H_
