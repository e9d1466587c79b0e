#include "kalibr_export.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include "text_table.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {
namespace {

std::string Num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%.9e", v);
  return buf;
}

}  // namespace

StatusOr<std::string> KalibrYaml(const KalibrGyro& g) {
  if (!(g.sample_period_s > 0) || !std::isfinite(g.sample_period_s)) {
    return InvalidArgumentError("Kalibr export: sample period must be positive and finite");
  }
  if (!(g.r_rad2_per_s >= 0) || !std::isfinite(g.r_rad2_per_s) || !(g.q_rad2_per_s3 >= 0) ||
      !std::isfinite(g.q_rad2_per_s3)) {
    return InvalidArgumentError("Kalibr export: the virtual gyro's predicted R and Q must be finite and >= 0 (fuser '" +
                                g.fuser + "')");
  }
  const double T = g.sample_period_s;
  const double noise_density = std::sqrt(g.r_rad2_per_s);
  const double random_walk = std::sqrt(g.q_rad2_per_s3);
  std::ostringstream os;
  os << "# Kalibr / OpenVINS IMU noise model of the vgyro virtual gyro (fuser: " << g.fuser << ")\n";
  if (!g.source.empty()) os << "# from: " << g.source << "\n";
  if (!g.model_override.empty()) {
    os << "# WARNING: model_override = " << g.model_override
       << " (--allow-misfit): the model's fit does not support these numbers\n";
  }
  os << "# Continuous-time densities (Kalibr convention), from the fuser's predicted PSDs R_v, Q_v:\n"
     << "#   gyroscope_noise_density = sqrt(R_v) [rad/s/sqrt(Hz)]   R_v = " << Num(g.r_rad2_per_s) << " rad^2/s\n"
     << "#   gyroscope_random_walk   = sqrt(Q_v) [rad/s^2/sqrt(Hz)] Q_v = " << Num(g.q_rad2_per_s3) << " rad^2/s^3\n"
     << "# Datasheet units: ARW " << PsdToArwDegPerSqrtH(g.r_rad2_per_s) << " deg/sqrt(h), RRW "
     << PsdToRrwDegPerHPerSqrtH(g.q_rad2_per_s3) << " deg/h/sqrt(h).\n"
     << "# The accelerometer is not modelled by vgyro: add accelerometer_noise_density [m/s^2/sqrt(Hz)] and\n"
     << "# accelerometer_random_walk [m/s^3/sqrt(Hz)] from the accelerometer's own calibration before use.\n"
     << "rostopic: " << g.rostopic << "\n"
     << "update_rate: " << Num(1.0 / T) << "  # [Hz]\n"
     << "gyroscope_noise_density: " << Num(noise_density) << "  # [rad/s/sqrt(Hz)]\n"
     << "gyroscope_random_walk: " << Num(random_walk) << "  # [rad/s^2/sqrt(Hz)]\n"
     << "# Per-sample (discrete) values at update_rate, extra keys (Kalibr ignores them):\n"
     << "gyroscope_sigma_d: " << Num(std::sqrt(g.r_rad2_per_s / T))
     << "  # [rad/s] = sqrt(R_v / T), std of the white noise of one sample\n"
     << "gyroscope_sigma_bd: " << Num(std::sqrt(g.q_rad2_per_s3 * T))
     << "  # [rad/s] = sqrt(Q_v * T), std of one bias random-walk step\n";
  return os.str();
}

StatusOr<KalibrGyro> KalibrForFuser(const ArrayNoiseModel& model, const FuserOptions& options,
                                    const std::string& source) {
  VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<Fuser> fuser, MakeFuser(options, model));
  KalibrGyro k;
  k.fuser = fuser->Describe();
  k.r_rad2_per_s = fuser->Predicted().arw_psd_rad2_per_s;
  k.q_rad2_per_s3 = fuser->Predicted().rrw_psd_rad2_per_s3;
  k.sample_period_s = model.sample_period_s();
  k.source = source;
  return k;
}

Status WriteKalibrYaml(const KalibrGyro& gyro, const std::string& path) {
  VGYRO_ASSIGN_OR_RETURN(const std::string text, KalibrYaml(gyro));
  return WriteTextFile(path, text);
}

}  // namespace vgyro::tools
