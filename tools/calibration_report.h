// tools/calibration_report.h: the outputs of `vgyro calibrate --report DIR [--kalibr IMU.yaml]`, for the
// calibrate subcommand to call after a successful fit.
//
//   DIR/allan.svg, DIR/allan.png  every gyro's measured ADEV with 68 % bounds under the fitted model, the
//                                 fitted curves, and the average and OLC virtual gyros (c' AC c of the set)
//   DIR/report.md                 fit summary, per-gyro ARW/RRW with standard errors, correlation matrices,
//                                 predicted virtual gyros with their weights
//
// Example (in cmd_calibrate.cc):
//   if (!report_dir.empty()) VGYRO_RETURN_IF_ERROR(WriteCalibrationReport(cal, report_dir, input_path));
//   if (!kalibr.empty()) VGYRO_RETURN_IF_ERROR(WriteCalibrationKalibr(cal.model, "olc", kalibr, model_path));
#ifndef VGYRO_TOOLS_CALIBRATION_REPORT_H_
#define VGYRO_TOOLS_CALIBRATION_REPORT_H_

#include <string>

#include "vgyro/calib/calibrate.h"
#include "vgyro/core/status.h"

namespace vgyro::tools {

Status WriteCalibrationReport(const CalibrationResult& cal, const std::string& dir, const std::string& source);

// Kalibr imu.yaml ("-" = stdout) of the virtual gyro `fuser` ("olc", "kalman", ...) designed on the model.
// Refuses (kOutOfRange, exit 4) a misfit or unidentified model unless allow_misfit (model_guard.h).
Status WriteCalibrationKalibr(const ArrayNoiseModel& model, const std::string& fuser, const std::string& path,
                              const std::string& source, bool allow_misfit = false);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CALIBRATION_REPORT_H_
