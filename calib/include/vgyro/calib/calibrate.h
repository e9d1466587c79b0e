// vgyro/calib/calibrate.h: the calibration driver, record -> Allan covariances -> fit -> model.
//
//   record (g x N, rad/s or rad) --ComputeAllanCovariance--> AllanCovarianceSet (scales from `taus`)
//     --FitPaper (method paper) or FitJoint (method joint, default)--> ArrayNoiseModel with its fit block.
// R in rad^2/s = R_d T, Q in rad^2/s^3 = Q_d / T (MATH.md §1). Datasheet figures per gyro:
// ARW [deg/sqrt(h)] = sqrt(R) 180/pi 60, RRW [deg/h/sqrt(h)] = sqrt(Q) 180/pi 3600^1.5, with standard
// errors by the delta method (se(sqrt x) = se(x) / (2 sqrt x)).
// The result keeps the set and the fits so that reports (plots, tables) can be made from it.
//
// Example:
//   vgyro::CalibrationOptions opt;                    // joint fit, overlapping estimator, octave scales
//   VGYRO_ASSIGN_OR_RETURN(vgyro::CalibrationResult cal, vgyro::CalibrateRecord(record, opt));
//   VGYRO_RETURN_IF_ERROR(vgyro::SaveModel(cal.model, "array.json"));
//   // the text summary `vgyro calibrate` prints: tools/calibration_summary.h (tools layer)
#ifndef VGYRO_CALIB_CALIBRATE_H_
#define VGYRO_CALIB_CALIBRATE_H_

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "vgyro/allan/allan_types.h"
#include "vgyro/calib/adequacy.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/paper.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/calib/whittle_mask.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {

enum class CalibrationMethod { kPaper, kJoint, kWhittle };
// "paper" | "joint" | "whittle" (spectral maximum likelihood, vgyro/calib/whittle.h; needs the record)
StatusOr<CalibrationMethod> ParseCalibrationMethod(const std::string& text);
const char* CalibrationMethodName(CalibrationMethod method);

struct CalibrationOptions {
  CalibrationMethod method = CalibrationMethod::kJoint;
  // Unset: overlapping for the joint fit, non-overlapping (the paper's) for the paper mode.
  std::optional<AllanEstimator> estimator;
  std::string taus = "octave";     // scale spec for MakeScales ("octave", "decade", "K/decade", "m1,m2,...")
  JointFitOptions joint;           // joint mode (full_r, extra_terms, ...)
  PaperOptions paper;              // paper mode, and the joint fit's initialization
  WhittleOptions whittle;          // whittle mode
  // When no gyro's rate random walk is identified the result is refused (kOutOfRange, exit 4).
  bool require_identified_q = true;
  // Leave out the scales that spectral lines or short-tau coloured noise bias (scale_screen.h;
  // CalibrateRecord only, it needs the samples). Unset: on for the joint fit, off for the paper mode
  // (which reproduces the paper's algorithm exactly).
  std::optional<bool> screen_scales;
  ScaleScreenOptions screen;
  // The goodness-of-fit test run after every fit (adequacy.h): significance and how many worst gyros
  // and scales are named. A misfit inflates every reported standard error by sqrt(chi2/dof).
  AdequacyOptions adequacy;
  // Progress messages (one line each, no newline), e.g. for the tool's standard error. May be empty.
  std::function<void(const std::string&)> progress;
  Status Validate() const;
};

// Per-gyro figures in datasheet units, with standard errors (0 when unknown).
struct GyroCalibration {
  std::string name;
  double arw_deg_per_sqrt_h = 0.0, arw_stderr_deg_per_sqrt_h = 0.0;
  double rrw_deg_per_h_per_sqrt_h = 0.0, rrw_stderr_deg_per_h_per_sqrt_h = 0.0;
  bool q_identified = true;
  double rrw_upper_bound_deg_per_h_per_sqrt_h = 0.0;  // 2 sigma bound when not identified
  // R_ii > 2 standard errors (after any misfit inflation); else the 2 sigma bound and the reason.
  bool r_identified = true;
  double arw_upper_bound_deg_per_sqrt_h = 0.0;
  std::string arw_reason;
  // The ARW comes from scales the screen found biased by this gyro's lines or colour (GyroIdentification).
  bool arw_biased = false;
  std::string arw_bias_reason;
  std::string rrw_reason;  // why RRW is not identified (empty when it is)
};

struct CalibrationResult {
  ArrayNoiseModel model;                  // with its ModelFitInfo (and extra terms when fitted)
  AllanCovarianceSet acov;                // the statistics the fit used
  FitSummary summary;
  PaperFitResult paper;                   // paper mode result (also the joint fit's start)
  std::optional<JointFitResult> joint;    // joint mode only
  std::vector<GyroCalibration> gyros;     // standard errors inflated by adequacy->se_inflation
  // The goodness-of-fit test of the fit (empty when it could not be computed; a note says why).
  // JointFitResult (joint) keeps the uninflated standard errors; everything else here and in the
  // model file is inflated.
  std::optional<AdequacyResult> adequacy;
  // The scale screen (CalibrateRecord with screening): what was found and which scales were left out.
  // acov holds only the scales the fit used.
  std::optional<ScaleScreen> screen;
  std::vector<double> excluded_tau_s;
  std::vector<std::string> excluded_reasons;
  // Scales the screen found biased but kept because too few would remain (0: none). The fit then uses
  // scales that lines or coloured noise bias, and its ARW includes their power: vgyro calibrate warns.
  int screen_kept_biased_scales = 0;
  // Whittle mode: the factor its standard errors were multiplied by because its chi2 is significantly
  // above the dof (sqrt(chi2/dof); 1 when not): the spectrum is not white + random walk. vgyro calibrate warns.
  double whittle_se_inflation = 1.0;
  std::optional<WhittleFitResult> whittle;  // whittle mode only
  // Whittle mode: the frequency bands left out of the fit (whittle_mask.h; enabled false with the mask off).
  std::optional<WhittleMask> whittle_mask;
  // Expected RRW efficiency of the OLC weights (PredictedDriftEfficiency; 0 when unknown) and the
  // record duration it refers to.
  double predicted_efficiency = 0.0;
  double record_duration_s = 0.0;
  // OLC drift 1/(1'Q^-1 1) [rad^2/s^3] of the fitted Q (the in-sample minimum c'Q_hat c, biased low) and its
  // first-order standard error (0 when unknown: paper mode, singular Q).
  bool olc_available = false;
  double olc_drift_rad2_per_s3 = 0.0, olc_drift_stderr_rad2_per_s3 = 0.0;
  // The drift the OLC weights will have under the true Q, c'Qc (PredictOlcDrift, docs/calibration.md §10, from
  // the fit's covariance of Q with the misfit inflation of every SE), and the SE of its error (0 when unknown).
  double olc_drift_predicted_rad2_per_s3 = 0.0, olc_drift_predicted_stderr_rad2_per_s3 = 0.0;
  Eigen::VectorXd olc_weights;
  std::vector<std::string> notes;
};

// From a record (rate or angle). kOutOfRange when it is too short (the message says what is needed).
StatusOr<CalibrationResult> CalibrateRecord(const GyroRecord& record, const CalibrationOptions& options);
// The same for a caller that no longer needs the record: the Allan statistics reuse its storage
// (ComputeAllanCovarianceConsuming: the overlapping estimator on rate input writes its cumulative sum over the
// samples), after the scale screen has read what it needs from them. Peak memory ~1x the record instead of ~2x;
// bit-identical results. record->samples and record->time_s are released on return, whatever the outcome.
StatusOr<CalibrationResult> CalibrateRecordConsuming(GyroRecord* record, const CalibrationOptions& options);
// From precomputed statistics (the set's estimator is used, options.estimator and taus are ignored).
StatusOr<CalibrationResult> CalibrateAllanSet(const AllanCovarianceSet& set, const CalibrationOptions& options);

}  // namespace vgyro

#endif  // VGYRO_CALIB_CALIBRATE_H_
