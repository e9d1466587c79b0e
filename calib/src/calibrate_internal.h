// Internal: the whittle branch of CalibrateRecord (calibrate_whittle.cc; not installed).
#ifndef VGYRO_CALIB_SRC_CALIBRATE_INTERNAL_H_
#define VGYRO_CALIB_SRC_CALIBRATE_INTERNAL_H_

#include "vgyro/calib/calibrate.h"

namespace vgyro::calib_internal {

StatusOr<CalibrationResult> CalibrateRecordWhittle(const GyroRecord& record, const CalibrationOptions& options);

}  // namespace vgyro::calib_internal

#endif  // VGYRO_CALIB_SRC_CALIBRATE_INTERNAL_H_
