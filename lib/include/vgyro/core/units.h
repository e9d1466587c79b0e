// vgyro/core/units.h: unit conversions for gyro rates and noise parameters.
//
// Internal units are SI: rates in rad/s, time in s.
//   R (angle random walk, ARW) is a two-sided white-noise PSD in rad^2/s = (rad/s)^2/Hz.
//   Q (rate random walk, RRW) is a PSD in rad^2/s^3 = (rad/s^2)^2/Hz.
// Datasheet units (MATH.md §1):
//   ARW N [deg/sqrt(h)]       = sqrt(R) * (180/pi) * 60
//   RRW K [deg/h/sqrt(h)]     = sqrt(Q) * (180/pi) * 3600^1.5
// Per-sample ("discrete") parameters at sample period T:
//   R_d = R / T  (variance of one white-noise sample, (rad/s)^2)
//   Q_d = Q * T  (variance of one random-walk increment, (rad/s)^2)
// Kalibr / OpenVINS: gyroscope_noise_density = sqrt(R) [rad/s/sqrt(Hz)],
//                    gyroscope_random_walk   = sqrt(Q) [rad/s^2/sqrt(Hz)].
//
// Example:
//   double r = vgyro::ArwDegPerSqrtHToPsd(0.15);   // 0.15 deg/sqrt(h) -> rad^2/s
#ifndef VGYRO_CORE_UNITS_H_
#define VGYRO_CORE_UNITS_H_

#include <cmath>
#include <string>

#include "vgyro/core/status.h"

namespace vgyro {

inline constexpr double kPi = 3.14159265358979323846;
inline constexpr double kRadToDeg = 180.0 / kPi;
inline constexpr double kDegToRad = kPi / 180.0;
inline constexpr double kSecondsPerHour = 3600.0;

enum class RateUnit { kRadPerS, kDegPerS, kDegPerH };

// Parses "rad/s", "deg/s", "deg/h" (also "dps", "dph").
StatusOr<RateUnit> ParseRateUnit(const std::string& text);
const char* RateUnitName(RateUnit unit);
// Multiply a rate in `unit` by this to get rad/s.
double RateUnitToRadPerS(RateUnit unit);

inline double DegPerSToRadPerS(double v) { return v * kDegToRad; }
inline double RadPerSToDegPerS(double v) { return v * kRadToDeg; }
inline double DegPerHToRadPerS(double v) { return v * kDegToRad / kSecondsPerHour; }
inline double RadPerSToDegPerH(double v) { return v * kRadToDeg * kSecondsPerHour; }

// ARW: deg/sqrt(h) <-> PSD rad^2/s.
inline double ArwDegPerSqrtHToPsd(double arw_deg_per_sqrt_h) {
  const double s = arw_deg_per_sqrt_h / (kRadToDeg * 60.0);
  return s * s;
}
inline double PsdToArwDegPerSqrtH(double r_rad2_per_s) { return std::sqrt(r_rad2_per_s) * kRadToDeg * 60.0; }

// The factors f of ARW = f sqrt(R) and RRW = f sqrt(Q) (for vgyro::SqrtStderr, vgyro/core/delta_method.h).
inline double ArwPerSqrtPsdFactor() { return kRadToDeg * 60.0; }
inline double RrwPerSqrtPsdFactor() { return kRadToDeg * std::pow(kSecondsPerHour, 1.5); }

// RRW: deg/h/sqrt(h) <-> PSD rad^2/s^3.
inline double RrwDegPerHPerSqrtHToPsd(double rrw_deg_per_h_per_sqrt_h) {
  const double s = rrw_deg_per_h_per_sqrt_h / (kRadToDeg * std::pow(kSecondsPerHour, 1.5));
  return s * s;
}
inline double PsdToRrwDegPerHPerSqrtH(double q_rad2_per_s3) {
  return std::sqrt(q_rad2_per_s3) * kRadToDeg * std::pow(kSecondsPerHour, 1.5);
}

// Continuous PSD <-> per-sample variance.
inline double ArwPsdToPerSample(double r_rad2_per_s, double sample_period_s) { return r_rad2_per_s / sample_period_s; }
inline double ArwPerSampleToPsd(double r_d_rad2_per_s2, double sample_period_s) { return r_d_rad2_per_s2 * sample_period_s; }
inline double RrwPsdToPerSample(double q_rad2_per_s3, double sample_period_s) { return q_rad2_per_s3 * sample_period_s; }
inline double RrwPerSampleToPsd(double q_d_rad2_per_s2, double sample_period_s) { return q_d_rad2_per_s2 / sample_period_s; }

}  // namespace vgyro

#endif  // VGYRO_CORE_UNITS_H_
