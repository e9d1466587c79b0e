// `vgyro validate REC`: the promised gain checked on held-out data (docs/validate.md, issue 13 item 4).
//
// The first (1 - F) of the record (--holdout F, default 0.5) calibrates the model (the joint fit of
// `vgyro calibrate`); with several segments (--segments auto|FILE, or pieces between gaps) the leading segments
// up to (1 - F) of the static epochs calibrate (pooled) and the others are held out (analysed pooled, no
// Kalman). The held-out part is fused with every fuser (CompareFusers, as `vgyro compare`) and with the
// empirical SVO-style baseline (weights c = AC^-1 1 / 1'AC^-1 1 minimizing the measured Allan covariance
// c'AC(tau*)c of the calibration part, no model). Per fuser: predicted R, Q (from the calibration, with
// standard errors from the fit's covariance) against realized R, Q of the held-out output (Allan fit with
// GLS standard errors from the exact estimator covariance of the held-out ADEV at the scales used), their
// z scores, and the drift gain over the plain average, predicted and realized. A fuser whose realized drift
// exceeds the average's by more than 2 combined standard errors is "worse than average" (warning on
// stderr, line in the table, report.md and JSON); |z| > 3 on ARW or drift is "prediction failed".
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <nlohmann/json.hpp>

#include "column_match.h"
#include "commands.h"
#include "compare.h"
#include "input_options.h"
#include "model_guard.h"
#include "progress.h"
#include "report.h"
#include "safety.h"
#include "segments.h"
#include "text_table.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/segmented_calibrate.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// |z| above this on ARW or drift: the prediction failed (two-sided normal tail 0.27 % per figure).
constexpr double kPredictionZ = 3.0;
// Realized drift above the average's by more than this many combined standard errors: worse than average.
constexpr double kWorseSigma = 2.0;
constexpr std::int64_t kMinPartEpochs = 64;

struct ValidateArgs {
  std::string input;
  InputArgs in;
  double holdout = 0.5;
  double target_tau_s = 0.0;  // 0: the longest calibration scale
  bool full_r = false;
  bool allow_unidentified = false;
  bool allow_misfit = false;
  bool skip_noise_check = false;
  std::string taus = "octave";
  std::string json;
  std::string report;
  bool quiet = false;
  RealRecordArgs real;  // --map, --scale, --full-scale, --segments, ... (tools/segments.h)
};

// One row of the validation: a fuser (or the empirical baseline) on the held-out part.
struct ValidationRow {
  std::string name;
  bool has_prediction = false;
  NoisePsd predicted;            // rad^2/s, rad^2/s^3
  NoisePsd predicted_stderr;
  MeasuredNoise realized;
  double z_arw = kNaN, z_drift = kNaN;            // (realized - predicted) / combined SE
  double gain_predicted = kNaN;                   // Q_avg / Q_fuser, predicted
  double gain_realized = kNaN, gain_realized_stderr = kNaN;
  bool worse_than_average = false;
  bool prediction_failed = false;
  Eigen::VectorXd weights;
};

double Arw(double r) { return r >= 0 ? PsdToArwDegPerSqrtH(r) : kNaN; }
double Rrw(double q) { return q >= 0 ? PsdToRrwDegPerHPerSqrtH(q) : kNaN; }
// Standard errors of the square roots by the delta method, in datasheet units.
// Delta method; no SE (NaN, JSON null) for a term at or below zero.
double ArwSe(double r, double se) { return SqrtStderr(r, se, ArwPerSqrtPsdFactor(), SqrtStderrAtZero::kNaN); }
double RrwSe(double q, double se) { return SqrtStderr(q, se, RrwPerSqrtPsdFactor(), SqrtStderrAtZero::kNaN); }

// Standard errors of the predicted c'Rc and c'Qc of fixed weights c from the calibration fit.
// Q: the GLS covariance of vech(Q_d) (joint fit), var = d' Cov d with d = dvech(c'Q_d c) (c_i^2 on the
// diagonal, 2 c_i c_j off it); for OLC this is also the delta-method SE of 1/(1'Q^-1 1) (envelope theorem).
// R: the per-entry standard errors, taken as independent (the fit gives no covariance of R; the R estimate's
// relative SE is ~ 1/sqrt(N) and small next to the held-out one). Both inflated by the adequacy factor.
NoisePsd PredictionStderr(const CalibrationResult& cal, const Eigen::VectorXd& c) {
  NoisePsd se{kNaN, kNaN};
  if (!cal.joint || c.size() != cal.model.num_gyros()) return se;
  const JointFitResult& j = *cal.joint;
  const int g = static_cast<int>(c.size());
  const double T = cal.model.sample_period_s();
  const double infl = cal.adequacy ? cal.adequacy->se_inflation : 1.0;
  if (j.r_d_stderr.rows() == g) {
    double v = 0.0;
    for (int i = 0; i < g; ++i) {
      for (int k = 0; k < g; ++k) v += std::pow(c[i] * c[k] * j.r_d_stderr(i, k), 2);
    }
    se.r_rad2_per_s = infl * std::sqrt(v) * T;
  }
  const Eigen::Index P = static_cast<Eigen::Index>(g) * (g + 1) / 2;
  if (j.standard_errors_available && j.q_d_cov.rows() == P) {
    Eigen::VectorXd d(P);
    for (int i = 0; i < g; ++i) {
      for (int k = i; k < g; ++k) d[VechIndex(i, k, g)] = (i == k ? 1.0 : 2.0) * c[i] * c[k];
    }
    se.q_rad2_per_s3 = infl * std::sqrt(std::max(d.dot(j.q_d_cov * d), 0.0)) / T;
  }
  return se;
}

double Z(double realized, double se_realized, double predicted, double se_predicted) {
  const double se = std::hypot(se_realized, std::isfinite(se_predicted) ? se_predicted : 0.0);
  return se > 0 ? (realized - predicted) / se : kNaN;
}

std::string Pm(double v, double se, const char* fmt = "%.4g") {
  return FormatNumber(fmt, v) + (std::isfinite(se) ? " ± " + FormatNumber("%.2g", se) : std::string());
}

nlohmann::json NumOrNull(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

GyroRecord SubRecord(const GyroRecord& rec, const SampleSegment& s) {
  GyroRecord r;
  r.sample_period_s = rec.sample_period_s;
  r.gyro_names = rec.gyro_names;
  r.kind = InputKind::kRate;
  r.samples = rec.samples.middleCols(s.begin, s.length());
  return r;
}

std::int64_t TotalLength(const std::vector<SampleSegment>& segs) {
  std::int64_t n = 0;
  for (const auto& s : segs) n += s.length();
  return n;
}

// Overlapping Allan variance of one signal pooled over segments (no cluster straddles a boundary), fitted
// like MeasureNoise with the pooled exact estimator covariance (allan/segmented_allan.h).
StatusOr<MeasuredNoise> MeasurePooled(const Eigen::VectorXd& rate, double T, const std::vector<SampleSegment>& segs,
                                      const std::string& taus, AdevSeries* adev) {
  GyroRecord one;
  one.sample_period_s = T;
  one.gyro_names = {"fused"};
  one.samples = rate.transpose();
  VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> m,
                         MakeSegmentScales(taus, SegmentLengths(segs), AllanEstimator::kOverlapping));
  VGYRO_ASSIGN_OR_RETURN(const AllanCovarianceSet set,
                         ComputeSegmentedAllanCovariance(one, segs, AllanEstimator::kOverlapping, m, false));
  const AllanKernelTable table = KernelTableForSet(set);
  VGYRO_ASSIGN_OR_RETURN(const MeasuredNoise out, FitWhiteAndRandomWalk(set, table));
  if (adev != nullptr) {
    for (size_t k = 0; k < set.num_scales(); ++k) {
      adev->tau_s.push_back(set.tau_s(k));
      adev->adev_rad_s.push_back(std::sqrt(std::max(set.ac[k](0, 0), 0.0)));
    }
  }
  return out;
}

// The held-out part made of several segments: the static fusers (their weights), each output analysed pooled
// over the segments. The Kalman filter is left out (its state would run across the segments; a note says so).
StatusOr<ComparisonReport> CompareFusersPooled(const GyroRecord& rec, const std::vector<SampleSegment>& segs,
                                               const ArrayNoiseModel& model, const CompareOptions& co) {
  ComparisonReport rep;
  rep.gyro_names = rec.gyro_names;
  rep.sample_period_s = rec.sample_period_s;
  rep.num_samples = TotalLength(segs);
  auto rb = model.ArwBound();
  auto qb = model.DriftBound();
  rep.bounds = {rb.ok() ? *rb : kNaN, qb.ok() ? *qb : kNaN};
  for (int i = 0; i < rec.num_gyros(); ++i) {
    AdevSeries s;
    s.label = rec.gyro_names[static_cast<size_t>(i)];
    auto m = MeasurePooled(rec.samples.row(i).transpose(), rec.sample_period_s, segs, co.taus, &s);
    if (m.ok()) rep.gyro_adev.push_back(std::move(s));
  }
  for (FuserKind kind : co.kinds) {
    if (kind == FuserKind::kKalman) {
      rep.notes.push_back("kalman: not run on a held-out part of several segments (its state would carry across them)");
      continue;
    }
    FuserOptions fo = co.fuser;
    fo.kind = kind;
    auto fuser = MakeFuser(fo, model);
    if (!fuser.ok()) {
      rep.notes.push_back(std::string(FuserKindName(kind)) + " skipped: " + fuser.status().message());
      continue;
    }
    const Fuser& f = **fuser;
    FuserComparison c;
    c.name = f.name();
    c.description = f.Describe();
    c.weights = f.weights();
    c.predicted = {f.Predicted().arw_psd_rad2_per_s, f.Predicted().rrw_psd_rad2_per_s3};
    c.adev.label = c.name;
    const Eigen::VectorXd fused = rec.samples.transpose() * c.weights;
    VGYRO_ASSIGN_OR_RETURN(c.measured, MeasurePooled(fused, rec.sample_period_s, segs, co.taus, &c.adev));
    if (!c.measured.q_identified) {
      rep.notes.push_back(c.name + ": the held-out segments are too short to identify its rate random walk");
    }
    rep.fusers.push_back(std::move(c));
  }
  if (rep.fusers.empty()) return FailedPreconditionError("no fuser could be built from the model");
  return rep;
}

nlohmann::json SegmentsJson(const std::vector<SampleSegment>& segs) {
  nlohmann::json j = nlohmann::json::array();
  for (const auto& s : segs) j.push_back({s.begin, s.end});
  return j;
}

Status RunValidate(const ValidateArgs& a) {
  const bool progress = !a.quiet;
  VGYRO_ASSIGN_OR_RETURN(ReadOptions ro, ToReadOptions(a.in));
  VGYRO_RETURN_IF_ERROR(AdjustReadOptions(a.real, &ro));
  Progress::Stage("reading " + (a.input == "-" ? std::string("<stdin>") : a.input), progress);
  TimingReport timing;
  VGYRO_ASSIGN_OR_RETURN(GyroRecord read, ReadRecord(a.input, ro, &timing));
  if (progress || timing.gaps > 0 || timing.rate_changes > 0) {
    std::cerr << "vgyro validate: " << (progress ? "" : "warning: ") << a.input << ": " << timing.Summary() << "\n";
  }
  VGYRO_RETURN_IF_ERROR(read.Validate());
  if (read.kind == InputKind::kAngle) read = read.AsRate();
  // The step after reading of `vgyro calibrate` (mapping, scaling, saturation), the segments (the whole record
  // split at gaps and saturated epochs without --segments) and its not-static check (exit 4).
  VGYRO_ASSIGN_OR_RETURN(PreparedRecord prep, PrepareRecord(std::move(read), a.real, RateUnitToRadPerS(ro.rate_unit)));
  VGYRO_ASSIGN_OR_RETURN(const SegmentFinding found, FindSegments(prep, a.real));
  VGYRO_RETURN_IF_ERROR(CheckStatic(found, prep, a.real));
  GyroRecord rec = std::move(prep.gyro);
  for (Eigen::Index k = 0; k < rec.num_epochs(); ++k) {
    if (!rec.samples.col(k).allFinite()) rec.samples.col(k).setZero();  // saturated: in no segment
  }
  const Eigen::VectorXd times = EpochTimes(rec);
  rec.time_s.resize(0);
  if (!a.real.segments_out.empty()) {
    VGYRO_RETURN_IF_ERROR(
        WriteSegmentFile(a.real.segments_out, found.segments, EpochTimeAxis(times, rec.sample_period_s), rec.sample_period_s));
  }
  // The split. One segment (a contiguous record): its first (1 - F) calibrates, the rest is held out. Several
  // segments: the leading segments up to (1 - F) of the static epochs calibrate (at least one), the others are
  // held out (at least one).
  std::vector<SampleSegment> cal_segs, held_segs;
  const std::vector<SampleSegment>& segs = found.segments;
  if (segs.empty()) return OutOfRangeError(a.input + ": no static segment to calibrate on or hold out");
  const bool by_segments = segs.size() >= 2;
  if (!by_segments) {
    const SampleSegment whole = segs.front();
    const std::int64_t n_first =
        static_cast<std::int64_t>(std::floor((1.0 - a.holdout) * static_cast<double>(whole.length())));
    cal_segs.push_back({whole.begin, whole.begin + n_first});
    held_segs.push_back({whole.begin + n_first, whole.end});
  } else {
    const double want = (1.0 - a.holdout) * static_cast<double>(TotalLength(segs));
    std::int64_t cum = 0;
    size_t k = 0;
    while (k + 1 < segs.size() && (k == 0 || static_cast<double>(cum) < want)) cum += segs[k++].length();
    cal_segs.assign(segs.begin(), segs.begin() + static_cast<std::ptrdiff_t>(k));
    held_segs.assign(segs.begin() + static_cast<std::ptrdiff_t>(k), segs.end());
  }
  const std::int64_t n_cal = TotalLength(cal_segs), n_held = TotalLength(held_segs);
  const std::int64_t N = n_cal + n_held;
  if (n_cal < kMinPartEpochs || n_held < kMinPartEpochs) {
    return OutOfRangeError(a.input + ": " + std::to_string(N) + " static epochs; --holdout " + FormatNumber("%g", a.holdout) +
                           " leaves " + std::to_string(n_cal) + " calibration and " + std::to_string(n_held) +
                           " held-out epochs, both need at least " + std::to_string(kMinPartEpochs) +
                           " (and the calibration enough to identify the rate random walk)");
  }
  CalibrationOptions opt;
  opt.joint.full_r = a.full_r;
  opt.require_identified_q = !a.allow_unidentified;
  if (progress) opt.progress = [](const std::string& s) { std::cerr << "vgyro validate: " << s << "\n"; };
  Progress::Stage("calibrating on " + std::to_string(n_cal) + " epochs in " + std::to_string(cal_segs.size()) +
                      " segment(s)", progress);
  VGYRO_ASSIGN_OR_RETURN(const CalibrationResult cal, cal_segs.size() == 1
                                                          ? CalibrateRecord(SubRecord(rec, cal_segs[0]), opt)
                                                          : CalibrateSegmentedRecord(rec, cal_segs, opt));
  // The model guard of fuse/compare: a misfit (or unidentified RRW) promise is refused unless allowed.
  const bool allow = a.allow_misfit || (a.allow_unidentified && !cal.model.fit_info().adequacy.misfit());
  VGYRO_RETURN_IF_ERROR(
      CheckModelForFusion(cal.model, a.input + " (calibration part)", allow, "vgyro validate",
                          a.allow_misfit ? "--allow-misfit" : "--allow-unidentified"));
  if (!a.skip_noise_check) {
    Eigen::MatrixXd held(rec.num_gyros(), n_held);
    Eigen::Index at = 0;
    for (const auto& sg : held_segs) {
      held.middleCols(at, sg.length()) = rec.samples.middleCols(sg.begin, sg.length());
      at += sg.length();
    }
    VGYRO_RETURN_IF_ERROR(CheckNoiseLevel(held, cal.model, a.input + " (held-out part)"));
  }

  CompareOptions co;
  co.progress = progress;
  co.taus = a.taus;
  VGYRO_ASSIGN_OR_RETURN(ComparisonReport rep, held_segs.size() == 1
                                                    ? CompareFusers(SubRecord(rec, held_segs[0]), cal.model, nullptr, co)
                                                    : CompareFusersPooled(rec, held_segs, cal.model, co));
  rep.model_override = ModelOverrideFlag(cal.model);

  std::vector<ValidationRow> rows;
  for (const FuserComparison& f : rep.fusers) {
    ValidationRow r;
    r.name = f.name;
    r.has_prediction = true;
    r.predicted = f.predicted;
    r.weights = f.weights;
    r.predicted_stderr = PredictionStderr(cal, f.weights);
    r.realized = f.measured;
    rows.push_back(std::move(r));
  }

  // Empirical baseline: the measured Allan covariance of the calibration part at the target scale.
  const AllanCovarianceSet& set = cal.acov;
  size_t k_star = set.num_scales() - 1;
  if (a.target_tau_s > 0.0) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t k = 0; k < set.num_scales(); ++k) {
      const double d = std::abs(std::log(set.tau_s(k) / a.target_tau_s));
      if (d < best) {
        best = d;
        k_star = k;
      }
    }
  }
  const int g = rec.num_gyros();
  std::vector<std::string> notes = rep.notes;
  {
    const Eigen::MatrixXd ac = 0.5 * (set.ac[k_star] + set.ac[k_star].transpose());
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(ac);
    Eigen::VectorXd c = ldlt.solve(Eigen::VectorXd::Ones(g));
    bool ok = ldlt.info() == Eigen::Success && ldlt.isPositive() && c.allFinite() && c.sum() > 0.0;
    if (ok) {
      c /= c.sum();
      const Eigen::VectorXd fused = rec.samples.transpose() * c;
      StatusOr<MeasuredNoise> meas = MeasuredNoise{};
      if (held_segs.size() == 1) {
        const SampleSegment& h = held_segs[0];
        VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> m,
                               MakeScales(a.taus, h.length(), AllanEstimator::kOverlapping));
        const AllanKernelTable table = ComputeKernelTable(AllanEstimator::kOverlapping, h.length(), m);
        meas = MeasureNoise(fused.segment(h.begin, h.length()), rec.sample_period_s, m, table, nullptr);
      } else {
        meas = MeasurePooled(fused, rec.sample_period_s, held_segs, a.taus, nullptr);
      }
      if (meas.ok()) {
        ValidationRow r;
        r.name = "svo";
        r.weights = c;
        r.realized = *meas;
        rows.push_back(std::move(r));
        notes.push_back("svo: empirical baseline, weights minimizing the calibration part's measured Allan covariance at "
                        "tau " + FormatNumber("%.4g", set.tau_s(k_star)) + " s (no model, so no prediction)");
      } else {
        ok = false;
      }
    }
    if (!ok) notes.push_back("svo: no empirical baseline (the measured Allan covariance at the target scale is not positive definite)");
  }

  // Gains, z scores, flags.
  const int ia = rep.Find("average");
  const ValidationRow* avg = ia >= 0 ? &rows[static_cast<size_t>(ia)] : nullptr;
  std::vector<std::string> warnings;
  for (ValidationRow& r : rows) {
    const MeasuredNoise& m = r.realized;
    if (r.has_prediction) {
      r.z_arw = Z(m.r_rad2_per_s, m.r_stderr_rad2_per_s, r.predicted.r_rad2_per_s, r.predicted_stderr.r_rad2_per_s);
      if (m.q_identified) {
        r.z_drift = Z(m.q_rad2_per_s3, m.q_stderr_rad2_per_s3, r.predicted.q_rad2_per_s3, r.predicted_stderr.q_rad2_per_s3);
      }
      r.prediction_failed = (std::isfinite(r.z_arw) && std::abs(r.z_arw) > kPredictionZ) ||
                            (std::isfinite(r.z_drift) && std::abs(r.z_drift) > kPredictionZ);
      if (avg != nullptr && r.predicted.q_rad2_per_s3 > 0) {
        r.gain_predicted = avg->predicted.q_rad2_per_s3 / r.predicted.q_rad2_per_s3;
      }
    }
    if (avg == nullptr || !avg->realized.q_identified || !(avg->realized.q_rad2_per_s3 > 0)) continue;
    const double qa = avg->realized.q_rad2_per_s3, sa = avg->realized.q_stderr_rad2_per_s3;
    if (m.q_identified && m.q_rad2_per_s3 > 0) {
      r.gain_realized = qa / m.q_rad2_per_s3;
      // Delta method, the two estimates taken as independent. They come from the same held-out samples and
      // are positively correlated, so this overstates the SE of the ratio (conservative).
      r.gain_realized_stderr = r.gain_realized * std::hypot(sa / qa, m.q_stderr_rad2_per_s3 / m.q_rad2_per_s3);
    }
    if (&r != avg && m.q_identified && m.q_rad2_per_s3 - qa > kWorseSigma * std::hypot(m.q_stderr_rad2_per_s3, sa)) {
      r.worse_than_average = true;
      warnings.push_back("fuser '" + r.name + "' drifts more than the plain average on the held-out part: RRW " +
                         Pm(Rrw(m.q_rad2_per_s3), RrwSe(m.q_rad2_per_s3, m.q_stderr_rad2_per_s3)) + " vs " +
                         Pm(Rrw(qa), RrwSe(qa, sa)) + " deg/h/sqrt(h), beyond " + FormatNumber("%g", kWorseSigma) +
                         " combined standard errors" +
                         (std::isfinite(r.gain_predicted)
                              ? std::string(r.gain_predicted < 1.0 ? " (as predicted: drift gain " : " (predicted drift gain ") +
                                    FormatNumber("%.3g", r.gain_predicted) + ")"
                              : std::string()));
    }
  }
  for (const ValidationRow& r : rows) {
    if (r.prediction_failed) {
      warnings.push_back("fuser '" + r.name + "': prediction failed on the held-out part (z ARW " +
                         FormatNumber("%.2f", r.z_arw) + ", z drift " + FormatNumber("%.2f", r.z_drift) + ", |z| > " +
                         FormatNumber("%g", kPredictionZ) + ")");
    }
  }
  if (!rep.model_override.empty()) {
    warnings.push_back("the calibration-part model is used despite: " + rep.model_override + " (" +
                       ModelOverrideReason(cal.model) + ")");
  }

  // Table.
  const TableRow header = {"fuser",      "ARW pred",        "ARW held-out",     "z",
                           "RRW pred",   "RRW held-out",    "z",                "drift gain pred",
                           "drift gain held-out", "flags"};
  std::vector<TableRow> table;
  for (const ValidationRow& r : rows) {
    const MeasuredNoise& m = r.realized;
    std::string flags;
    if (r.worse_than_average) flags += "worse-than-average";
    if (r.prediction_failed) flags += std::string(flags.empty() ? "" : ",") + "prediction-failed";
    table.push_back({r.name,
                     r.has_prediction ? Pm(Arw(r.predicted.r_rad2_per_s),
                                           ArwSe(r.predicted.r_rad2_per_s, r.predicted_stderr.r_rad2_per_s))
                                      : "n/a",
                     Pm(Arw(m.r_rad2_per_s), ArwSe(m.r_rad2_per_s, m.r_stderr_rad2_per_s)), FormatNumber("%.2f", r.z_arw),
                     r.has_prediction ? Pm(Rrw(r.predicted.q_rad2_per_s3),
                                           RrwSe(r.predicted.q_rad2_per_s3, r.predicted_stderr.q_rad2_per_s3))
                                      : "n/a",
                     m.q_identified ? Pm(Rrw(m.q_rad2_per_s3), RrwSe(m.q_rad2_per_s3, m.q_stderr_rad2_per_s3))
                                    : "< " + FormatNumber("%.3g", Rrw(m.q_upper_bound_rad2_per_s3)) + " (not identified)",
                     FormatNumber("%.2f", r.z_drift), FormatNumber("%.3g", r.gain_predicted),
                     Pm(r.gain_realized, r.gain_realized_stderr, "%.3g"), flags.empty() ? "ok" : flags});
  }
  const std::string split =
      by_segments ? "calibrated on the first " + std::to_string(cal_segs.size()) + " of " + std::to_string(segs.size()) +
                        " segments (" + std::to_string(n_cal) + " epochs), fused the other " +
                        std::to_string(held_segs.size()) + " (" + std::to_string(n_held) + " epochs, analysed pooled)"
                  : "calibrated on the first " + std::to_string(n_cal) + " epochs, fused the held-out last " +
                        std::to_string(n_held);
  const std::string head = "vgyro validate: " + a.input + ": " + split + " (--holdout " + FormatNumber("%g", a.holdout) +
                           "), " + std::to_string(g) + " gyros at " + FormatNumber("%g", 1.0 / rec.sample_period_s) +
                           " Hz";
  const std::string units =
      "ARW in deg/sqrt(h), RRW in deg/h/sqrt(h), ± one standard error; z = (held-out - predicted) / combined SE; "
      "drift gain = Q_average / Q_fuser";
  std::ostream& out = a.json == "-" ? std::cerr : std::cout;
  out << head << "\n" << units << "\n\n" << AlignTable(header, table);
  for (const auto& n : notes) out << "note: " << n << "\n";
  for (const auto& w : warnings) std::cerr << "vgyro validate: warning: " << w << "\n";

  if (!a.json.empty()) {
    nlohmann::json j;
    j["format"] = "vgyro-validation";
    j["input"] = a.input;
    j["holdout_fraction"] = a.holdout;
    j["calibration_epochs"] = n_cal;
    j["held_out_epochs"] = n_held;
    j["split"] = by_segments ? "segments" : "fraction";
    j["calibration_segments"] = SegmentsJson(cal_segs);  // [begin, end) epochs
    j["held_out_segments"] = SegmentsJson(held_segs);
    j["sample_period_s"] = rec.sample_period_s;
    j["gyro_names"] = rec.gyro_names;
    j["model_override"] = rep.model_override;
    j["adequacy_verdict"] = cal.adequacy ? cal.adequacy->verdict() : "not assessed";
    j["prediction_z_threshold"] = kPredictionZ;
    j["worse_than_average_sigma"] = kWorseSigma;
    nlohmann::json fs = nlohmann::json::array();
    for (const ValidationRow& r : rows) {
      const MeasuredNoise& m = r.realized;
      nlohmann::json f;
      f["name"] = r.name;
      f["weights"] = std::vector<double>(r.weights.data(), r.weights.data() + r.weights.size());
      if (r.has_prediction) {
        f["predicted"] = {{"R_rad2_per_s", r.predicted.r_rad2_per_s},
                          {"R_stderr_rad2_per_s", NumOrNull(r.predicted_stderr.r_rad2_per_s)},
                          {"Q_rad2_per_s3", r.predicted.q_rad2_per_s3},
                          {"Q_stderr_rad2_per_s3", NumOrNull(r.predicted_stderr.q_rad2_per_s3)},
                          {"arw_deg_per_sqrt_h", NumOrNull(Arw(r.predicted.r_rad2_per_s))},
                          {"rrw_deg_per_h_per_sqrt_h", NumOrNull(Rrw(r.predicted.q_rad2_per_s3))}};
      } else {
        f["predicted"] = nullptr;
      }
      f["realized"] = {{"R_rad2_per_s", m.r_rad2_per_s},
                       {"R_stderr_rad2_per_s", m.r_stderr_rad2_per_s},
                       {"Q_rad2_per_s3", m.q_rad2_per_s3},
                       {"Q_stderr_rad2_per_s3", m.q_stderr_rad2_per_s3},
                       {"q_identified", m.q_identified},
                       {"Q_upper_bound_rad2_per_s3", NumOrNull(m.q_identified ? kNaN : m.q_upper_bound_rad2_per_s3)},
                       {"arw_deg_per_sqrt_h", NumOrNull(Arw(m.r_rad2_per_s))},
                       {"arw_stderr_deg_per_sqrt_h", NumOrNull(ArwSe(m.r_rad2_per_s, m.r_stderr_rad2_per_s))},
                       {"rrw_deg_per_h_per_sqrt_h", NumOrNull(m.q_identified ? Rrw(m.q_rad2_per_s3) : kNaN)},
                       {"rrw_stderr_deg_per_h_per_sqrt_h",
                        NumOrNull(m.q_identified ? RrwSe(m.q_rad2_per_s3, m.q_stderr_rad2_per_s3) : kNaN)}};
      f["z_arw"] = NumOrNull(r.z_arw);
      f["z_drift"] = NumOrNull(r.z_drift);
      f["drift_gain_predicted"] = NumOrNull(r.gain_predicted);
      f["drift_gain_realized"] = NumOrNull(r.gain_realized);
      f["drift_gain_realized_stderr"] = NumOrNull(r.gain_realized_stderr);
      f["worse_than_average"] = r.worse_than_average;
      f["prediction_failed"] = r.prediction_failed;
      fs.push_back(std::move(f));
    }
    j["fusers"] = std::move(fs);
    j["notes"] = notes;
    j["warnings"] = warnings;
    VGYRO_RETURN_IF_ERROR(WriteTextFile(a.json, j.dump(2) + "\n"));
  }
  if (!a.report.empty()) {
    std::string body = head.substr(std::string("vgyro validate: ").size()) + ".\n\n" + units + ".\n\n" +
                       MarkdownTable(header, table);
    if (!notes.empty()) {
      body += "\n## Notes\n\n";
      for (const auto& n : notes) body += "- " + n + "\n";
    }
    if (!warnings.empty()) {
      body += "\n## Warnings\n\n";
      for (const auto& w : warnings) body += "- " + w + "\n";
    }
    body += "\n## Model calibrated on the first part\n\n" + ModelMarkdown(cal.model);
    VGYRO_RETURN_IF_ERROR(WriteReport(a.report, "vgyro validate", body,
                                      ComparisonPlot(rep, cal.model,
                                                     "Held-out part: measured ADEV vs the calibration's prediction")));
    Progress::Stage("report written to " + a.report + "/report.md", progress);
  }
  return OkStatus();
}

}  // namespace

void RegisterValidate(CLI::App& app, int* result) {
  auto args = std::make_shared<ValidateArgs>();
  CLI::App* sub = app.add_subcommand(
      "validate",
      "Check the promised gain on held-out data: calibrate on the first part of the record, fuse the rest with every "
      "fuser and an empirical (Allan-covariance-minimizing) baseline, report realized ARW/RRW against predicted");
  sub->add_option("input", args->input, "record (static, or static segments with --segments; CSV, binary with .json sidecar, .gz; - = stdin)")
      ->required();
  sub->add_option("--holdout", args->holdout,
                  "fraction held out: the end of a contiguous record, or the last segments (whole) with --segments")
      ->check(CLI::Range(0.05, 0.95))
      ->capture_default_str();
  sub->add_option("--target-tau", args->target_tau_s,
                  "scale of the empirical baseline's Allan covariance, s (default: the longest calibration scale)")
      ->check(FinitePositive);
  sub->add_option("--taus", args->taus, "Allan scales of the analysis of the held-out fused outputs")
      ->capture_default_str();
  sub->add_option("--json", args->json, "write the validation JSON here (- = stdout; the table then goes to stderr)");
  sub->add_option("--report", args->report, "write a report (report.md, Allan plot SVG + PNG) into this directory");
  sub->add_flag("--full-r", args->full_r, "fit a full white-noise matrix");
  sub->add_flag("--allow-unidentified", args->allow_unidentified,
                "go on when the calibration part does not identify the rate random walk (default: exit 4)");
  sub->add_flag("--allow-misfit", args->allow_misfit,
                "go on when the calibration part's fit is a misfit (default: exit 4; the outputs carry the flag)");
  sub->add_flag("--skip-noise-check", args->skip_noise_check,
                "do not compare the held-out part's white-noise level with the calibration's (> 10x off is an error)");
  AddInputOptions(sub, &args->in);
  AddRealRecordOptions(sub, &args->real);
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args, result]() {
    std::vector<NamedPath> outs = {{"--json", args->json}, {"--segments-out", args->real.segments_out}};
    if (!args->report.empty()) {
      for (const char* f : {"report.md", "allan.svg", "allan.png"}) {
        outs.push_back({"--report", (std::filesystem::path(args->report) / f).string()});
      }
    }
    std::vector<NamedPath> ins = {{"input", args->input}};
    if (args->real.segments != "auto") ins.push_back({"--segments", args->real.segments});
    if (Status c = CheckDistinctPaths(ins, outs); !c.ok()) {
      std::cerr << "vgyro validate: error: " << c.message() << "\n";
      *result = kExitUsage;
      return;
    }
    {
      // Malformed --map, --map with --columns, an unknown --rate-unit: usage errors (exit 2), as in calibrate.
      auto ro = ToReadOptions(args->in);
      const Status adj = ro.ok() ? AdjustReadOptions(args->real, &*ro) : ro.status();
      if (!adj.ok()) {
        std::cerr << "vgyro validate: error: " << adj.message() << "\n";
        *result = kExitUsage;
        return;
      }
    }
    const Status s = RunValidate(*args);
    *result = s.ok() ? kExitOk : ReportError(s);
  });
}

}  // namespace vgyro::tools
