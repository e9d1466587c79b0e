#include "vgyro/calib/segmented_calibrate.h"

#include <sstream>

namespace vgyro {

namespace {

// CalibrateSegmentedRecord; with consume (== &record, which the caller no longer needs) the Allan statistics
// reuse the rate samples' storage (ComputeSegmentedAllanCovarianceConsuming).
StatusOr<CalibrationResult> SegmentedImpl(const GyroRecord& record, const std::vector<SampleSegment>& segments,
                                          const CalibrationOptions& options, GyroRecord* consume) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  VGYRO_RETURN_IF_ERROR(record.Validate());
  const AllanEstimator estimator =
      options.estimator.value_or(options.method == CalibrationMethod::kPaper ? AllanEstimator::kNonOverlapping
                                                                              : AllanEstimator::kOverlapping);
  const bool angle = record.kind == InputKind::kAngle;
  GyroRecord differenced;  // rate input is used where it lies (no copy of the record)
  if (angle) differenced = record.AsRate();
  const GyroRecord& rate = angle ? differenced : record;
  std::vector<SampleSegment> segs;
  for (const auto& s : segments) {
    SampleSegment r = s;
    if (angle) r.end -= 1;
    if (r.length() >= 1) segs.push_back(r);
  }
  const std::vector<std::int64_t> lengths = SegmentLengths(segs);
  VGYRO_ASSIGN_OR_RETURN(std::vector<std::int64_t> m, MakeSegmentScales(options.taus, lengths, estimator));
  if (options.progress) {
    std::int64_t n = 0;
    for (std::int64_t v : lengths) n += v;
    std::ostringstream os;
    os << "Allan covariances: " << record.num_gyros() << " gyros, " << segs.size() << " segments, N = " << n << ", "
       << m.size() << " scales (" << AllanEstimatorName(estimator) << ", pooled over segments)";
    options.progress(os.str());
  }
  StatusOr<AllanCovarianceSet> set_or = InvalidArgumentError("no record");
  if (consume == nullptr) {
    set_or = ComputeSegmentedAllanCovariance(rate, segs, estimator, m, true);
  } else if (angle) {
    consume->samples = Eigen::MatrixXd();  // the angles have served (differenced above)
    consume->time_s = Eigen::VectorXd();
    set_or = ComputeSegmentedAllanCovarianceConsuming(&differenced, segs, estimator, m, true);
  } else {
    set_or = ComputeSegmentedAllanCovarianceConsuming(consume, segs, estimator, m, true);
  }
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, std::move(set_or));
  return CalibrateAllanSet(set, options);
}

}  // namespace

StatusOr<CalibrationResult> CalibrateSegmentedRecord(const GyroRecord& record, const std::vector<SampleSegment>& segments,
                                                     const CalibrationOptions& options) {
  return SegmentedImpl(record, segments, options, nullptr);
}

StatusOr<CalibrationResult> CalibrateSegmentedRecordConsuming(GyroRecord* record,
                                                              const std::vector<SampleSegment>& segments,
                                                              const CalibrationOptions& options) {
  if (record == nullptr) return InvalidArgumentError("calibration: no record");
  StatusOr<CalibrationResult> out = SegmentedImpl(*record, segments, options, record);
  record->samples = Eigen::MatrixXd();  // released on every path
  record->time_s = Eigen::VectorXd();
  return out;
}

}  // namespace vgyro
