// tools/calibration_summary.h: the text summary of a calibration that `vgyro calibrate` prints and the
// Python module's CalibrationResult.report() returns (a presentation of vgyro::CalibrationResult, so it
// lives in the tools layer, not in calib/).
//
// Lines: the fit summary; the adequacy verdict ("WARNING: " before it when the model does not fit); a
// WARNING when the scale screen found biased scales but kept them all (ScreenKeptBiasedScalesWarning);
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

// "" unless the scale screen found scales biased but kept them all (too few unbiased ones would remain:
// CalibrationResult::screen_kept_biased_scales > 0); then the warning, without a prefix.
std::string ScreenKeptBiasedScalesWarning(const CalibrationResult& r);
// "" unless a whittle fit's standard errors were inflated for a chi2 far above its dof
// (CalibrationResult::whittle_se_inflation > 1); then the warning, without a prefix.
std::string WhittleMisfitWarning(const CalibrationResult& r);

// A few lines for the user: per gyro ARW and RRW with standard errors, the OLC drift, the fit summary, notes.
std::string FormatCalibrationSummary(const CalibrationResult& result);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CALIBRATION_SUMMARY_H_
