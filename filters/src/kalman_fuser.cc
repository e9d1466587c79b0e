#include "vgyro/filters/kalman_fuser.h"

namespace vgyro {

double DefaultKalmanQw(const ArrayNoiseModel& model) {
  const double T = model.sample_period_s();
  return kDefaultKalmanQwFactor * model.R_rad2_per_s().diagonal().minCoeff() / (T * T);
}

StatusOr<KalmanSteadyState> SolveKalmanSteadyState(const ArrayNoiseModel&, double, const std::vector<int>&) {
  return InternalError("kalman steady state: not implemented yet");
}

StatusOr<std::unique_ptr<KalmanFuser>> KalmanFuser::Create(const FuserOptions&, const ArrayNoiseModel&) {
  return InternalError("kalman fuser: not implemented yet");
}

Eigen::MatrixXd KalmanFuser::LastGain() const { return Eigen::MatrixXd(); }
std::string KalmanFuser::Describe() const { return name_; }
FuseResult KalmanFuser::DoUpdate(double, const double*, std::uint64_t) { return FuseResult(); }
void KalmanFuser::DoReset() {}
StatusOr<PredictedNoise> KalmanFuser::DoPredictedForSubset(std::uint64_t) {
  return InternalError("kalman fuser: not implemented yet");
}

}  // namespace vgyro
