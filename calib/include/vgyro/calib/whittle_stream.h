// Calibration with the whittle method from a record that streams in, without the record in memory.
//
// CalibrateRecord (method whittle) needs three things from the record: each gyro's Allan variances at the
// non-overlapping octaves (the report's plot and the adequacy test), the scale screen's Welch periodograms (the
// frequency mask's lines), and the spectrum of the first differences. All three are made here chunk by chunk:
// the octave accumulator, the screen's accumulator, and the samples (less the first) in single precision,
// gyro-major, in storage reserved (as virtual memory) for capacity_epochs and touched only as samples arrive.
// Finish() transforms each gyro's samples in place into its spectrum (ComputeWhittleSpectrumFromSamples) and runs
// the same fit as CalibrateRecord.
//
// Memory: 4 g bytes per epoch (half the record in doubles), one FFT buffer per thread, the screen's 17 Welch
// segments. The result equals CalibrateRecord's of the whole record up to the rounding of the samples to single
// precision (whittle.h: a relative change of R_d of order 1e-11) and the order of the Welch sums
// (docs/calibration.md §10, "Peak memory").
#ifndef VGYRO_CALIB_WHITTLE_STREAM_H_
#define VGYRO_CALIB_WHITTLE_STREAM_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/calib/calibrate.h"
#include "vgyro/core/status.h"

namespace vgyro {

class WhittleRecordStream {
 public:
  // Rate samples of gyro_names.size() gyros at sample_period_s; capacity_epochs: at least every epoch that will
  // be pushed. options.method must be kWhittle. kInvalidArgument for bad arguments, kOutOfRange when the
  // storage cannot be reserved.
  static StatusOr<std::unique_ptr<WhittleRecordStream>> Create(std::vector<std::string> gyro_names,
                                                               double sample_period_s,
                                                               std::int64_t capacity_epochs,
                                                               const CalibrationOptions& options);
  ~WhittleRecordStream();
  WhittleRecordStream(const WhittleRecordStream&) = delete;
  WhittleRecordStream& operator=(const WhittleRecordStream&) = delete;

  // The next epochs, g x n, rad/s. kInvalidArgument for a wrong row count or a non-finite sample (naming the
  // epoch and gyro), kOutOfRange beyond capacity_epochs; after an error the stream keeps its previous state.
  Status Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk);
  std::int64_t num_epochs() const;
  // What the stream holds per epoch (the single-precision samples), bytes.
  static std::int64_t BytesPerEpoch(int num_gyros) { return 4 * static_cast<std::int64_t>(num_gyros); }

  // The calibration of the epochs pushed (CalibrateRecord's errors and notes). kFailedPrecondition when the
  // record is too short for the streamed statistics (fewer than 4 Welch windows of the screen): calibrate it
  // whole. Once; the storage is released on return.
  StatusOr<CalibrationResult> Finish();

 private:
  WhittleRecordStream();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vgyro

#endif  // VGYRO_CALIB_WHITTLE_STREAM_H_
