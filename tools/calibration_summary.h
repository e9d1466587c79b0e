// tools/calibration_summary.h: the text summary of a calibration that `vgyro calibrate` prints and the
// Python module's CalibrationResult.report() returns (a presentation of vgyro::CalibrationResult, so it
// lives in the tools layer, not in calib/).
//
// Lines: the fit summary; the adequacy verdict ("WARNING: " before it when the model does not fit);
// per gyro ARW [deg/sqrt(h)] and RRW [deg/h/sqrt(h)] with standard errors (or the 2 sigma upper bound
// when RRW is not identified); the OLC drift and weights; the predicted efficiency; the notes.
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::CalibrationResult cal, vgyro::CalibrateRecord(record, opt));
//   std::cout << vgyro::tools::FormatCalibrationSummary(cal);
#ifndef VGYRO_TOOLS_CALIBRATION_SUMMARY_H_
#define VGYRO_TOOLS_CALIBRATION_SUMMARY_H_

#include <string>

#include "vgyro/calib/calibrate.h"

namespace vgyro::tools {

// A few lines for the user: per gyro ARW and RRW with standard errors, the OLC drift, the fit summary, notes.
std::string FormatCalibrationSummary(const CalibrationResult& result);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CALIBRATION_SUMMARY_H_
