// The large reference array of issue 16: many gyros whose drift is dominated by two common factors
// with widely varying loadings, so that the optimal combination can cancel the factors.
#ifndef VGYRO_MODELS_LARGE_REFERENCE_ARRAY_H_
#define VGYRO_MODELS_LARGE_REFERENCE_ARRAY_H_

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"

namespace vgyro {

// A g-gyro array (designed for g = 28, T = 0.01 s, names g0..) with
//   Q = F F' + diag(D): the first factor's loadings 0-350 deg/h/sqrt(h) (uniform, one sign), the second
//     signed, N(0, 100^2) deg/h/sqrt(h); the specific random walks 50-100 deg/h/sqrt(h);
//   R: ARW 0.7-1.7 deg/sqrt(h), 80 % of each gyro's white-noise variance its own and 20 % one term common
//     to the board (R = 0.8 diag(w) + b b', b_i = sqrt(0.2 w_i)).
// The loadings vary across the array (unlike ReferenceFactorArrayModel's first factor, which is nearly
// parallel to 1), so the minimum-drift weights cancel most of the factors: at g = 28 the drift of those
// weights is 1/40 of the plain average's (docs/calibration.md, "the designed 28-gyro array"). Fixed draws,
// the same for every g up to the gyros added. F (rad/s^1.5) and D (rad^2/s^3) are returned when asked for.
ArrayNoiseModel ReferenceLargeArrayModel(int num_gyros, Eigen::MatrixXd* loadings_rad_per_s1_5 = nullptr,
                                         Eigen::VectorXd* specific_rad2_per_s3 = nullptr);

}  // namespace vgyro

#endif  // VGYRO_MODELS_LARGE_REFERENCE_ARRAY_H_
