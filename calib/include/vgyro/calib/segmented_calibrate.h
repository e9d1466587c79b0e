// vgyro/calib/segmented_calibrate.h: calibration of a record made of disjoint segments (static poses,
// pieces between gaps): pooled Allan covariances (vgyro/allan/segmented_allan.h), then the usual fit, whose
// whitening uses the pooled estimator covariance. Scales: MakeSegmentScales(options.taus, ...). With the scale
// screen (options.screen_scales, default on for the joint fit) the scales that lines and short-tau colour bias
// are left out as in CalibrateRecord (ScreenSegmentedScales); when fewer than 4 (6 with extra terms) of the
// default octave scales ("octave") stay unbiased, the scales are re-chosen at 10 per decade (a note says so).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(auto cal, vgyro::CalibrateSegmentedRecord(record, segments, opt));
#ifndef VGYRO_CALIB_SEGMENTED_CALIBRATE_H_
#define VGYRO_CALIB_SEGMENTED_CALIBRATE_H_

#include <vector>

#include "vgyro/calib/calibrate.h"
#include "vgyro/allan/segmented_allan.h"

namespace vgyro {

// segments index the record's epochs. Angle input is differenced first; a segment [b, e) of angles is the
// rate segment [b, e - 1). kOutOfRange when the segments support too few scales.
StatusOr<CalibrationResult> CalibrateSegmentedRecord(const GyroRecord& record, const std::vector<SampleSegment>& segments,
                                                     const CalibrationOptions& options);
// The same for a caller that no longer needs the record: the pooled Allan statistics reuse its storage
// (ComputeSegmentedAllanCovarianceConsuming), so the peak memory is ~1x the record instead of up to ~2x.
// Bit-identical results. record->samples and record->time_s are released on return, whatever the outcome.
StatusOr<CalibrationResult> CalibrateSegmentedRecordConsuming(GyroRecord* record,
                                                              const std::vector<SampleSegment>& segments,
                                                              const CalibrationOptions& options);

}  // namespace vgyro

#endif  // VGYRO_CALIB_SEGMENTED_CALIBRATE_H_
