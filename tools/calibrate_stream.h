// tools/calibrate_stream.h: `vgyro calibrate --method whittle` on a record streamed from its file
// (WhittleRecordStream, vgyro/calib/whittle_stream.h) instead of read whole: the peak memory is half the record
// in doubles (its samples in single precision) instead of the whole record.
//
// The streamed path stands in for the whole-record path only where that path would calibrate the record whole
// (CalibrateRealRecord: rate input, no --segments, --map, --scale, --full-scale or --accel-columns, no gap, no
// missing sample, no window the static detector calls rotation, a record long enough for the streamed screen).
// It checks each of these as the record streams by; where one fails it gives up (nullopt, with the reason) and
// the caller reads the record whole, so such records get the whole-record path's segments, messages and exit
// codes unchanged. The rotation test is the detector's (windows of max(8, window_s / T) epochs, the last taking
// the remainder; noise floor the 25 % quantile of each gyro's window variances; rotation when the mean of
// v / floor exceeds 100), with the window variances held in single precision: the stream gives up already
// above 99, so that rounding cannot hide a rotation the whole-record path would find.
#ifndef VGYRO_TOOLS_CALIBRATE_STREAM_H_
#define VGYRO_TOOLS_CALIBRATE_STREAM_H_

#include <cstdint>
#include <optional>
#include <string>

#include "segments.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/status.h"

namespace vgyro::tools {

// Whether `vgyro calibrate` may stream this input at all (the options; the data are checked while streaming).
bool StreamableCalibration(const std::string& path, const ReadOptions& ro, const RealRecordArgs& args,
                           const CalibrationOptions& options);

struct StreamedCalibration {
  std::optional<CalibrationResult> result;  // empty: read the record whole (fallback_reason says why)
  std::string fallback_reason;
  TimingReport timing;                      // the reader's findings (with a result)
  std::int64_t epochs = 0;
};

// Streams `path` (ReadOptions ro; the gyros in rad/s) into a WhittleRecordStream. Errors of the reader (bad data:
// file, line and problem) and of the calibration are returned as they are; kOutOfRange when the single-precision
// samples would exceed max_bytes (saying how much is needed). log: progress (nullptr: none).
StatusOr<StreamedCalibration> CalibrateStreamed(const std::string& path, const ReadOptions& ro,
                                                const RealRecordArgs& args, const CalibrationOptions& options,
                                                std::int64_t max_bytes, std::ostream* log);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CALIBRATE_STREAM_H_
