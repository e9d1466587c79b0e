// tools/compare.h: every fuser on the same record, measured against its prediction (and the truth).
//
// For each fuser built from `model` (MakeFuser): the fused output of the record is computed, its Allan
// variance estimated (overlapping estimator, octave scales) and fitted (FitWhiteAndRandomWalk of the Allan layer,
// vgyro/allan/white_random_walk_fit.h: AV(tau) = R/tau + Q tau/3, exact GLS weights), giving the measured ARW PSD R and RRW PSD Q of the
// virtual gyro with standard errors. The prediction is the fuser's own Predicted() (c'Rc, c'Qc for the
// static combiners). With a true model, the "true" noise of the same fuser (the same weights, designed
// on the estimated model) is c'R_true c, c'Q_true c. The Kalman filter has no static weights: its
// true noise is given only when the fusion layer can evaluate it under another model (else omitted, noted).
// Bounds: 1/(1'R^-1 1) (no linear combination has less ARW) and 1/(1'Q^-1 1) (the OLC drift).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(ComparisonReport rep, CompareFusers(record, model, &truth, {}));
//   std::cout << FormatComparisonTable(rep);
//   VGYRO_RETURN_IF_ERROR(WriteTextFile(path, ComparisonToJson(rep)));
#ifndef VGYRO_TOOLS_COMPARE_H_
#define VGYRO_TOOLS_COMPARE_H_

#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "allan_plot.h"
#include "text_table.h"
#include "vgyro/allan/allan.h"
#include "vgyro/allan/white_random_walk_fit.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

// A virtual gyro's (or one gyro's) white-noise and random-walk PSDs.
struct NoisePsd {
  double r_rad2_per_s = 0.0;
  double q_rad2_per_s3 = 0.0;
};

// Measured from a record by the Allan fit (vgyro/allan/white_random_walk_fit.h): R, Q with standard
// errors, q_identified, q_upper_bound_rad2_per_s3.
using MeasuredNoise = WhiteRandomWalkFit;

struct FuserComparison {
  std::string name;                   // "average", "olc", ...
  std::string description;            // Fuser::Describe()
  Eigen::VectorXd weights;            // static combiners (empty for the Kalman filter)
  NoisePsd predicted;
  // The exact predicted Allan deviation curve where the fuser is not a white + random-walk gyro (the
  // Kalman filter: vgyro/filters/kalman_allan.h), empty otherwise; JSON "predicted_adev_curve".
  std::vector<double> predicted_curve_tau_s;
  std::vector<double> predicted_curve_adev_rad_s;
  MeasuredNoise measured;
  std::optional<NoisePsd> truth;      // with a true model
  AdevSeries adev;                    // measured ADEV of the fused output, for the plot
  double fuse_time_s = 0.0;           // wall time of fusing the record (steady clock), s (JSON "fuse_time_s")
};

struct ComparisonReport {
  std::string model_override;  // "" or the findings the model was used despite (model_guard.h; JSON "model_override")
  std::vector<std::string> gyro_names;
  double sample_period_s = 0.0;
  std::int64_t num_samples = 0;
  std::vector<FuserComparison> fusers;
  std::vector<AdevSeries> gyro_adev;  // measured ADEV of every gyro of the record (68 % bounds under the model)
  // 1/(1'R^-1 1) and 1/(1'Q^-1 1) of the model (NaN when the model gives none).
  NoisePsd bounds;
  std::optional<NoisePsd> true_bounds;
  std::vector<std::string> notes;     // findings (fusers that could not be built, RRW not identified, ...)
  double wall_time_s = 0.0;           // wall time of CompareFusers: fusing, Allan variances, fits (JSON "wall_time_s")

  // Index of a fuser by name, or -1.
  int Find(const std::string& name) const;
};

struct CompareOptions {
  // The fusers to run, in this order (default: every kind).
  std::vector<FuserKind> kinds = {FuserKind::kAverage, FuserKind::kDiagonal,        FuserKind::kOlc,
                                  FuserKind::kOlcPinv, FuserKind::kOlcRegularized, FuserKind::kKalman};
  FuserOptions fuser;              // settings shared by all (pinv_drop, regularization, Kalman q_w, ...)
  std::string taus = "octave";     // scale grid of the Allan analysis of the fused outputs
  bool progress = true;            // progress on stderr
};

// kInvalidArgument when record and model disagree (gyro count, sample period); a fuser the model
// cannot support is skipped with a note (e.g. OLC on an indefinite Q), not an error.
StatusOr<ComparisonReport> CompareFusers(const GyroRecord& record, const ArrayNoiseModel& model,
                                         const ArrayNoiseModel* truth, const CompareOptions& options);
// The same for a caller that no longer needs the record: after the fusers, the gyros' Allan statistics reuse
// its storage. Peak memory: the record plus one fused output (N + 1 doubles), instead of ~2x the record.
// The same report, bit for bit. *record is released on return, whatever the outcome.
StatusOr<ComparisonReport> CompareFusersConsuming(GyroRecord* record, const ArrayNoiseModel& model,
                                                  const ArrayNoiseModel* truth, const CompareOptions& options);

// Measured R, Q of one signal (rate samples, rad/s): overlapping Allan variance at scales m, then
// FitWhiteAndRandomWalk. adev (optional) receives its ADEV with 68 % bounds under the fitted model.
StatusOr<MeasuredNoise> MeasureNoise(const Eigen::Ref<const Eigen::VectorXd>& rate_rad_s, double sample_period_s,
                                     const std::vector<std::int64_t>& m, const AllanKernelTable& table,
                                     AdevSeries* adev);
// The same from the signal's overlapping Allan set (1 gyro, diagonal; its scales those of `table`).
StatusOr<MeasuredNoise> MeasureNoiseFromSet(AllanCovarianceSet set, const AllanKernelTable& table, AdevSeries* adev);

struct ComparisonPlotOptions {
  std::vector<std::string> fusers;  // the virtual gyros to draw, by name (empty: every one)
};
// The Allan plot of a comparison: the record's gyros with the model's curves, the fused outputs with
// their predicted curves.
AllanPlotData ComparisonPlot(const ComparisonReport& report, const ArrayNoiseModel& model, const std::string& title,
                             const ComparisonPlotOptions& options = {});

// JSON of INTERFACES.md "Comparison report" (plus informative keys with units in their names).
std::string ComparisonToJson(const ComparisonReport& report);

// Tables for a terminal: noise of every virtual gyro in datasheet units, then the weights.
std::string FormatComparisonTable(const ComparisonReport& report);
// The same as Markdown tables.
std::string ComparisonMarkdown(const ComparisonReport& report);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_COMPARE_H_
