// tools/segments.h: real records as they come (docs/real_data.md, docs/segments.md): column mapping and
// scaling after reading, saturation, static-segment detection, given segments, and the "not static"
// diagnosis. Used by `vgyro calibrate` and `vgyro allan`; a step after the record reader, which it does not
// change.
//
// Options (AddRealRecordOptions):
//   --map NAME=[-]SRC,...      gyro NAME is column SRC (negated with '-'): axis and sign mapping, e.g. a board
//                              mounted upside down: imu2_z=-imu2_gyro_z. Replaces --columns.
//   --scale FACTOR             the columns hold raw counts: value [--rate-unit] = count * FACTOR
//   --full-scale VALUE[,V2..]  |value| >= VALUE (in --rate-unit, after --scale; one value, or one per gyro) is
//                              saturated: that epoch is missing; it ends a segment
//   --segments auto|FILE       calibrate / analyse only static segments, pooled (vgyro/allan/segmented_allan.h)
//   --accel-columns a,b,c      accelerometer columns that also decide static / moving (variance only)
//   --min-segment S            shortest segment kept, seconds (default 10)
//   --static-window S, --static-guard S, --static-variance-factor F, --static-level-sigma K: detector knobs
//
// Static detection (auto): windows of --static-window seconds inside each piece between gaps and missing
// samples; per gyro the window variance v and mean mu. Noise floor sigma_i^2 = 25 % quantile of v over the
// windows. A window moves when mean_i v/sigma_i^2 > F (default 4), when the rms over gyros of
// (mu - level_i)/sigma_i > K (default 3; level_i = median of the window means), or when an accelerometer
// channel's variance exceeds F times its floor. Windows within --static-guard seconds of motion are dropped;
// runs of static windows of at least --min-segment seconds are the segments.
// "Not static": a window whose rms rate about the level exceeds 10 sigma (rotation, not noise).
#ifndef VGYRO_TOOLS_SEGMENTS_H_
#define VGYRO_TOOLS_SEGMENTS_H_

#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Core>

#include "vgyro/calib/calibrate.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/status.h"
#include "vgyro/core/time_column.h"

namespace vgyro::tools {

struct RealRecordArgs {
  std::vector<std::string> map;
  double scale = 1.0;
  std::vector<double> full_scale;
  std::string segments;  // "", "auto" or a file
  std::string segments_out;  // write the segments used (the --segments FILE format)
  std::vector<std::string> accel_columns;
  double min_segment_s = 10.0;
  double window_s = 0.5;
  double guard_s = 1.0;
  double variance_factor = 4.0;
  double level_sigma = 3.0;
  // True when any option changes what is read.
  bool transforms() const { return !map.empty() || scale != 1.0 || !full_scale.empty() || !accel_columns.empty(); }
};

void AddRealRecordOptions(CLI::App* app, RealRecordArgs* args, bool with_segments = true);

// Columns to read: the --map sources (or `columns`) plus the accelerometer columns. kInvalidArgument for a
// malformed --map or --map together with --columns.
Status AdjustReadOptions(const RealRecordArgs& args, ReadOptions* options);

struct PreparedRecord {
  GyroRecord gyro;                       // rad/s, mapped, scaled; saturated samples NaN
  Eigen::MatrixXd accel;                 // accelerometer channels (their unit; only variances are used)
  std::vector<std::string> accel_names;
  std::int64_t saturated_samples = 0;    // gyro cells at full scale
  std::int64_t saturated_epochs = 0;
  // The epoch times when they were read into a compact column (ReadRecord with a TimeColumn; gyro.time_s is then
  // empty); empty otherwise. The detector, its messages and --segments-out read the times from either.
  TimeColumn times;
};

// The step after reading (rec as read with AdjustReadOptions; rate_unit_factor = rad/s per unit).
// `times`: the record's time column when it was read compactly (becomes PreparedRecord::times).
StatusOr<PreparedRecord> PrepareRecord(GyroRecord rec, const RealRecordArgs& args, double rate_unit_factor,
                                       TimeColumn times = TimeColumn());

struct TimeInterval {
  std::int64_t begin = 0, end = 0;  // epochs [begin, end)
};

// The times of EpochTimes(rec) (or of a given vector) one epoch at a time, without a record-length array:
// rec.time_s where present, else `column` when it has the record's epochs, else the same LinSpaced expression
// evaluated at k (bit-identical to the vector); past the last epoch, + T per epoch. References the record's (or
// the vector's, or the column's) storage.
class EpochTimeAxis {
 public:
  explicit EpochTimeAxis(const GyroRecord& rec, const TimeColumn* column = nullptr);
  EpochTimeAxis(const Eigen::VectorXd& time_s, double sample_period_s);
  double operator()(std::int64_t k) const {
    if (k < n_) return At(k);
    return n_ > 0 ? At(n_ - 1) + T_ * static_cast<double>(k - n_ + 1) : 0.0;
  }

 private:
  double At(std::int64_t k) const {
    return times_ != nullptr ? times_[k] : column_ != nullptr ? (*column_)(k) : grid_(k);
  }
  std::int64_t n_;
  double T_;
  const double* times_;
  const TimeColumn* column_ = nullptr;
  decltype(Eigen::VectorXd::LinSpaced(1, 0.0, 1.0)) grid_;
};

struct SegmentFinding {
  std::vector<SampleSegment> segments;  // static segments (auto) or the given ones cut at gaps/missing samples
  std::vector<TimeInterval> motion;     // windows flagged moving (merged)
  std::vector<TimeInterval> rotation;   // windows "far" above the floor (rms > 10 sigma): not static
  std::int64_t gaps = 0;                // timestamp gaps that split the record
  std::int64_t missing_epochs = 0;      // epochs with a NaN (saturated) gyro sample
  Eigen::VectorXd noise_floor_rad_s;    // sigma_i per gyro
  // Multi-line text for the user (segments with times, motion, gaps).
  std::string Summary(const EpochTimeAxis& t, double sample_period_s) const;
};

// Epoch times: rec.time_s when present, else k T.
Eigen::VectorXd EpochTimes(const GyroRecord& rec);


// args.segments == "auto": detection; a file: given intervals (seconds on the record's time axis, see
// docs/segments.md), split at gaps and missing epochs; "" : the whole record split at gaps and missing epochs
// (and `rotation` filled, for the not-static diagnosis).
StatusOr<SegmentFinding> FindSegments(const PreparedRecord& rec, const RealRecordArgs& args);
// What FindSegments holds next to the record, bytes (an estimate): its epoch masks (2 bits an epoch) and, per
// window of max(8, window_s / T) epochs, its verdicts, a 2-byte key per channel and the quantiles' candidates.
std::int64_t StaticDetectorBytes(std::int64_t epochs, std::int64_t channels, double sample_period_s,
                                 const RealRecordArgs& args);

// The "not static" check for a calibration: kOutOfRange (exit 4) naming the intervals when the segments
// used contain rotation, or when nothing static is left.
Status CheckStatic(const SegmentFinding& f, const PreparedRecord& rec, const RealRecordArgs& args);

// Writes the segments in the --segments FILE format (header begin_s,end_s; end = time of the last epoch + T).
Status WriteSegmentFile(const std::string& path, const std::vector<SampleSegment>& segments, const EpochTimeAxis& t,
                        double sample_period_s);

// Intervals as "a-b s" text (at most `max` listed).
std::string FormatIntervals(const std::vector<TimeInterval>& v, const EpochTimeAxis& t, double T,
                            size_t max = 12);

// `vgyro calibrate` on a real record: the step after reading (PrepareRecord), the segments (FindSegments: the
// whole record split at gaps and saturated epochs when --segments is not given), the not-static check (exit 4),
// then CalibrateRecord (one clean piece, the behaviour without these options) or CalibrateSegmentedRecord.
// The segment summary goes to `log` (may be null). `times`: the record's time column when it was read compactly
// (ReadRecord with a TimeColumn; rec.time_s empty), else empty.
StatusOr<CalibrationResult> CalibrateRealRecord(GyroRecord rec, const RealRecordArgs& args, double rate_unit_factor,
                                                const CalibrationOptions& options, std::ostream* log,
                                                TimeColumn times = TimeColumn());

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_SEGMENTS_H_
