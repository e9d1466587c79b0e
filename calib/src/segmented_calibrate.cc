#include "vgyro/calib/segmented_calibrate.h"

#include <sstream>
#include <utility>

#include "calibrate_internal.h"
#include "vgyro/calib/scale_screen.h"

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
  const bool screen = options.screen_scales.value_or(options.method == CalibrationMethod::kJoint);
  if (!screen) return CalibrateAllanSet(set, options);
  if (options.progress) options.progress("scale screen (spectral lines, short-tau coloured noise), pooled over segments");
  VGYRO_ASSIGN_OR_RETURN(ScaleScreen sc, ScreenSegmentedScales(rate, segs, set, options.screen));
  std::ostringstream os;
  os << "scale screen pooled over " << sc.num_segments << " segments: ";
  if (sc.welch_window > 0) {
    os << "line test on Welch windows of " << sc.welch_window << " samples inside " << sc.welch_segments_used
       << " of them (shorter ones skipped)";
  } else {
    os << "no line test (too few segments hold a Welch window of >= 64 samples)";
  }
  os << ", colour test on " << sc.num_differences << " first differences of " << sc.colour_segments_used
     << " segments (none across a boundary)";
  VGYRO_ASSIGN_OR_RETURN(CalibrationResult out, calib_internal::CalibrateScreenedSet(set, std::move(sc), options));
  out.notes.insert(out.notes.begin(), os.str());
  ModelFitInfo fi = out.model.fit_info();
  fi.notes.insert(fi.notes.begin(), os.str());
  out.model.set_fit_info(std::move(fi));
  return out;
}

}  // namespace vgyro
