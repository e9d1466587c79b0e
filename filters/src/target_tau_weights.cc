#include "vgyro/filters/target_tau_weights.h"

#include <cmath>
#include <string>
#include <utility>

#include "vgyro/models/theory.h"

namespace vgyro {

StatusOr<Eigen::MatrixXd> TargetTauAllanCovariance(const ArrayNoiseModel& model, double tau_s) {
  const double T = model.sample_period_s();
  if (!std::isfinite(tau_s) || !(tau_s >= T * (1.0 - 1e-12))) {
    return InvalidArgumentError("target tau must be finite and at least the sample period (" + std::to_string(T) +
                                " s), got " + std::to_string(tau_s) + " s");
  }
  return TheoreticalAllanCovariance(model, tau_s / T);
}

StatusOr<MinimumDrift> TargetTauWeights(const ArrayNoiseModel& model, double tau_s) {
  VGYRO_ASSIGN_OR_RETURN(Eigen::MatrixXd A, TargetTauAllanCovariance(model, tau_s));
  MinimumDriftOptions options;
  options.what = "A(tau)";
  return MinimumDriftWeights(A, options);
}

}  // namespace vgyro
