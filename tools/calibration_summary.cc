#include "calibration_summary.h"

#include <algorithm>
#include <sstream>

#include "vgyro/calib/fit.h"
#include "vgyro/calib/whittle_mask.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {

std::string ScreenKeptBiasedScalesWarning(const CalibrationResult& r) {
  if (r.screen_kept_biased_scales <= 0) return "";
  std::ostringstream os;
  os << "the scale screen found " << r.screen_kept_biased_scales << " of " << r.acov.num_scales()
     << " scales biased by spectral lines or coloured noise but kept them all (too few would remain): the ARW "
        "figures carry that bias and do not measure the white-noise level";
  return os.str();
}

std::string WhittleMisfitWarning(const CalibrationResult& r) {
  if (!(r.whittle_se_inflation > 1.0)) return "";
  std::ostringstream os;
  os.precision(4);
  os << "whittle fit: chi2/dof = " << r.summary.chi2_per_dof
     << ", the spectrum is not white noise + random walk (spectral lines or coloured noise): standard errors "
        "inflated by sqrt(chi2/dof) = "
     << r.whittle_se_inflation << "; the ARW and RRW figures are not measurements of those terms alone";
  return os.str();
}

std::string FormatCalibrationSummary(const CalibrationResult& r) {
  std::ostringstream os;
  os.precision(4);
  os << r.summary.BriefReport() << "\n";
  if (r.adequacy) {
    os << (r.adequacy->adequate ? "" : "WARNING: ") << r.adequacy->Summary(r.acov.gyro_names) << "\n";
  }
  const std::string kept = ScreenKeptBiasedScalesWarning(r);
  if (!kept.empty()) os << "WARNING: " << kept << "\n";
  const std::string wh = WhittleMisfitWarning(r);
  if (!wh.empty()) os << "WARNING: " << wh << "\n";
  if (r.whittle_mask) {
    const WhittleMask& m = *r.whittle_mask;
    if (!m.enabled) {
      os << "whittle frequency mask: off (every one of " << m.bins_total << " bins fitted)\n";
    } else {
      os << "whittle frequency mask: " << m.bins_kept << " of " << m.bins_total << " bins kept ("
         << m.frequencies_kept << " of " << m.frequencies_total << " Fourier frequencies)"
         << (m.bands.empty() ? ", nothing left out" : "; left out:") << "\n";
      for (const MaskedBand& b : m.bands) os << "  " << DescribeMaskedBand(b) << "\n";
    }
  }
  os << "gyro        ARW [deg/sqrt(h)]          RRW [deg/h/sqrt(h)]\n";
  for (const auto& g : r.gyros) {
    os << "  " << g.name << "  ";
    if (g.r_identified) {
      os << g.arw_deg_per_sqrt_h;
      if (g.arw_stderr_deg_per_sqrt_h > 0) os << " +- " << g.arw_stderr_deg_per_sqrt_h;
      if (g.arw_biased) os << " (BIASED: see the note)";
    } else {
      os << "not identified (<= " << g.arw_upper_bound_deg_per_sqrt_h << ")";
    }
    os << "    ";
    if (g.q_identified) {
      os << g.rrw_deg_per_h_per_sqrt_h;
      if (g.rrw_stderr_deg_per_h_per_sqrt_h > 0) os << " +- " << g.rrw_stderr_deg_per_h_per_sqrt_h;
    } else {
      os << "not identified (<= " << g.rrw_upper_bound_deg_per_h_per_sqrt_h << ")";
    }
    os << "\n";
  }
  if (r.olc_available) {
    os << "OLC drift 1/(1'Q^-1 1) = " << r.olc_drift_rad2_per_s3 << " rad^2/s^3";
    if (r.olc_drift_stderr_rad2_per_s3 > 0) os << " +- " << r.olc_drift_stderr_rad2_per_s3;
    os << " (RRW " << PsdToRrwDegPerHPerSqrtH(std::max(r.olc_drift_rad2_per_s3, 0.0)) << " deg/h/sqrt(h))\n";
    if (r.olc_drift_predicted_rad2_per_s3 > 0.0) {
      // The value above is the minimum of c'Q_hat c on the same Q_hat: the weights will drift more.
      os << "OLC drift predicted for these weights under the true Q = " << r.olc_drift_predicted_rad2_per_s3;
      if (r.olc_drift_predicted_stderr_rad2_per_s3 > 0) os << " +- " << r.olc_drift_predicted_stderr_rad2_per_s3;
      os << " rad^2/s^3 (RRW " << PsdToRrwDegPerHPerSqrtH(r.olc_drift_predicted_rad2_per_s3)
         << " deg/h/sqrt(h); 1/(1'Q^-1 1) above is the in-sample minimum, biased low)\n";
    }
    os << "OLC weights:";
    for (Eigen::Index i = 0; i < r.olc_weights.size(); ++i) os << " " << r.olc_weights(i);
    os << "\n";
  }
  if (r.predicted_efficiency > 0.0) {
    os << "predicted efficiency of the OLC weights E[eff] = " << r.predicted_efficiency << " (record "
       << r.record_duration_s << " s); E[eff] = 0.95 needs about "
       << RecordDurationForEfficiency(r.record_duration_s, r.predicted_efficiency, 0.95) << " s"
       << (r.predicted_efficiency < kPredictedEfficiencyReliable ? " (rough: see the note)" : "") << "\n";
  }
  for (const auto& n : r.notes) os << "note: " << n << "\n";
  for (const auto& g : r.gyros) {
    if (g.arw_biased) os << "note: gyro " << g.name << ": " << g.arw_bias_reason << "\n";
  }
  return os.str();
}

}  // namespace vgyro::tools
