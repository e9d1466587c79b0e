#include "vgyro/calib/segmented_calibrate.h"

#include <sstream>

namespace vgyro {

StatusOr<CalibrationResult> CalibrateSegmentedRecord(const GyroRecord& record, const std::vector<SampleSegment>& segments,
                                                     const CalibrationOptions& options) {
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
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, ComputeSegmentedAllanCovariance(rate, segs, estimator, m, true));
  return CalibrateAllanSet(set, options);
}

}  // namespace vgyro
