#include "vgyro/calib/segmented_calibrate.h"

#include <algorithm>
#include <sstream>
#include <utility>

#include "calibrate_internal.h"
#include "vgyro/calib/scale_screen.h"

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
  if (options.method == CalibrationMethod::kWhittle) {
    StatusOr<CalibrationResult> w = calib_internal::CalibrateSegmentedRecordWhittle(rate, segs, options);
    if (consume != nullptr) {
      consume->samples = Eigen::MatrixXd();
      consume->time_s = Eigen::VectorXd();
    }
    return w;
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
  const bool screen = options.screen_scales.value_or(options.method == CalibrationMethod::kJoint);
  // The screen's record statistics come first: with consume the Allan statistics below reuse the
  // samples' storage. Segments support few octave scales (poses of 20 s: 9 at 62.5 Hz), and a line can
  // bias all but one or two of them, too few for the fit (CalibrateScreenedSet keeps every scale then).
  // On the default grid the scales are then chosen at 10 per decade over the same range, so that the
  // unbiased range keeps enough. Both grids' statistics are computed in the one pass over the record.
  ScaleScreenRecordStats rs;
  std::vector<std::int64_t> m_fine;
  if (screen) {
    if (options.progress) options.progress("scale screen (spectral lines, short-tau coloured noise), pooled over segments");
    VGYRO_ASSIGN_OR_RETURN(rs, ScreenSegmentedRecordStats(rate, segs, options.screen));
    if (options.taus == "octave") {
      StatusOr<std::vector<std::int64_t>> m2 = MakeSegmentScales("10/decade", lengths, estimator);
      if (m2.ok()) m_fine = std::move(*m2);
    }
  }
  std::vector<std::int64_t> m_all = m;
  m_all.insert(m_all.end(), m_fine.begin(), m_fine.end());
  std::sort(m_all.begin(), m_all.end());
  m_all.erase(std::unique(m_all.begin(), m_all.end()), m_all.end());
  StatusOr<AllanCovarianceSet> set_or = InvalidArgumentError("no record");
  if (consume == nullptr) {
    set_or = ComputeSegmentedAllanCovariance(rate, segs, estimator, m_all, true);
  } else if (angle) {
    consume->samples = Eigen::MatrixXd();  // the angles have served (differenced above)
    consume->time_s = Eigen::VectorXd();
    set_or = ComputeSegmentedAllanCovarianceConsuming(&differenced, segs, estimator, m_all, true);
  } else {
    set_or = ComputeSegmentedAllanCovarianceConsuming(consume, segs, estimator, m_all, true);
  }
  VGYRO_ASSIGN_OR_RETURN(const AllanCovarianceSet set_all, std::move(set_or));
  AllanCovarianceSet set = SubsetOfScales(set_all, m);
  if (!screen) return CalibrateAllanSet(set, options);
  VGYRO_ASSIGN_OR_RETURN(ScaleScreen sc, ScreenScales(rs, set, options.screen));
  const size_t min_kept = options.joint.extra_terms ? 6 : 4;  // as in CalibrateScreenedSet
  std::string regrid_note;
  if (!m_fine.empty() && sc.num_excluded() > 0 &&
      set.num_scales() - static_cast<size_t>(sc.num_excluded()) < min_kept) {
    AllanCovarianceSet set2 = SubsetOfScales(set_all, m_fine);
    VGYRO_ASSIGN_OR_RETURN(ScaleScreen sc2, ScreenScales(rs, set2, options.screen));
    std::ostringstream rn;
    rn << "the scale screen left " << set.num_scales() - static_cast<size_t>(sc.num_excluded()) << " of "
       << set.num_scales() << " octave scales unbiased, too few for the fit: ";
    if (set2.num_scales() - static_cast<size_t>(sc2.num_excluded()) >= min_kept) {
      rn << "scales re-chosen at 10 per decade (" << set2.num_scales() << " scales, "
         << set2.num_scales() - static_cast<size_t>(sc2.num_excluded()) << " unbiased)";
      set = std::move(set2);
      sc = std::move(sc2);
    } else {
      rn << "at 10 per decade too (" << set2.num_scales() - static_cast<size_t>(sc2.num_excluded()) << " of "
         << set2.num_scales() << "): the octave scales are kept";
    }
    regrid_note = rn.str();
    if (options.progress) options.progress(regrid_note);
  }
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
  if (!regrid_note.empty()) {
    out.notes.insert(out.notes.begin() + 1, regrid_note);
    fi.notes.insert(fi.notes.begin() + 1, regrid_note);
  }
  out.model.set_fit_info(std::move(fi));
  return out;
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
