#include "vgyro/core/gyro_record.h"

#include <cmath>

namespace vgyro {

StatusOr<InputKind> ParseInputKind(const std::string& text) {
  if (text == "rate") return InputKind::kRate;
  if (text == "angle") return InputKind::kAngle;
  return InvalidArgumentError("unknown input kind '" + text + "' (expected rate or angle)");
}

const char* InputKindName(InputKind kind) { return kind == InputKind::kRate ? "rate" : "angle"; }

Status GyroRecord::Validate() const {
  if (!(sample_period_s > 0.0) || !std::isfinite(sample_period_s)) {
    return InvalidArgumentError("sample period must be finite and > 0, got " + std::to_string(sample_period_s) + " s");
  }
  if (samples.rows() == 0) return InvalidArgumentError("record has no gyros");
  if (static_cast<Eigen::Index>(gyro_names.size()) != samples.rows()) {
    return InvalidArgumentError("record has " + std::to_string(samples.rows()) + " gyro rows but " +
                                std::to_string(gyro_names.size()) + " names");
  }
  if (time_s.size() != 0 && time_s.size() != samples.cols()) {
    return InvalidArgumentError("record has " + std::to_string(samples.cols()) + " epochs but " +
                                std::to_string(time_s.size()) + " time stamps");
  }
  if (!samples.allFinite()) {
    for (Eigen::Index k = 0; k < samples.cols(); ++k) {
      for (Eigen::Index i = 0; i < samples.rows(); ++i) {
        if (!std::isfinite(samples(i, k))) {
          return InvalidArgumentError("non-finite sample at epoch " + std::to_string(k) + ", gyro '" +
                                      gyro_names[static_cast<size_t>(i)] + "'");
        }
      }
    }
  }
  return OkStatus();
}

GyroRecord GyroRecord::AsRate() const {
  if (kind == InputKind::kRate) return *this;
  GyroRecord out;
  out.sample_period_s = sample_period_s;
  out.gyro_names = gyro_names;
  out.kind = InputKind::kRate;
  const Eigen::Index n = samples.cols();
  if (n >= 2) {
    out.samples = (samples.rightCols(n - 1) - samples.leftCols(n - 1)) / sample_period_s;
    if (time_s.size() == n) out.time_s = time_s.tail(n - 1);
  } else {
    out.samples.resize(samples.rows(), 0);
  }
  return out;
}

}  // namespace vgyro
