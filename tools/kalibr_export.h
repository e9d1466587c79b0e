// tools/kalibr_export.h: a Kalibr / OpenVINS imu.yaml for the virtual gyro.
//
// Kalibr's IMU noise model uses continuous-time densities (MATH.md §1):
//   gyroscope_noise_density = sqrt(R_v)  [rad/s/sqrt(Hz)]    white rate noise (angle random walk)
//   gyroscope_random_walk   = sqrt(Q_v)  [rad/s^2/sqrt(Hz)]  bias random walk (rate random walk)
// with R_v = c'Rc and Q_v = c'Qc (or the Kalman filter's equivalents) the fuser's predicted PSDs.
// Extra keys (ignored by Kalibr) give the per-sample values at update_rate = 1/T:
//   gyroscope_sigma_d  = sqrt(R_v / T)  [rad/s]  std of the white noise of one sample
//   gyroscope_sigma_bd = sqrt(Q_v T)    [rad/s]  std of one bias random-walk step
// vgyro models gyros only: the accelerometer keys Kalibr also needs are left for the user to add
// (the file says so); no accelerometer numbers are invented.
//
// Example:
//   KalibrGyro k{"olc", R_v, Q_v, 0.01, "/imu0", "model.json"};
//   VGYRO_RETURN_IF_ERROR(WriteKalibrYaml(k, "imu.yaml"));
#ifndef VGYRO_TOOLS_KALIBR_EXPORT_H_
#define VGYRO_TOOLS_KALIBR_EXPORT_H_

#include <string>

#include "vgyro/core/status.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

struct KalibrGyro {
  std::string fuser;               // which virtual gyro ("olc", "kalman", ...)
  double r_rad2_per_s = 0.0;       // R_v, ARW PSD
  double q_rad2_per_s3 = 0.0;      // Q_v, RRW PSD
  double sample_period_s = 0.0;    // T of the fused output
  std::string rostopic = "/imu0";
  std::string source;              // where the numbers come from (model file), for the header comment
  std::string model_override;      // "" or the findings the model was used despite (model_guard.h)
};

// The virtual gyro of `options.kind` built on `model` (MakeFuser): its Predicted() noise and the model's T.
// Errors of MakeFuser (e.g. kFailedPrecondition for OLC on an indefinite Q) are returned.
StatusOr<KalibrGyro> KalibrForFuser(const ArrayNoiseModel& model, const FuserOptions& options,
                                    const std::string& source);

// The YAML text. kInvalidArgument for a non-positive period or negative / non-finite PSDs.
StatusOr<std::string> KalibrYaml(const KalibrGyro& gyro);
// Writes it to `path` ("-" = standard output).
Status WriteKalibrYaml(const KalibrGyro& gyro, const std::string& path);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_KALIBR_EXPORT_H_
