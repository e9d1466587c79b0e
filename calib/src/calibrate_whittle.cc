// CalibrateRecord with method whittle: spectrum -> Whittle fit -> model (vgyro/calib/calibrate.h).
#include <algorithm>
#include <cmath>
#include <future>
#include <sstream>
#include <utility>
#include <vector>

#include "calibrate_internal.h"
#include "fit_internal.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/calib/adequacy.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle_mask.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/core/units.h"

namespace vgyro::calib_internal {
namespace {

std::string Name(const std::vector<std::string>& names, int i) {
  return GyroNameOr(names, i);
}

std::string Entry(const char* matrix, int i, int j) {
  return std::string(matrix) + "[" + std::to_string(i) + "][" + std::to_string(j) + "]";
}

}  // namespace

void SetWhittleAllan(StatusOr<AllanCovarianceSet> set, std::int64_t n_rate, double T,
                     const std::vector<std::string>& names, CalibrationResult* out) {
  if (set.ok()) out->acov = std::move(*set);
  if (out->acov.num_samples == 0) {
    out->acov.num_samples = n_rate;
    out->acov.sample_period_s = T;
    out->acov.gyro_names = names;
    out->acov.diagonal_only = true;
  }
}

std::future<KernelMatrices> LaunchAdequacyKernels(const AllanCovarianceSet& set) {
  return std::async(std::launch::async,
                    [set] { return MakeKernelMatrices(set, /*paper_closed_form=*/false); });
}

void SetWhittleScreen(const StatusOr<ScaleScreenRecordStats>& rs, const CalibrationOptions& options,
                      CalibrationResult* out, std::vector<std::string>* notes) {
  StatusOr<ScaleScreen> sc = rs.ok() ? ScreenScales(*rs, out->acov, options.screen) : StatusOr<ScaleScreen>(rs.status());
  if (sc.ok()) {
    out->screen = std::move(*sc);
  } else {
    notes->push_back("line screen not run (" + sc.status().message() +
                     "): the frequency mask leaves out no spectral line");
  }
}

StatusOr<CalibrationResult> CalibrateRecordWhittle(const GyroRecord& record, GyroRecord* consume,
                                                   const CalibrationOptions& options) {
  const int g = record.num_gyros();
  if (options.progress) {
    std::ostringstream os;
    os << "whittle spectrum: " << g << " gyros, " << record.num_epochs() << " epochs, taper "
       << options.whittle.taper_fraction << ", " << options.whittle.frequency_bins << " bins";
    options.progress(os.str());
  }
  const double T = record.sample_period_s;
  CalibrationResult out;
  // Allan variances (diagonal, non-overlapping octaves: O(N g)) for the report's plot only; before the spectrum,
  // which may consume the record (the same numbers in either order).
  const std::int64_t n_rate =
      static_cast<std::int64_t>(record.num_epochs()) - (record.kind == InputKind::kAngle ? 1 : 0);
  {
    auto m = MakeScales("octave", n_rate, AllanEstimator::kNonOverlapping);
    StatusOr<AllanCovarianceSet> set = m.ok() && !m->empty()
                                           ? ComputeAllanCovariance(record, AllanEstimator::kNonOverlapping, *m,
                                                                    /*full_matrix=*/false)
                                           : StatusOr<AllanCovarianceSet>(OutOfRangeError("no octave scale"));
    SetWhittleAllan(std::move(set), n_rate, T, record.gyro_names, &out);
  }
  // The adequacy test's kernel matrices (they depend on the set's estimator, N and scales only), computed on a
  // second thread while the screen, the spectrum and the fit run; a copy of the set, so nothing is shared.
  // The future's destructor waits for it on every return path.
  std::future<KernelMatrices> adequacy_kernels = LaunchAdequacyKernels(out.acov);
  // The frequency mask's spectral lines (and the adequacy test's biased scales): the scale screen of the Allan
  // fit, from the record before the spectrum may consume it. Without a usable screen the mask has no lines.
  std::vector<std::string> screen_notes;
  if (options.whittle.mask.enabled) {
    if (options.progress) {
      options.progress("line and colour screen (Welch periodogram of each gyro) for the frequency mask");
    }
    SetWhittleScreen(ScreenRecordStats(record, options.screen), options, &out, &screen_notes);
  }
  VGYRO_ASSIGN_OR_RETURN(WhittleSpectrum sp, consume != nullptr ? ComputeWhittleSpectrumConsuming(consume, options.whittle)
                                                                 : ComputeWhittleSpectrum(record, options.whittle));
  return CalibrateWhittleSpectrum(std::move(out), std::move(screen_notes), std::move(adequacy_kernels), std::move(sp),
                                  record.gyro_names, T, options);
}

StatusOr<CalibrationResult> CalibrateSegmentedRecordWhittle(const GyroRecord& rate,
                                                            const std::vector<SampleSegment>& segments,
                                                            const CalibrationOptions& options) {
  const int g = rate.num_gyros();
  const double T = rate.sample_period_s;
  const std::vector<std::int64_t> lengths = SegmentLengths(segments);
  std::int64_t n_rate = 0;
  for (std::int64_t v : lengths) n_rate += v;
  if (options.progress) {
    std::ostringstream os;
    os << "whittle spectrum: " << g << " gyros, " << segments.size() << " segments, " << n_rate
       << " epochs, taper " << options.whittle.taper_fraction << ", " << options.whittle.frequency_bins
       << " bins per segment (each segment transformed on its own, the bins pooled)";
    options.progress(os.str());
  }
  CalibrationResult out;
  {
    // Each gyro's Allan variances at the non-overlapping octaves, pooled over the segments.
    auto m = MakeSegmentScales("octave", lengths, AllanEstimator::kNonOverlapping);
    StatusOr<AllanCovarianceSet> set =
        m.ok() && !m->empty() ? ComputeSegmentedAllanCovariance(rate, segments, AllanEstimator::kNonOverlapping, *m,
                                                                /*full_matrix=*/false)
                              : StatusOr<AllanCovarianceSet>(OutOfRangeError("no octave scale"));
    SetWhittleAllan(std::move(set), n_rate, T, rate.gyro_names, &out);
  }
  std::future<KernelMatrices> adequacy_kernels = LaunchAdequacyKernels(out.acov);
  std::vector<std::string> screen_notes;
  if (options.whittle.mask.enabled) {
    if (options.progress) {
      options.progress("line and colour screen (Welch periodogram of each gyro, pooled over segments) for the "
                       "frequency mask");
    }
    SetWhittleScreen(ScreenSegmentedRecordStats(rate, segments, options.screen), options, &out, &screen_notes);
  }
  std::int64_t left_out = 0;
  VGYRO_ASSIGN_OR_RETURN(WhittleSpectrum sp,
                         ComputeSegmentedWhittleSpectrum(rate, segments, options.whittle, &left_out));
  {
    std::ostringstream os;
    os << "whittle likelihood summed over " << sp.num_segments << " segments (" << sp.num_samples
       << " samples; each segment's differences transformed on its own, so no difference straddles a gap)";
    if (left_out > 0) {
      os << "; " << (static_cast<int>(segments.size()) - sp.num_segments) << " segments of fewer than 64 samples ("
         << left_out << " epochs) are left out of the spectrum (they stay in the Allan variances)";
    }
    screen_notes.push_back(os.str());
  }
  return CalibrateWhittleSpectrum(std::move(out), std::move(screen_notes), std::move(adequacy_kernels), std::move(sp),
                                  rate.gyro_names, T, options);
}

StatusOr<CalibrationResult> CalibrateWhittleSpectrum(CalibrationResult out, std::vector<std::string> screen_notes,
                                                     std::future<KernelMatrices> adequacy_kernels, WhittleSpectrum sp,
                                                     const std::vector<std::string>& names, double T,
                                                     const CalibrationOptions& options) {
  auto progress = [&](const std::string& s) {
    if (options.progress) options.progress(s);
  };
  const int g = static_cast<int>(names.size());
  // A diagonal or a full R: forced by full_r, else (select_r) chosen by the white-noise correlation test, on the
  // bins at f >= fs/4 outside the lines' bands when the mask is on (a line common to several gyros correlates
  // them; colour of the single gyros does not).
  WhittleOptions wopt = options.whittle;
  std::string r_note;
  if (!wopt.full_r && wopt.select_r && g >= 2) {
    const std::vector<SpectralLine> no_lines;
    const std::vector<SpectralLine>& lines = wopt.mask.enabled && out.screen ? out.screen->lines : no_lines;
    WhiteNoiseCorrelationTest rt;
    if (lines.empty()) {
      VGYRO_ASSIGN_OR_RETURN(rt, TestWhiteNoiseCorrelation(sp, wopt.r_test_alpha));
    } else {
      VGYRO_ASSIGN_OR_RETURN(const std::vector<bool> kept, WhittleBinsOutsideLines(sp, lines, wopt.mask.line_leakage));
      VGYRO_ASSIGN_OR_RETURN(rt, TestWhiteNoiseCorrelation(KeepWhittleBins(sp, kept), wopt.r_test_alpha));
    }
    std::ostringstream os;
    os.precision(3);
    os << "white noise: ";
    if (rt.gyro_a >= 0) {
      os << "largest cross-correlation " << rt.correlation << " (" << Name(names, rt.gyro_a) << ", "
         << Name(names, rt.gyro_b) << "; |z| = " << rt.max_abs_z << " over " << rt.frequencies
         << " Fourier frequencies at f >= fs/4" << (lines.empty() ? "" : " outside the lines")
         << ", Bonferroni p = " << rt.p_value << "): ";
    }
    if (rt.diagonal_rejected) {
      wopt.full_r = true;
      os << "a diagonal R is rejected at " << wopt.r_test_alpha << ", so a full R is fitted (WhittleOptions::select_r = "
            "false forces a diagonal one)";
    } else if (rt.gyro_a < 0) {
      os << "not tested (no Fourier frequency at f >= fs/4" << (lines.empty() ? "" : " outside the lines")
         << "): a diagonal R is fitted (WhittleOptions::full_r forces a full one)";
    } else {
      os << "a diagonal R is not rejected at " << wopt.r_test_alpha << " (WhittleOptions::full_r forces a full one)";
    }
    r_note = os.str();
  }
  progress("whittle fit (Fisher scoring, Q structure " + std::string(QStructureName(wopt.q_structure)) + ", " +
           (wopt.full_r ? "full" : "diagonal") + " R" +
           (wopt.mask.enabled ? ", frequency mask)" : ", every frequency bin)"));
  WhittleMask mask;
  VGYRO_ASSIGN_OR_RETURN(WhittleFitResult wf,
                         FitWhittleMasked(sp, out.screen ? out.screen->lines : std::vector<SpectralLine>{}, wopt,
                                          &mask));
  out.summary = wf.summary;
  out.notes = screen_notes;
  if (!r_note.empty()) out.notes.push_back(r_note);
  for (const auto& n : wf.notes) out.notes.push_back(n);
  // The bands left out are in whittle_mask (the summary, report.md and fit.frequency_mask list them).
  progress(out.summary.BriefReport());
  // The whittle chi2 is approximate (docs/calibration.md §9: wide bins, exponential single ordinates), so the
  // adequacy verdict comes from the Allan-variance test below. But a chi2 significantly above its dof says
  // the spectrum is not white noise + random walk (lines, coloured noise) and the Fisher standard errors then
  // understate the spread: they are multiplied by sqrt(chi2/dof) (the quasi-likelihood rule of the joint fit's
  // misfit; a false alarm on a right model inflates by about 1), and an RRW no longer above 2 standard errors
  // is reported as not identified.
  {
    const int dof = wf.summary.num_residuals - wf.summary.num_parameters;
    const double chi2 = wf.summary.chi2;
    if (wf.standard_errors_available && dof > 0 && chi2 > dof &&
        ChiSquareSurvival(chi2, dof) < options.adequacy.significance) {
      const double f = std::sqrt(chi2 / dof);
      out.whittle_se_inflation = f;
      wf.r_d_stderr *= f;
      wf.q_d_stderr *= f;
      wf.q_d_cov *= f * f;
      wf.olc_drift_d_stderr *= f;
      auto pe = PredictedDriftEfficiency(wf.q_d, wf.q_d_cov);
      if (pe.ok()) wf.predicted_efficiency = *pe;
      auto pd = PredictOlcDrift(wf.q_d, wf.q_d_cov);
      if (pd.ok()) {
        wf.olc_drift_predicted_d = pd->predicted;
        wf.olc_drift_predicted_d_stderr = pd->predicted_stderr;
      }
      std::ostringstream os;
      os.precision(4);
      os << "whittle fit: chi2 = " << chi2 << " for " << dof << " dof (chi2/dof = " << chi2 / dof << ", p = "
         << ChiSquareSurvival(chi2, dof) << " < " << options.adequacy.significance
         << "): the spectrum is not white noise + random walk (spectral lines or coloured noise); every standard "
            "error is multiplied by sqrt(chi2/dof) = "
         << f << ", and an RRW not above 2 inflated standard errors is not identified (the adequacy verdict is the "
            "Allan-variance test: this chi2 is approximate)";
      out.notes.push_back(os.str());
      for (int i = 0; i < g; ++i) {
        const double qi = wf.q_d(i, i), se = wf.q_d_stderr(i, i);
        wf.q_d_upper_bound[static_cast<size_t>(i)] = qi + 2.0 * se;
        // The note of each unidentified gyro follows (below), with the inflated bound.
        if (!(qi > 2.0 * se)) wf.q_identified[static_cast<size_t>(i)] = false;
      }
    }
  }

  // Model adequacy: the spectral fit against each gyro's Allan variances (AssessAdequacyPerGyro; the set above
  // has the variances only), with the joint fit's rules for the RRW bound and the misfit inflation.
  std::vector<bool> identified = wf.q_identified;
  std::vector<double> q_upper = wf.q_d_upper_bound;
  Eigen::MatrixXd r_se = wf.r_d_stderr, q_se = wf.q_d_stderr;
  double olc_se_d = wf.olc_drift_d_stderr;
  double olc_cov_scale = 1.0;  // the adequacy inflation's share (squared) on top of the spectral one in q_d_cov
  std::string adequacy_error;
  const AllanCovarianceSet* adequacy_set = &out.acov;
  AllanCovarianceSet kept_scales;
  {
    progress("model adequacy (each gyro's Allan variances against the fitted R_ii, Q_ii)");
    // With the mask on, the scales the screen found biased by the lines and colour the fit left out are left out
    // of this test too (when at least 4 scales remain).
    if (out.screen && out.screen->num_excluded() > 0 &&
        static_cast<int>(out.acov.num_scales()) - out.screen->num_excluded() >= 4) {
      kept_scales = DropScales(out.acov, out.screen->excluded);
      adequacy_set = &kept_scales;
      std::ostringstream os;
      os.precision(4);
      os << "the adequacy test leaves out " << out.screen->num_excluded() << " of " << out.acov.num_scales()
         << " Allan scales that the lines or colour bias (tau =";
      for (size_t k = 0; k < out.acov.num_scales(); ++k) {
        if (out.screen->excluded[k]) os << " " << out.acov.tau_s(k);
      }
      os << " s)";
      out.notes.push_back(os.str());
    }
    // The kernels of the scales tested: those of the whole set, or their rows and columns of the kept scales
    // (each entry is the kernel of its two scales alone, so the same numbers as computed for the kept set).
    KernelMatrices km = adequacy_kernels.get();
    if (adequacy_set == &kept_scales) {
      std::vector<Eigen::Index> keep;
      for (size_t k = 0; k < out.acov.num_scales(); ++k) {
        if (!out.screen->excluded[k]) keep.push_back(static_cast<Eigen::Index>(k));
      }
      KernelMatrices sub;
      for (auto [from, to] : {std::pair{&km.c_r, &sub.c_r}, {&km.c_q, &sub.c_q}, {&km.c_x, &sub.c_x}}) {
        to->resize(static_cast<Eigen::Index>(keep.size()), static_cast<Eigen::Index>(keep.size()));
        for (size_t a = 0; a < keep.size(); ++a) {
          for (size_t b = 0; b < keep.size(); ++b) {
            (*to)(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) = (*from)(keep[a], keep[b]);
          }
        }
      }
      km = std::move(sub);
    }
    auto ad = AssessAdequacyPerGyroWithKernels(*adequacy_set, &km, wf.r_d, wf.q_d, /*params_per_gyro=*/2,
                                               options.adequacy);
    if (ad.ok()) {
      out.adequacy = std::move(*ad);
      AdequacyResult& a = *out.adequacy;
      // The standard errors carry the larger of the two inflations (the spectral chi2's above, this test's).
      const double f = a.se_inflation;
      const double extra = f > out.whittle_se_inflation ? f / out.whittle_se_inflation : 1.0;
      if (f > 1.0) {
        r_se *= extra;
        q_se *= extra;
        olc_se_d *= extra;
        olc_cov_scale = extra * extra;
        std::ostringstream os;
        os.precision(4);
        os << "the model does not fit the gyros' Allan variances (" << a.Summary(names)
           << "): every standard error is multiplied by sqrt(chi2/dof) = " << f
           << (extra < f ? " (the larger of it and the spectral chi2's inflation)" : "");
        out.notes.push_back(os.str());
      }
      for (int i = 0; i < g; ++i) {
        const size_t ii = static_cast<size_t>(i);
        if (!a.rrw_exceeds_bound[ii] && wf.q_d(i, i) > a.q_d_simultaneous_bound[ii]) {
          a.rrw_exceeds_bound[ii] = true;
          a.q_d_longest_tau_bound[ii] = a.q_d_simultaneous_bound[ii];
        }
        const double qi = wf.q_d(i, i);
        if (identified[ii] && f > 1.0 && !(qi > 2.0 * q_se(i, i))) {
          identified[ii] = false;
          q_upper[ii] = std::max(q_upper[ii], std::max(qi, 0.0) + 2.0 * q_se(i, i));
        }
        if (a.rrw_exceeds_bound[ii]) {
          identified[ii] = false;
          q_upper[ii] = a.q_d_longest_tau_bound[ii];
          std::ostringstream os;
          os.precision(4);
          os << Name(names, i) << ": the fitted RRW " << PsdToRrwDegPerHPerSqrtH(RrwPerSampleToPsd(std::max(qi, 0.0), T))
             << " deg/h/sqrt(h) is above what the Allan variances at and beyond their minimum allow ("
             << PsdToRrwDegPerHPerSqrtH(RrwPerSampleToPsd(q_upper[ii], T))
             << "): RRW not identified, the bound is reported instead";
          out.notes.push_back(os.str());
        }
      }
    } else {
      adequacy_error = ad.status().message();
      out.notes.push_back("model adequacy not assessed: " + adequacy_error);
    }
  }

  bool any_identified = false;
  for (int i = 0; i < g; ++i) any_identified = any_identified || identified[static_cast<size_t>(i)];
  if (options.require_identified_q && !any_identified) {
    std::ostringstream os;
    os.precision(3);
    os << "the record is too short to identify rate random walk for any gyro (N = " << sp.num_samples
       << " samples): no fitted Q_ii exceeds 2 standard errors below what the Allan variances allow";
    for (int i = 0; i < g; ++i) {
      os << (i == 0 ? "; RRW upper bounds [deg/h/sqrt(h)]: " : ", ") << Name(names, i) << " <= "
         << PsdToRrwDegPerHPerSqrtH(RrwPerSampleToPsd(std::max(q_upper[static_cast<size_t>(i)], 0.0), T));
    }
    return OutOfRangeError(os.str());
  }
  for (int i = 0; i < g; ++i) {
    if (!wf.q_identified[static_cast<size_t>(i)]) {
      std::ostringstream os;
      os.precision(4);
      os << "gyro " << Name(names, i) << ": rate random walk not identified; Q_d <= " << q_upper[static_cast<size_t>(i)]
         << " per sample (2 sigma), fitted " << wf.q_d(i, i);
      out.notes.push_back(os.str());
    }
  }

  const Eigen::MatrixXd R = wf.r_d * T, Q = wf.q_d / T;
  auto model = ArrayNoiseModel::Create(T, R, Q, names);
  if (!model.ok()) return model.status().WithPrefix("calibration result: ");
  out.model = std::move(*model);

  auto c = OlcWeights(wf.q_d);
  if (c.ok()) {
    out.olc_available = true;
    out.olc_weights = *c;
    out.olc_drift_rad2_per_s3 = c->dot(Q * *c);
    out.olc_drift_stderr_rad2_per_s3 = olc_se_d / T;
    if (wf.standard_errors_available && wf.q_d_cov.size() > 0) {
      auto pd = PredictOlcDrift(wf.q_d, wf.q_d_cov * olc_cov_scale);
      if (pd.ok()) {
        out.olc_drift_predicted_rad2_per_s3 = pd->predicted / T;
        out.olc_drift_predicted_stderr_rad2_per_s3 = pd->predicted_stderr / T;
      }
    }
  }
  out.predicted_efficiency = wf.predicted_efficiency;
  if (olc_cov_scale > 1.0 && wf.standard_errors_available && wf.q_d_cov.size() > 0) {
    // From the covariance the SEs carry (the adequacy inflation on top of the spectral one).
    auto pe = PredictedDriftEfficiency(wf.q_d, wf.q_d_cov * olc_cov_scale);
    if (pe.ok()) out.predicted_efficiency = *pe;
  }
  out.record_duration_s = sp.duration_s();
  {
    const std::string note = PredictedEfficiencyNote(out.predicted_efficiency, out.record_duration_s);
    if (!note.empty()) out.notes.push_back(note);
  }

  for (int i = 0; i < g; ++i) {
    const size_t ii = static_cast<size_t>(i);
    GyroCalibration gc;
    gc.name = Name(names, i);
    const double arw_f = ArwPerSqrtPsdFactor(), rrw_f = RrwPerSqrtPsdFactor();
    // A term at or below zero gets SE 0 (its identification and upper bound are reported separately).
    gc.arw_deg_per_sqrt_h = PsdToArwDegPerSqrtH(std::max(R(i, i), 0.0));
    gc.arw_stderr_deg_per_sqrt_h = SqrtStderr(R(i, i), r_se(i, i) * T, arw_f, SqrtStderrAtZero::kZero);
    gc.rrw_deg_per_h_per_sqrt_h = PsdToRrwDegPerHPerSqrtH(std::max(Q(i, i), 0.0));
    gc.rrw_stderr_deg_per_h_per_sqrt_h = SqrtStderr(Q(i, i), q_se(i, i) / T, rrw_f, SqrtStderrAtZero::kZero);
    gc.q_identified = identified[ii];
    gc.rrw_upper_bound_deg_per_h_per_sqrt_h = PsdToRrwDegPerHPerSqrtH(std::max(q_upper[ii], 0.0) / T);
    gc.r_identified = !(r_se(i, i) > 0.0) || wf.r_d(i, i) > 2.0 * r_se(i, i);
    if (!gc.r_identified) {
      gc.arw_upper_bound_deg_per_sqrt_h = PsdToArwDegPerSqrtH(std::max(wf.r_d(i, i), 0.0) * T + 2.0 * r_se(i, i) * T);
      gc.arw_reason = "the white-noise variance is not above 2 standard errors";
    }
    if (!gc.q_identified) {
      gc.rrw_reason = out.adequacy && out.adequacy->rrw_exceeds_bound[ii]
                          ? "fitted RRW above the bound from the Allan variances at and beyond their minimum"
                          : "Q is not above 2 standard errors";
    }
    out.gyros.push_back(gc);
  }

  ModelFitInfo fi;
  fi.method = "whittle";
  fi.estimator = "periodogram";
  fi.iterations = out.summary.reweightings;
  fi.termination = FitTerminationName(out.summary.termination);
  fi.cost = out.summary.final_cost;
  fi.chi2_per_dof = out.summary.chi2_per_dof;
  for (int i = 0; i < g; ++i) {
    for (int j = i; j < g; ++j) {
      if (r_se(i, j) > 0.0) fi.stderr_by_param[Entry("R_rad2_per_s", i, j)] = r_se(i, j) * T;
      if (q_se(i, j) > 0.0) fi.stderr_by_param[Entry("Q_rad2_per_s3", i, j)] = q_se(i, j) / T;
    }
  }
  if (out.olc_drift_stderr_rad2_per_s3 > 0.0) {
    fi.stderr_by_param["olc_drift_Q_rad2_per_s3"] = out.olc_drift_stderr_rad2_per_s3;
  }
  fi.olc_drift_predicted_rad2_per_s3 = out.olc_drift_predicted_rad2_per_s3;
  if (out.olc_drift_predicted_stderr_rad2_per_s3 > 0.0) {
    fi.stderr_by_param["olc_drift_predicted_rad2_per_s3"] = out.olc_drift_predicted_stderr_rad2_per_s3;
  }
  fi.adequacy_error = adequacy_error;
  if (out.adequacy) {
    FillAdequacyInfo(*out.adequacy, *adequacy_set,
                     "chi-square of each gyro's Allan variances against their estimator covariance at the "
                     "spectral fit's R_ii, Q_ii (Bonferroni over the gyros)",
                     &fi.adequacy);
  }
  for (const GyroCalibration& gc : out.gyros) fi.identified.push_back(IdentificationOf(gc));
  fi.predicted_efficiency = out.predicted_efficiency;
  fi.record_duration_s = out.record_duration_s;
  fi.q_structure = wf.q_structure;
  {
    FrequencyMaskInfo& mk = fi.frequency_mask;
    mk.computed = true;
    mk.enabled = mask.enabled;
    mk.bins_total = mask.bins_total;
    mk.bins_kept = mask.bins_kept;
    mk.frequencies_total = mask.frequencies_total;
    mk.frequencies_kept = mask.frequencies_kept;
    mk.colour_cutoff_hz = mask.colour_cutoff_hz;
    for (const MaskedBand& b : mask.bands) {
      mk.bands.push_back({b.kind, b.low_hz, b.high_hz, b.num_bins, static_cast<long long>(b.num_frequencies), b.reason});
    }
  }
  if (wf.q_structure == "factor") {
    // Q = Q_d / T: F scales by 1/sqrt(T), D by 1/T.
    fi.q_factors = wf.factor_loadings_d / std::sqrt(T);
    fi.q_specific = wf.specific_d / T;
  }
  for (const auto& n : out.notes) fi.notes.push_back(n);
  out.model.set_fit_info(std::move(fi));
  out.whittle = std::move(wf);
  out.whittle_mask = std::move(mask);
  return out;
}

}  // namespace vgyro::calib_internal
