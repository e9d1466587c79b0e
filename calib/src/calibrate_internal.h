// Internal: the whittle branch of CalibrateRecord (calibrate_whittle.cc) and the fit under a scale screen
// (calibrate.cc; also used by CalibrateSegmentedRecord). Not installed.
#ifndef VGYRO_CALIB_SRC_CALIBRATE_INTERNAL_H_
#define VGYRO_CALIB_SRC_CALIBRATE_INTERNAL_H_

#include <future>
#include <string>
#include <vector>

#include "fit_internal.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle.h"

namespace vgyro::calib_internal {

// consume (optional, == &record): the spectrum stores its spectra in the record's storage and releases it
// (ComputeWhittleSpectrumConsuming); only the record's names, period and length are read after it.
StatusOr<CalibrationResult> CalibrateRecordWhittle(const GyroRecord& record, GyroRecord* consume,
                                                   const CalibrationOptions& options);

// The pieces of CalibrateRecordWhittle that WhittleRecordStream (whittle_stream.cc) shares, in their order:
// the Allan set (or, when it failed, an empty set of the record's length) into out->acov; the adequacy test's
// kernels started on a second thread; the screen from the record's statistics into out->screen (or a note);
// then, from the spectrum, the fit, the adequacy test and the model.
void SetWhittleAllan(StatusOr<AllanCovarianceSet> set, std::int64_t n_rate, double T,
                     const std::vector<std::string>& names, CalibrationResult* out);
std::future<KernelMatrices> LaunchAdequacyKernels(const AllanCovarianceSet& set);
void SetWhittleScreen(const StatusOr<ScaleScreenRecordStats>& rs, const CalibrationOptions& options,
                      CalibrationResult* out, std::vector<std::string>* notes);
// The whittle method on the segments of a rate record (CalibrateSegmentedRecord): pooled octave Allan variances,
// the segment-pooled screen and spectrum (ComputeSegmentedWhittleSpectrum), then CalibrateWhittleSpectrum.
StatusOr<CalibrationResult> CalibrateSegmentedRecordWhittle(const GyroRecord& rate,
                                                            const std::vector<SampleSegment>& segments,
                                                            const CalibrationOptions& options);
StatusOr<CalibrationResult> CalibrateWhittleSpectrum(CalibrationResult out, std::vector<std::string> screen_notes,
                                                     std::future<KernelMatrices> adequacy_kernels, WhittleSpectrum sp,
                                                     const std::vector<std::string>& names, double T,
                                                     const CalibrationOptions& options);

// The fit of `set` without the scales the screen `sc` leaves out (when enough remain), the colour rule repeated
// with the fitted extra terms subtracted, and the screen's notes, excluded scales and result field set.
StatusOr<CalibrationResult> CalibrateScreenedSet(const AllanCovarianceSet& set, ScaleScreen sc,
                                                 const CalibrationOptions& options);

// The model file's identification entry of one gyro's figures.
GyroIdentification IdentificationOf(const GyroCalibration& gc);

// The model file's adequacy block from a test result (test: what was tested, in words).
void FillAdequacyInfo(const AdequacyResult& a, const AllanCovarianceSet& set, const std::string& test,
                      ModelAdequacyInfo* info);

// A note for a fit with a diagonal R when the white noise looks correlated: the Allan correlations at the shortest
// scale tested against their distribution under a diagonal R (N(0, S / n), white-noise dominated), Bonferroni over
// the pairs, at alpha. "" when not rejected. white_noise_test.cc.
std::string WhiteNoiseCorrelationHint(const AllanCovarianceSet& set, double alpha);

}  // namespace vgyro::calib_internal

#endif  // VGYRO_CALIB_SRC_CALIBRATE_INTERNAL_H_
