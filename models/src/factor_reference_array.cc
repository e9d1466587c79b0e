// The two-factor reference array of array_noise_model.h (ReferenceFactorArrayModel).
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"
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

}  // namespace vgyro
