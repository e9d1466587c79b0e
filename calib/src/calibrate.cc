#include "vgyro/calib/calibrate.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <sstream>

#include "vgyro/calib/allan.h"
#include "calibrate_internal.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/core/units.h"

namespace vgyro {
namespace {

std::string GyroName(const AllanCovarianceSet& set, int i) {
  return GyroNameOr(set.gyro_names, i);
}

void Progress(const CalibrationOptions& options, const std::string& text) {
  if (options.progress) options.progress(text);
}

std::string EntryName(const char* matrix, int i, int j) {
  return std::string(matrix) + "[" + std::to_string(i) + "][" + std::to_string(j) + "]";
}

}  // namespace

StatusOr<CalibrationMethod> ParseCalibrationMethod(const std::string& text) {
  if (text == "paper") return CalibrationMethod::kPaper;
  if (text == "joint") return CalibrationMethod::kJoint;
  if (text == "whittle") return CalibrationMethod::kWhittle;
  return InvalidArgumentError("unknown calibration method '" + text + "' (expected paper, joint or whittle)");
}

const char* CalibrationMethodName(CalibrationMethod method) {
  return method == CalibrationMethod::kPaper ? "paper" : method == CalibrationMethod::kWhittle ? "whittle" : "joint";
}

Status CalibrationOptions::Validate() const {
  if (taus.empty()) return InvalidArgumentError("calibration: empty scale spec (taus)");
  VGYRO_RETURN_IF_ERROR(paper.Validate());
  VGYRO_RETURN_IF_ERROR(whittle.Validate());
  return joint.Validate();
}

namespace {

// CalibrateRecord and CalibrateRecordConsuming (consume == &record: its storage is given to the Allan
// statistics). Everything that reads the samples (the scale screen's periodograms and autocovariances) runs
// before the Allan statistics; `record` is not read after them.
StatusOr<CalibrationResult> CalibrateRecordImpl(const GyroRecord& record, GyroRecord* consume,
                                                const CalibrationOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  VGYRO_RETURN_IF_ERROR(record.Validate());
  if (options.method == CalibrationMethod::kWhittle) return calib_internal::CalibrateRecordWhittle(record, consume, options);
  const AllanEstimator estimator =
      options.estimator.value_or(options.method == CalibrationMethod::kPaper ? AllanEstimator::kNonOverlapping
                                                                              : AllanEstimator::kOverlapping);
  const std::int64_t n_rate =
      static_cast<std::int64_t>(record.num_epochs()) - (record.kind == InputKind::kAngle ? 1 : 0);
  VGYRO_ASSIGN_OR_RETURN(std::vector<std::int64_t> m, MakeScales(options.taus, n_rate, estimator));
  {
    std::ostringstream os;
    os << "Allan covariances: " << record.num_gyros() << " gyros, N = " << n_rate << ", " << m.size() << " scales ("
       << AllanEstimatorName(estimator) << ")";
    Progress(options, os.str());
  }
  const bool screen = options.screen_scales.value_or(options.method == CalibrationMethod::kJoint);
  // The screen's record statistics first (its error, if any, is reported after the Allan statistics', as when
  // the screen ran after them).
  std::optional<StatusOr<ScaleScreenRecordStats>> screen_stats;
  if (screen) screen_stats = ScreenRecordStats(record, options.screen);
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, consume != nullptr
                                                     ? ComputeAllanCovarianceConsuming(consume, estimator, m, true)
                                                     : ComputeAllanCovariance(record, estimator, m, true));
  if (!screen) return CalibrateAllanSet(set, options);
  Progress(options, "scale screen (spectral lines, short-tau coloured noise)");
  if (!screen_stats->ok()) return screen_stats->status();
  VGYRO_ASSIGN_OR_RETURN(ScaleScreen sc, ScreenScales(**screen_stats, set, options.screen));
  screen_stats.reset();
  return calib_internal::CalibrateScreenedSet(set, std::move(sc), options);
}

}  // namespace

namespace calib_internal {

StatusOr<CalibrationResult> CalibrateScreenedSet(const AllanCovarianceSet& set, ScaleScreen sc,
                                                 const CalibrationOptions& options) {
  const size_t min_kept = options.joint.extra_terms ? 6 : 4;
  std::vector<std::string> screen_notes;
  std::vector<double> ex_tau;
  std::vector<std::string> ex_why;
  // The set the fit uses under a screen, with its notes.
  int kept_biased = 0;  // scales the screen found biased but kept (too few would remain)
  auto apply_screen = [&](const ScaleScreen& s) {
    screen_notes.clear();
    kept_biased = 0;
    ex_tau.clear();
    ex_why.clear();
    const size_t kept = set.num_scales() - static_cast<size_t>(s.num_excluded());
    AllanCovarianceSet used = set;
    if (s.num_excluded() > 0 && kept >= min_kept) {
      used = DropScales(set, s.excluded);
      for (size_t k = 0; k < set.num_scales(); ++k) {
        if (!s.excluded[k]) continue;
        ex_tau.push_back(set.tau_s(k));
        ex_why.push_back(s.reasons[k]);
      }
      std::ostringstream os;
      os.precision(4);
      os << "left out " << ex_tau.size() << " of " << set.num_scales() << " scales (tau = " << ex_tau.front() << " .. "
         << ex_tau.back() << " s) biased by: " << s.reasons[static_cast<size_t>(
                std::find(s.excluded.begin(), s.excluded.end(), true) - s.excluded.begin())];
      screen_notes.push_back(os.str());
    } else if (s.num_excluded() > 0) {
      kept_biased = s.num_excluded();
      std::ostringstream os;
      os << s.num_excluded() << " of " << set.num_scales()
         << " scales are biased by lines or coloured noise, but too few would remain: all kept (" << s.reasons[0] << ")";
      screen_notes.push_back(os.str());
    }
    for (const SpectralLine& l : s.lines) {
      std::ostringstream os;
      os.precision(4);
      os << "spectral line on " << GyroNameOr(set.gyro_names, l.gyro)
         << " at " << l.frequency_hz << " Hz, " << l.peak_ratio << "x the broadband level, amplitude "
         << std::sqrt(2.0 * l.power_rad2_per_s2) << " rad/s";
      screen_notes.push_back(os.str());
    }
    return used;
  };
  // With extra terms the first fit leaves out only the spectral lines' scales: the colour rule is
  // applied after it, with the fitted terms' share of the first-difference autocovariance subtracted
  // (below). A flicker floor correlates the differences at every lag, and leaving out the short scales
  // it "colours" would take away what separates the white noise from the floor.
  const bool terms_first = options.method == CalibrationMethod::kJoint && options.joint.extra_terms &&
                           sc.num_excluded() > static_cast<int>(std::count(sc.excluded_by_lines.begin(),
                                                                           sc.excluded_by_lines.end(), true));
  ScaleScreen first = sc;
  if (terms_first) {
    first.excluded = sc.excluded_by_lines;
    first.reasons = sc.line_reasons;
  }
  AllanCovarianceSet used = apply_screen(first);
  VGYRO_ASSIGN_OR_RETURN(CalibrationResult out, CalibrateAllanSet(used, options));
  if (terms_first) sc = std::move(first);
  // Long-memory terms (flicker, a slow Gauss-Markov process, quantization) correlate the first
  // differences at many lags, and the colour rule, which assumes short memory, reads that as short-tau
  // colour. Once the fit has selected such terms, the screen is repeated with their autocovariance
  // subtracted (RescreenWithTerms) and the fit redone on the scales it then keeps, until the set is
  // stable (at most 3 rounds).
  const int colour_excluded = sc.num_excluded() - static_cast<int>(std::count(
                                  sc.excluded_by_lines.begin(), sc.excluded_by_lines.end(), true));
  if (options.method == CalibrationMethod::kJoint && (colour_excluded > 0 || terms_first)) {
    std::vector<std::string> rescreen_notes;
    for (int round = 0; round < 3; ++round) {
      std::vector<ExtraNoiseTerms> terms = out.model.extra_terms();
      bool any = false;
      for (const ExtraNoiseTerms& t : terms) any = any || t.any();
      if (!any && !terms_first) break;
      if (!any) terms.clear();  // no term selected: the colour rule as it is
      VGYRO_ASSIGN_OR_RETURN(ScaleScreen again, RescreenWithTerms(sc, set, terms, options.screen));
      if (again.excluded == sc.excluded) break;
      const int before = sc.num_excluded();
      const std::vector<std::string> kept_notes = screen_notes;
      const std::vector<double> kept_tau = ex_tau;
      const std::vector<std::string> kept_why = ex_why;
      const int kept_kb = kept_biased;
      AllanCovarianceSet used2 = apply_screen(again);
      StatusOr<CalibrationResult> refit = CalibrateAllanSet(used2, options);
      if (!refit.ok()) {
        // Keep the fit of the previous screen, and say why the repeated one was not used.
        screen_notes = kept_notes;
        ex_tau = kept_tau;
        ex_why = kept_why;
        kept_biased = kept_kb;
        rescreen_notes.push_back("scale screen repeated with the fitted extra terms subtracted, but the fit on its " +
                                 std::to_string(again.num_excluded()) + " left-out scales failed (" +
                                 refit.status().message() + "): the previous screen's fit is kept");
        break;
      }
      std::ostringstream os;
      if (any) {
        os << "scale screen (colour rule) applied after the fit with the fitted extra terms' first-difference "
              "autocovariance subtracted (they are long-memory or coloured noise the fit models): ";
      } else {
        os << "scale screen (colour rule) applied after the fit with extra terms; no term was selected, so nothing "
              "was subtracted: ";
      }
      os << again.num_excluded() << " scales left out instead of " << before << ", fit redone";
      rescreen_notes.push_back(os.str());
      sc = std::move(again);
      out = std::move(refit).value();
    }
    screen_notes.insert(screen_notes.end(), rescreen_notes.begin(), rescreen_notes.end());
  }
  out.screen = std::move(sc);
  if (kept_biased > 0 && out.screen) {
    // The gyros whose own lines or colour biased the kept scales: their ARW carries that bias.
    for (size_t i = 0; i < out.gyros.size(); ++i) {
      std::ostringstream why;
      why.precision(4);
      for (const SpectralLine& l : out.screen->lines) {
        if (l.gyro == static_cast<int>(i)) why << (why.tellp() > 0 ? ", " : "") << "a line at " << l.frequency_hz << " Hz";
      }
      if (i < out.screen->colour.size() && out.screen->colour[i].largest_lag > 0) {
        why << (why.tellp() > 0 ? ", " : "") << "coloured noise to lag " << out.screen->colour[i].largest_lag;
      }
      if (why.tellp() == 0) continue;
      GyroCalibration& gc = out.gyros[i];
      gc.arw_biased = true;
      gc.arw_bias_reason = "the fit kept " + std::to_string(kept_biased) +
                           " scales the screen found biased (too few would remain) by " + why.str() +
                           ": the ARW carries that bias (compare the broadband level, median ADEV sqrt(tau))";
    }
  }
  out.excluded_tau_s = ex_tau;
  out.excluded_reasons = ex_why;
  out.screen_kept_biased_scales = kept_biased;
  out.notes.insert(out.notes.begin(), screen_notes.begin(), screen_notes.end());
  ModelFitInfo fi = out.model.fit_info();
  fi.adequacy.excluded_tau_s = ex_tau;
  fi.adequacy.excluded_reasons = ex_why;
  fi.adequacy.biased_scales_kept = kept_biased;
  for (GyroIdentification& gi : fi.identified) {
    for (const GyroCalibration& gc : out.gyros) {
      if (gc.name != gi.gyro) continue;
      gi.arw_biased = gc.arw_biased;
      gi.arw_bias_reason = gc.arw_bias_reason;
    }
  }
  fi.notes.insert(fi.notes.begin(), screen_notes.begin(), screen_notes.end());
  out.model.set_fit_info(std::move(fi));
  return out;
}

}  // namespace calib_internal

StatusOr<CalibrationResult> CalibrateRecord(const GyroRecord& record, const CalibrationOptions& options) {
  return CalibrateRecordImpl(record, nullptr, options);
}

StatusOr<CalibrationResult> CalibrateRecordConsuming(GyroRecord* record, const CalibrationOptions& options) {
  if (record == nullptr) return InvalidArgumentError("calibration: no record");
  StatusOr<CalibrationResult> out = CalibrateRecordImpl(*record, record, options);
  record->samples = Eigen::MatrixXd();  // released on every path (also when the Allan step was not reached)
  record->time_s = Eigen::VectorXd();
  return out;
}

StatusOr<CalibrationResult> CalibrateAllanSet(const AllanCovarianceSet& set, const CalibrationOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  if (options.method == CalibrationMethod::kWhittle) {
    return InvalidArgumentError("calibration method whittle needs the record, not Allan statistics");
  }
  if (set.diagonal_only) {
    return InvalidArgumentError("calibration needs the full Allan covariance matrices, the set has variances only");
  }
  const int g = set.num_gyros();
  const double T = set.sample_period_s;
  CalibrationResult out;
  out.acov = set;
  Progress(options, "paper fit (Algorithms 1 and 2)");
  VGYRO_ASSIGN_OR_RETURN(out.paper, FitPaper(set, options.paper));
  out.notes = out.paper.notes;

  Eigen::MatrixXd r_d, q_d, r_se, q_se;
  std::vector<bool> identified(static_cast<size_t>(g), true);
  std::vector<double> q_upper(static_cast<size_t>(g), 0.0);
  if (options.method == CalibrationMethod::kPaper) {
    r_d = out.paper.r_d;
    q_d = out.paper.q_d;
    r_se = Eigen::MatrixXd::Zero(g, g);
    for (int i = 0; i < g; ++i) r_se(i, i) = out.paper.gyros[i].r_d_stderr;
    q_se = out.paper.q_d_stderr;
    for (int i = 0; i < g; ++i) {
      identified[i] = out.paper.gyros[i].q_identified;
      q_upper[i] = out.paper.gyros[i].q_d_upper_bound;
    }
    out.summary.method = "paper";
    out.summary.termination = FitTermination::kConverged;
    out.summary.q_is_psd = out.paper.q_is_psd;
    out.summary.num_residuals = g * (g + 1) / 2 * static_cast<int>(set.m.size());
    out.summary.num_parameters = g + g * (g + 1) / 2;
  } else {
    Progress(options, "joint fit (reweighted Levenberg-Marquardt: Ceres with extra terms, the structured solver without)");
    JointFitOptions jopt = options.joint;
    jopt.paper = options.paper;
    VGYRO_ASSIGN_OR_RETURN(JointFitResult jf, FitJoint(set, jopt, &out.paper));
    r_d = jf.r_d;
    q_d = jf.q_d;
    r_se = jf.r_d_stderr;
    q_se = jf.q_d_stderr;
    identified = jf.q_identified;
    q_upper = jf.q_d_upper_bound;
    out.summary = jf.summary;
    // The joint fit repeats the paper notes that still apply in its own words; keep its notes only.
    out.notes = jf.notes;
    if (!out.paper.q_is_psd) out.notes.push_back("(the paper-mode start was not PSD and was projected onto the PSD cone)");
    if (!options.joint.full_r) {
      const std::string hint = calib_internal::WhiteNoiseCorrelationHint(set, 0.01);
      if (!hint.empty()) out.notes.push_back(hint);
    }
    out.joint = std::move(jf);
    Progress(options, out.summary.BriefReport());
    if (out.summary.termination == FitTermination::kMaxReweightings) {
      std::ostringstream os;
      os.precision(3);
      os << "joint fit: the reweighting stopped at max_reweightings (" << out.summary.reweightings
         << " in all stages) with the model's Allan covariances still changing by " << out.summary.last_relative_change
         << " (relative) per reweighting, above reweight_tolerance; the estimates are those under the last weights";
      out.notes.push_back(os.str());
    }
  }

  std::string adequacy_error;
  // Model adequacy (adequacy.h): the mean the fit produced (joint: the cone point with its extra terms),
  // tested against the exact estimator covariance at that model. Segment-pooled sets too: the covariance is then
  // the pooled one (KernelTableForSet), checked against a Monte Carlo in tests/calib/segmented_adequacy_test.cc.
  {
    const bool joint = out.joint.has_value();
    const Eigen::MatrixXd mean_q = joint ? out.joint->q_d_fit : q_d;
    const std::vector<ExtraNoiseTerms> no_terms;
    if (joint && std::any_of(out.joint->terms.begin(), out.joint->terms.end(),
                             [](const ExtraNoiseTerms& t) { return t.any(); })) {
      Progress(options, "model adequacy: calibrating the covariance with the fitted extra terms on simulated records");
    }
    auto ad = AssessAdequacy(set, r_d, mean_q, joint ? out.joint->terms : no_terms, out.summary.num_parameters,
                             options.adequacy);
    if (ad.ok()) {
      out.adequacy = std::move(*ad);
      // The bound tests the cone point the residuals were formed at. The reported Q (joint: lifted to the
      // posterior mean in directions the record does not resolve) must respect the simultaneous bound.
      for (int i = 0; i < g; ++i) {
        const size_t ii = static_cast<size_t>(i);
        if (!out.adequacy->rrw_exceeds_bound[ii] && q_d(i, i) > out.adequacy->q_d_simultaneous_bound[ii]) {
          out.adequacy->rrw_exceeds_bound[ii] = true;
          out.adequacy->q_d_longest_tau_bound[ii] = out.adequacy->q_d_simultaneous_bound[ii];
        }
      }
      const AdequacyResult& a = *out.adequacy;
      const double f = a.se_inflation;
      if (f > 1.0) {
        r_se *= f;
        q_se *= f;
        std::ostringstream os;
        os.precision(4);
        if (a.adequate) {
          os << "the estimator covariance with the fitted extra terms was calibrated by simulation (c = "
             << a.covariance_scale << " +- " << a.covariance_scale_stderr << ", " << a.covariance_replicates
             << " records): every standard error is multiplied by sqrt(c) = " << f;
        } else {
          os << "the model does not fit the Allan covariances (" << a.Summary(set.gyro_names)
             << "): every standard error is multiplied by "
             << (a.covariance_replicates > 0 ? "sqrt(c chi2/dof) = " : "sqrt(chi2/dof) = ") << f;
        }
        out.notes.push_back(os.str());
      }
      for (int i = 0; i < g; ++i) {
        const double qi = q_d(i, i), se = q_se(i, i);
        if (identified[i] && f > 1.0 && !(qi > 2.0 * se)) {
          identified[i] = false;
          q_upper[i] = std::max(q_upper[i], std::max(qi, 0.0) + 2.0 * se);
          // Said in a note like every other unidentified RRW (the fit's own notes named only the gyros it
          // could not identify before the inflation).
          std::ostringstream os;
          os.precision(4);
          os << "gyro " << GyroName(set, i) << ": rate random walk not identified once the standard errors are "
             << "inflated by " << f << " (fitted Q_d = " << qi << " per sample, 2 inflated standard errors = "
             << 2.0 * se << "); Q_d <= " << q_upper[i] << " per sample (2 sigma)";
          out.notes.push_back(os.str());
        }
        if (a.rrw_exceeds_bound[static_cast<size_t>(i)]) {
          identified[i] = false;
          q_upper[i] = a.q_d_longest_tau_bound[static_cast<size_t>(i)];
          std::ostringstream os;
          os.precision(4);
          os << GyroName(set, i) << ": the fitted RRW "
             << PsdToRrwDegPerHPerSqrtH(RrwPerSampleToPsd(std::max(qi, 0.0), T))
             << " deg/h/sqrt(h) is above what the Allan variances at and beyond their minimum allow ("
             << PsdToRrwDegPerHPerSqrtH(RrwPerSampleToPsd(q_upper[i], T))
             << (q_upper[i] == a.q_d_simultaneous_bound[static_cast<size_t>(i)]
                     ? ", simultaneous 97.5 % bound over those scales"
                     : " at 2 sigma")
             << "): RRW not identified, the bound is reported instead";
          out.notes.push_back(os.str());
        }
      }
    } else {
      out.notes.push_back("model adequacy not assessed: " + ad.status().message());
      adequacy_error = ad.status().message();
    }
  }

  bool any_identified = false;
  for (int i = 0; i < g; ++i) any_identified = any_identified || identified[i];
  if (options.require_identified_q && !any_identified) {
    std::ostringstream os;
    os.precision(3);
    if (out.adequacy && !out.adequacy->adequate) {
      // Not the record's length: the misfit inflates every standard error, and no Q_ii stays above 2 of them.
      os << "no gyro's rate random walk is identified: the model does not fit the Allan covariances (chi2/dof = "
         << out.adequacy->chi2 / std::max(out.adequacy->dof, 1) << "), and with every standard error inflated by "
         << out.adequacy->se_inflation << " no Q_ii exceeds 2 of them";
      for (const std::string& n : out.notes) {
        if (n.rfind("white noise:", 0) == 0) os << "; " << n;
      }
    } else {
      os << "the record is too short to identify rate random walk for any gyro (N = " << set.num_samples
         << " samples, longest tau = " << set.tau_s(set.num_scales() - 1)
         << " s): the Allan variances must turn upward; a record many times longer than tau0 = sqrt(3R/Q) is needed";
    }
    for (int i = 0; i < g; ++i) {
      os << (i == 0 ? "; RRW upper bounds [deg/h/sqrt(h)]: " : ", ") << GyroName(set, i) << " <= "
         << PsdToRrwDegPerHPerSqrtH(RrwPerSampleToPsd(std::max(q_upper[i], 0.0), T));
    }
    return OutOfRangeError(os.str());
  }

  // Extra terms the user asked for by name must be supported by the data (else exit 4, with the evidence).
  if (out.joint && !options.joint.required_terms.empty()) {
    for (ExtraTermFamily f : options.joint.required_terms) {
      const auto& sel = out.joint->term_selection;
      const int id = static_cast<int>(f);
      if (id < static_cast<int>(sel.size()) && sel[static_cast<size_t>(id)].selected) continue;
      std::ostringstream os;
      os.precision(3);
      os << "extra term " << ExtraTermFamilyName(f) << " was asked for but the data do not support it";
      if (id < static_cast<int>(sel.size())) {
        const ExtraTermSelection& ts = sel[static_cast<size_t>(id)];
        if (!ts.candidate) {
          os << ": " << ts.note;
        } else {
          os << " (likelihood ratio " << ts.chi2_improvement << " for " << ts.dof << " parameters, p = " << ts.p_value
             << " > " << options.joint.term_selection_alpha << ")";
        }
      }
      if (options.require_identified_q) return OutOfRangeError(os.str());
      out.notes.push_back(os.str() + "; the model is written without it (allow_unidentified)");
    }
  }

  const Eigen::MatrixXd R = r_d * T, Q = q_d / T;
  StatusOr<ArrayNoiseModel> model = options.method == CalibrationMethod::kPaper
                                        ? ArrayNoiseModel::CreateUnchecked(T, R, Q, set.gyro_names)
                                        : ArrayNoiseModel::Create(T, R, Q, set.gyro_names);
  if (!model.ok()) return model.status().WithPrefix("calibration result: ");
  out.model = std::move(*model);
  if (out.joint && !out.joint->terms.empty()) out.model.set_extra_terms(out.joint->terms);

  // OLC drift.
  auto c = OlcWeights(q_d, options.method == CalibrationMethod::kPaper ? IndefiniteMatrix::kAllow
                                                                        : IndefiniteMatrix::kRefuse);
  if (c.ok()) {
    out.olc_available = true;
    out.olc_weights = *c;
    out.olc_drift_rad2_per_s3 = c->dot(Q * *c);
    if (out.joint) {
      out.olc_drift_stderr_rad2_per_s3 =
          out.joint->olc_drift_d_stderr / T * (out.adequacy ? out.adequacy->se_inflation : 1.0);
      out.predicted_efficiency = out.joint->predicted_efficiency;
      out.record_duration_s = static_cast<double>(set.num_samples) * T;
      // The drift the weights will have, from the covariance of Q inflated as the SEs are.
      const double f = out.adequacy ? out.adequacy->se_inflation : 1.0;
      if (out.joint->q_d_cov.size() > 0) {
        // The efficiency, like the SEs, from the inflated covariance (f = 1 on an adequate fit).
        if (f > 1.0) {
          auto pe = PredictedDriftEfficiency(q_d, out.joint->q_d_cov * (f * f));
          if (pe.ok()) out.predicted_efficiency = *pe;
        }
        const std::string note = PredictedEfficiencyNote(out.predicted_efficiency, out.record_duration_s);
        if (!note.empty()) out.notes.push_back(note);
        auto pd = PredictOlcDrift(q_d, out.joint->q_d_cov * (f * f));
        if (pd.ok()) {
          out.olc_drift_predicted_rad2_per_s3 = pd->predicted / T;
          out.olc_drift_predicted_stderr_rad2_per_s3 = pd->predicted_stderr / T;
        }
      }
    }
    if (!(out.olc_drift_rad2_per_s3 > 0.0)) {
      std::ostringstream os;
      os.precision(4);
      os << "the OLC drift c'Qc = " << out.olc_drift_rad2_per_s3
         << " rad^2/s^3 is not positive: Q is indefinite, its OLC weights are not a minimum";
      out.notes.push_back(os.str());
    }
  } else {
    out.notes.push_back("no OLC weights: " + c.status().message());
  }

  // Per-gyro datasheet figures.
  for (int i = 0; i < g; ++i) {
    GyroCalibration gc;
    gc.name = GyroName(set, i);
    const double Ri = R(i, i), Qi = Q(i, i);
    const double arw_f = ArwPerSqrtPsdFactor(), rrw_f = RrwPerSqrtPsdFactor();
    // A term at or below zero gets SE 0 (its identification and upper bound are reported separately).
    gc.arw_deg_per_sqrt_h = PsdToArwDegPerSqrtH(std::max(Ri, 0.0));
    gc.arw_stderr_deg_per_sqrt_h = SqrtStderr(Ri, r_se(i, i) * T, arw_f, SqrtStderrAtZero::kZero);
    gc.rrw_deg_per_h_per_sqrt_h = PsdToRrwDegPerHPerSqrtH(std::max(Qi, 0.0));
    gc.rrw_stderr_deg_per_h_per_sqrt_h = SqrtStderr(Qi, q_se(i, i) / T, rrw_f, SqrtStderrAtZero::kZero);
    gc.q_identified = identified[i];
    gc.r_identified = r_d(i, i) > 2.0 * r_se(i, i);
    if (!gc.r_identified) {
      gc.arw_upper_bound_deg_per_sqrt_h = PsdToArwDegPerSqrtH(std::max(r_d(i, i), 0.0) * T + 2.0 * r_se(i, i) * T);
      gc.arw_reason = "the white-noise variance is not above 2 standard errors (other terms dominate every scale the "
                      "fit used)";
    }
    gc.rrw_upper_bound_deg_per_h_per_sqrt_h = PsdToRrwDegPerHPerSqrtH(std::max(q_upper[i], 0.0) / T);
    if (!gc.q_identified) {
      if (out.adequacy && out.adequacy->rrw_exceeds_bound[static_cast<size_t>(i)]) {
        gc.rrw_reason = "fitted RRW above the bound from the Allan variances at and beyond their minimum";
      } else {
        gc.rrw_reason = "the Allan variance does not turn upward or Q is not above 2 standard errors";
      }
    }
    out.gyros.push_back(gc);
  }

  // The model file's fit block.
  ModelFitInfo fi;
  fi.adequacy_error = adequacy_error;
  fi.method = CalibrationMethodName(options.method);
  fi.estimator = AllanEstimatorName(set.estimator);
  for (std::int64_t m : set.m) fi.scales_m.push_back(static_cast<double>(m));
  fi.iterations = out.summary.method == "joint" ? out.summary.reweightings : 1;
  fi.termination = FitTerminationName(out.summary.termination);
  fi.cost = out.summary.final_cost;
  fi.chi2_per_dof = out.summary.chi2_per_dof;
  for (int i = 0; i < g; ++i) {
    for (int j = i; j < g; ++j) {
      if (r_se(i, j) > 0.0) fi.stderr_by_param[EntryName("R_rad2_per_s", i, j)] = r_se(i, j) * T;
      if (q_se(i, j) > 0.0) fi.stderr_by_param[EntryName("Q_rad2_per_s3", i, j)] = q_se(i, j) / T;
    }
  }
  if (out.olc_drift_stderr_rad2_per_s3 > 0.0) {
    fi.stderr_by_param["olc_drift_Q_rad2_per_s3"] = out.olc_drift_stderr_rad2_per_s3;
  }
  fi.olc_drift_predicted_rad2_per_s3 = out.olc_drift_predicted_rad2_per_s3;
  if (out.olc_drift_predicted_stderr_rad2_per_s3 > 0.0) {
    fi.stderr_by_param["olc_drift_predicted_rad2_per_s3"] = out.olc_drift_predicted_stderr_rad2_per_s3;
  }
  const double inflation = out.adequacy ? out.adequacy->se_inflation : 1.0;
  if (out.joint) {
    for (int i = 0; i < static_cast<int>(out.joint->terms_stderr.size()); ++i) {
      const std::string p = "terms[" + std::to_string(i) + "].";
      fi.stderr_by_param[p + "quantization_rad"] = out.joint->terms_stderr[i].quantization_rad * inflation;
      fi.stderr_by_param[p + "bias_instability_rad_s"] = out.joint->terms_stderr[i].bias_instability_rad_s * inflation;
      const ExtraNoiseTerms& se = out.joint->terms_stderr[i];
      if (se.gauss_markov_sigma_rad_s > 0.0) {
        fi.stderr_by_param[p + "gauss_markov_sigma_rad_s"] = se.gauss_markov_sigma_rad_s * inflation;
        fi.stderr_by_param[p + "gauss_markov_tau_s"] = se.gauss_markov_tau_s * inflation;
      }
      if (se.rate_ramp_rad_s2 > 0.0) fi.stderr_by_param[p + "rate_ramp_rad_s2"] = se.rate_ramp_rad_s2 * inflation;
    }
    for (const ExtraTermSelection& s : out.joint->term_selection) {
      TermSelectionInfo ts;
      ts.term = ExtraTermFamilyName(s.family);
      ts.candidate = s.candidate;
      ts.selected = s.selected;
      ts.chi2_improvement = s.chi2_improvement;
      ts.dof = s.dof;
      ts.p_value = s.p_value;
      ts.note = s.note;
      fi.term_selection.push_back(std::move(ts));
    }
    fi.term_upper_bounds = out.joint->terms_upper_bound;
  }
  if (out.adequacy) {
    calib_internal::FillAdequacyInfo(
        *out.adequacy, set,
        "chi-square of the Allan-covariance residuals (every pair and scale) against the estimator covariance",
        &fi.adequacy);
  }
  for (int i = 0; i < g; ++i) {
    GyroIdentification gi = calib_internal::IdentificationOf(out.gyros[static_cast<size_t>(i)]);
    if (out.joint && static_cast<int>(out.joint->term_support.size()) == g) {
      gi.terms["quantization"] = out.joint->term_support[i].quantization_supported;
      gi.terms["bias_instability"] = out.joint->term_support[i].bias_instability_supported;
      gi.terms["gauss_markov"] = out.joint->term_support[i].gauss_markov_supported;
      gi.terms["rate_ramp"] = out.joint->term_support[i].rate_ramp_supported;
    }
    fi.identified.push_back(std::move(gi));
  }
  fi.predicted_efficiency = out.predicted_efficiency;
  fi.record_duration_s = out.record_duration_s;
  if (out.joint) {
    fi.q_structure = out.joint->q_structure;
    if (out.joint->q_structure == "factor") {
      // Q = Q_d / T: F scales by 1/sqrt(T), D by 1/T.
      const double T = set.sample_period_s;
      fi.q_factors = out.joint->factor_loadings_d / std::sqrt(T);
      fi.q_specific = out.joint->specific_d / T;
    }
  }
  if (!out.summary.q_is_psd) fi.notes.push_back("Q is NOT positive semidefinite (paper Algorithm 2, returned as is)");
  for (const auto& n : out.notes) fi.notes.push_back(n);
  out.model.set_fit_info(std::move(fi));
  return out;
}


namespace calib_internal {

GyroIdentification IdentificationOf(const GyroCalibration& gc) {
  GyroIdentification gi;
  gi.gyro = gc.name;
  gi.arw = gc.r_identified;
  gi.arw_upper_bound_deg_per_sqrt_h = gc.arw_upper_bound_deg_per_sqrt_h;
  gi.arw_reason = gc.arw_reason;
  gi.arw_biased = gc.arw_biased;
  gi.arw_bias_reason = gc.arw_bias_reason;
  gi.rrw = gc.q_identified;
  gi.rrw_upper_bound_deg_per_h_per_sqrt_h = gc.rrw_upper_bound_deg_per_h_per_sqrt_h;
  gi.rrw_reason = gc.rrw_reason;
  return gi;
}

void FillAdequacyInfo(const AdequacyResult& a, const AllanCovarianceSet& set, const std::string& test,
                      ModelAdequacyInfo* info) {
  ModelAdequacyInfo& ad = *info;
  ad.computed = true;
  ad.verdict = a.verdict();
  ad.test = test;
  ad.covariance = a.covariance;
  ad.chi2 = a.chi2;
  ad.dof = a.dof;
  ad.num_entries = a.num_entries;
  ad.num_parameters = a.num_parameters;
  ad.p_value = a.p_value;
  ad.significance = a.significance;
  ad.se_inflation = a.se_inflation;
  ad.chi2_uncalibrated = a.chi2_uncalibrated;
  ad.covariance_scale = a.covariance_scale;
  ad.covariance_scale_stderr = a.covariance_scale_stderr;
  ad.covariance_replicates = a.covariance_replicates;
  for (int i : a.worst_gyros) ad.worst_gyros.push_back(GyroName(set, i));
  for (int k : a.worst_scales) ad.worst_tau_s.push_back(a.tau_s[static_cast<size_t>(k)]);
  ad.residual_tau_s = a.tau_s;
  for (size_t p = 0; p < a.pairs.size(); ++p) {
    ad.residual_pairs.push_back({a.pairs[p].first, a.pairs[p].second});
    std::vector<double> zrow(static_cast<size_t>(a.z.cols()));
    for (Eigen::Index k = 0; k < a.z.cols(); ++k) zrow[static_cast<size_t>(k)] = a.z(static_cast<Eigen::Index>(p), k);
    ad.residual_z.push_back(std::move(zrow));
  }
}

}  // namespace calib_internal

}  // namespace vgyro
