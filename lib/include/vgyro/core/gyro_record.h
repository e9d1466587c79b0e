// vgyro/core/gyro_record.h: an array record, g gyros x N epochs.
//
// samples is column-major g x N, so one epoch is one contiguous column. Values are in SI units:
// rad/s for rate input, rad for angle input (angle = integrated rate, e.g. delta-angle outputs or
// "phase" data; the rate is the first difference divided by the sample period).
//
// Example:
//   vgyro::GyroRecord rec;
//   rec.sample_period_s = 0.01;
//   rec.gyro_names = {"g0", "g1"};
//   rec.samples = Eigen::MatrixXd::Zero(2, 1000);
//   VGYRO_RETURN_IF_ERROR(rec.Validate());
#ifndef VGYRO_CORE_GYRO_RECORD_H_
#define VGYRO_CORE_GYRO_RECORD_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"

namespace vgyro {

enum class InputKind { kRate, kAngle };

StatusOr<InputKind> ParseInputKind(const std::string& text);  // "rate" | "angle"
const char* InputKindName(InputKind kind);

struct GyroRecord {
  Eigen::MatrixXd samples;               // g x N; rad/s (rate) or rad (angle)
  double sample_period_s = 0.0;          // T
  std::vector<std::string> gyro_names;   // size g
  InputKind kind = InputKind::kRate;
  Eigen::VectorXd time_s;                // optional epoch times, size N or empty

  int num_gyros() const { return static_cast<int>(samples.rows()); }
  Eigen::Index num_epochs() const { return samples.cols(); }

  // Checks sizes, period > 0 and finite samples; the message names the first bad epoch and gyro.
  Status Validate() const;
  // For angle input: the N-1 rate samples (first differences / T); for rate input: a copy.
  GyroRecord AsRate() const;
};

}  // namespace vgyro

#endif  // VGYRO_CORE_GYRO_RECORD_H_
