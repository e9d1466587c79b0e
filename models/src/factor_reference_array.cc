// The factor-structured reference arrays: ReferenceFactorArrayModel (array_noise_model.h) and
// ReferenceLargeArrayModel (large_reference_array.h).
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/large_reference_array.h"
#include "vgyro/models/simulator.h"

namespace vgyro {

ArrayNoiseModel ReferenceFactorArrayModel(int num_gyros, Eigen::MatrixXd* loadings_rad_per_s1_5,
                                          Eigen::VectorXd* specific_rad2_per_s3) {
  VGYRO_DCHECK(num_gyros >= 1);
  const int g = num_gyros;
  Eigen::VectorXd r(g), d(g);
  Eigen::MatrixXd f(g, 2);
  NormalRng rng(77);
  for (int i = 0; i < g; ++i) {
    r(i) = (0.5 + rng.Uniform()) * 1e-5;
    f(i, 0) = (0.8 + 0.4 * rng.Uniform()) * 1e-5;
    f(i, 1) = rng.Normal() * 1e-5;
    d(i) = (0.2 + 0.3 * rng.Uniform()) * 1e-10;
  }
  Eigen::MatrixXd q = f * f.transpose();
  q.diagonal() += d;
  auto m = ArrayNoiseModel::Create(0.01, Eigen::MatrixXd(r.asDiagonal()), q);
  VGYRO_DCHECK(m.ok());
  if (loadings_rad_per_s1_5 != nullptr) *loadings_rad_per_s1_5 = f;
  if (specific_rad2_per_s3 != nullptr) *specific_rad2_per_s3 = d;
  return *m;
}

ArrayNoiseModel ReferenceLargeArrayModel(int num_gyros, Eigen::MatrixXd* loadings_rad_per_s1_5,
                                         Eigen::VectorXd* specific_rad2_per_s3) {
  VGYRO_DCHECK(num_gyros >= 1);
  const int g = num_gyros;
  const double deg = 3.14159265358979323846 / 180.0;
  const double arw_unit = deg / 60.0;                          // 1 deg/sqrt(h) in rad/sqrt(s)
  const double rrw_unit = deg / (3600.0 * 60.0);               // 1 deg/h/sqrt(h) in rad/s^1.5
  Eigen::VectorXd arw(g), d(g);
  Eigen::MatrixXd f(g, 2);
  NormalRng rng(2026);
  for (int i = 0; i < g; ++i) {
    arw(i) = (0.7 + rng.Uniform()) * arw_unit;
    f(i, 0) = 640.0 * rng.Uniform() * rrw_unit;
    f(i, 1) = 190.0 * rng.Normal() * rrw_unit;
    const double specific = (80.0 + 80.0 * rng.Uniform()) * rrw_unit;
    d(i) = specific * specific;
  }
  // White noise: 80 % of each gyro's variance its own, 20 % one term common to the board.
  const Eigen::VectorXd white = arw.array().square().matrix();
  Eigen::MatrixXd r = Eigen::MatrixXd(0.8 * white.asDiagonal());
  const Eigen::VectorXd common = (0.2 * white).cwiseSqrt();
  r += common * common.transpose();
  Eigen::MatrixXd q = f * f.transpose();
  q.diagonal() += d;
  auto m = ArrayNoiseModel::Create(0.01, r, q);
  VGYRO_DCHECK(m.ok());
  if (loadings_rad_per_s1_5 != nullptr) *loadings_rad_per_s1_5 = f;
  if (specific_rad2_per_s3 != nullptr) *specific_rad2_per_s3 = d;
  return *m;
}

}  // namespace vgyro
