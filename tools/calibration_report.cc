#include "calibration_report.h"

#include <filesystem>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "calibration_summary.h"
#include "kalibr_export.h"
#include "residual_plot.h"
#include "text_table.h"
#include "model_guard.h"
#include "report.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/filters/fuser.h"

namespace vgyro::tools {

namespace {

// The adequacy section: verdict, statistic, worst gyros and scales, scales left out, the residual plot.
std::string AdequacyMarkdown(const CalibrationResult& cal, bool have_plot) {
  std::ostringstream os;
  os.precision(4);
  os << "## Model adequacy\n\n";
  if (!cal.adequacy) {
    os << "Not assessed (see the notes).\n\n";
    return os.str();
  }
  const AdequacyResult& a = *cal.adequacy;
  os << "**" << (a.adequate ? "adequate" : "MISFIT") << "**: chi² = " << a.chi2 << " for " << a.dof
     << " degrees of freedom (" << a.num_entries << " independent Allan entries - " << a.num_parameters
     << " parameters), chi²/dof = " << a.chi2 / a.dof << ", p = " << a.p_value << " (misfit below " << a.significance
     << "). Residuals whitened with the " << a.covariance << ".";
  if (a.covariance_replicates > 0) {
    os << " With the fitted extra terms the covariance's scale was calibrated on " << a.covariance_replicates
       << " records simulated from the fitted model: c = " << a.covariance_scale << " ± " << a.covariance_scale_stderr
       << ", chi² = (uncalibrated " << a.chi2_uncalibrated << ") / c.";
  }
  if (!a.adequate) {
    os << " Every standard error above is inflated by " << (a.covariance_replicates > 0 ? "sqrt(c chi²/dof)" : "sqrt(chi²/dof)")
       << " = " << a.se_inflation << ".";
  } else if (a.se_inflation > 1.0) {
    os << " Every standard error above is multiplied by sqrt(c) = " << a.se_inflation << ".";
  }
  os << "\n\n";
  std::vector<std::vector<std::string>> rows;
  for (int i : a.worst_gyros) {
    rows.push_back({"gyro " + GyroNameOr(cal.acov.gyro_names, i),
                    FormatNumber("%.3f", a.gyro_mean_z2(i))});
  }
  for (int k : a.worst_scales) {
    rows.push_back({"tau = " + FormatNumber("%.4g", a.tau_s[static_cast<size_t>(k)]) + " s", FormatNumber("%.3f", a.scale_mean_z2(k))});
  }
  os << "Worst gyros (mean z² of their Allan variance over the scales) and scales (mean z² over all pairs); "
        "1 is what a correct model gives on average:\n\n"
     << MarkdownTable({"where", "mean z²"}, rows) << "\n";
  if (!cal.excluded_tau_s.empty()) {
    std::vector<std::vector<std::string>> ex;
    for (size_t k = 0; k < cal.excluded_tau_s.size(); ++k) {
      ex.push_back({FormatNumber("%.4g", cal.excluded_tau_s[k]), cal.excluded_reasons[k]});
    }
    os << "Scales left out of the fit (their bias from spectral lines or short-tau coloured noise exceeds one "
          "standard error):\n\n"
       << MarkdownTable({"tau [s]", "reason"}, ex) << "\n";
  }
  if (have_plot) {
    os << "![standardized residuals](residuals.png)\n\nStandardized residuals z = (estimate - model) / sd per pair "
          "and scale: [residuals.svg](residuals.svg), [residuals.png](residuals.png).\n\n";
  }
  return os.str();
}

// The whittle fit's frequency mask: what it left out of the likelihood, and why (whittle_mask.h).
std::string FrequencyMaskMarkdown(const CalibrationResult& cal) {
  if (!cal.whittle_mask) return "";
  const WhittleMask& m = *cal.whittle_mask;
  std::ostringstream os;
  os << "## Frequency bands left out of the whittle fit\n\n";
  if (!m.enabled) {
    os << "The mask was off (`--no-frequency-mask`): all " << m.bins_total << " frequency bins were fitted.\n\n";
    return os.str();
  }
  os << m.bins_kept << " of " << m.bins_total << " frequency bins kept (" << m.frequencies_kept << " of "
     << m.frequencies_total << " Fourier frequencies). The fit, its standard errors, chi² and predicted efficiency use "
        "the kept bins only.";
  if (m.bands.empty()) {
    os << " Nothing was left out: the screen found no spectral line and the top of the spectrum agrees with "
          "white noise + random walk.\n\n";
    return os.str();
  }
  os << "\n\n";
  std::vector<std::vector<std::string>> rows;
  for (const MaskedBand& b : m.bands) {
    rows.push_back({b.kind, FormatNumber("%.5g", b.low_hz), FormatNumber("%.5g", b.high_hz), std::to_string(b.num_bins),
                    std::to_string(b.num_frequencies), b.reason});
  }
  os << MarkdownTable({"kind", "from [Hz]", "to [Hz]", "bins", "Fourier frequencies", "reason"}, rows) << "\n";
  return os.str();
}

}  // namespace

Status WriteCalibrationReport(const CalibrationResult& cal, const std::string& dir, const std::string& source) {
  VGYRO_RETURN_IF_ERROR(EnsureDirectory(dir));
  bool have_plot = false;
  std::vector<std::string> extra;
  if (cal.model.fit_info().adequacy.computed) {
    const std::filesystem::path d(dir);
    VGYRO_RETURN_IF_ERROR(WriteResidualPlot(cal.model.fit_info().adequacy, cal.model.gyro_names(), (d / "residuals.svg").string()));
    VGYRO_RETURN_IF_ERROR(WriteResidualPlot(cal.model.fit_info().adequacy, cal.model.gyro_names(), (d / "residuals.png").string()));
    have_plot = true;
    extra = {"residuals.svg", "residuals.png"};
  }
  // Each note once: the model's fit section (ModelMarkdown) lists the fit notes, "## Notes" the others; the
  // summary block drops its "note:" lines (they are in one of the two).
  const std::vector<std::string>& fit_notes = cal.model.fit_info().notes;
  std::set<std::string> shown(fit_notes.begin(), fit_notes.end());
  std::vector<std::string> others;
  for (const auto& n : cal.notes) {
    if (shown.insert(n).second) others.push_back(n);
  }
  std::string summary;
  {
    std::istringstream is(FormatCalibrationSummary(cal));
    std::string line;
    while (std::getline(is, line)) {
      if (line.rfind("note: ", 0) == 0 && shown.count(line.substr(6)) > 0) continue;
      summary += line + "\n";
    }
  }
  std::string body = "Record `" + source + "`: " + std::to_string(cal.acov.num_samples) + " samples, " +
                     std::to_string(cal.model.num_gyros()) + " gyros.\n\n## Summary\n\n```\n" + summary +
                     "```\n\n" + AdequacyMarkdown(cal, have_plot) + FrequencyMaskMarkdown(cal) + ModelMarkdown(cal.model);
  if (!others.empty()) {
    body += "\n## Notes\n\n";
    for (const auto& n : others) body += "- " + n + "\n";
  }
  const std::string method = cal.model.fit_info().method.empty() ? "model" : cal.model.fit_info().method + " fit";
  return WriteReport(dir, "vgyro calibrate: " + source, body,
                     CalibrationPlot(cal.acov, cal.model, "Allan deviation and fitted model (" + method + ")"), extra);
}

Status WriteCalibrationKalibr(const ArrayNoiseModel& model, const std::string& fuser, const std::string& path,
                              const std::string& source, bool allow_misfit) {
  VGYRO_RETURN_IF_ERROR(CheckModelForFusion(model, source + " (fitted model)", allow_misfit, "vgyro calibrate --kalibr"));
  FuserOptions fo;
  VGYRO_ASSIGN_OR_RETURN(fo.kind, ParseFuserKind(fuser));
  VGYRO_ASSIGN_OR_RETURN(KalibrGyro k, KalibrForFuser(model, fo, source));
  k.model_override = ModelOverrideFlag(model);
  return WriteKalibrYaml(k, path);
}

}  // namespace vgyro::tools
