#include "report.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "text_table.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/core/units.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/theory.h"

namespace vgyro::tools {
namespace {

std::string StderrKey(const char* matrix, int i, int j) {
  return std::string(matrix) + "[" + std::to_string(i) + "][" + std::to_string(j) + "]";
}

double Lookup(const ModelFitInfo& fit, const std::string& key) {
  auto it = fit.stderr_by_param.find(key);
  return it == fit.stderr_by_param.end() ? std::numeric_limits<double>::quiet_NaN() : it->second;
}

std::string MatrixMarkdown(const std::vector<std::string>& names, const Eigen::MatrixXd& m, const char* fmt) {
  std::vector<std::string> header = {""};
  header.insert(header.end(), names.begin(), names.end());
  std::vector<std::vector<std::string>> rows;
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    std::vector<std::string> r = {names[static_cast<size_t>(i)]};
    for (Eigen::Index j = 0; j < m.cols(); ++j) r.push_back(FormatNumber(fmt, m(i, j)));
    rows.push_back(r);
  }
  return MarkdownTable(header, rows);
}

// The virtual gyro c'y as one extra series from a full Allan covariance set: AV = c' AC(m) c, with
// 68 % bounds under the model (c'R_d c, c'Q_d c).
AdevSeries VirtualSeries(const AllanCovarianceSet& set, const Eigen::VectorXd& c, const ArrayNoiseModel& model,
                         const std::string& label) {
  AllanCovarianceSet one;
  one.estimator = set.estimator;
  one.sample_period_s = set.sample_period_s;
  one.num_samples = set.num_samples;
  one.gyro_names = {label};
  one.m = set.m;
  one.count = set.count;
  one.segment_lengths = set.segment_lengths;
  for (const auto& ac : set.ac) one.ac.push_back(Eigen::MatrixXd::Constant(1, 1, c.dot(ac * c)));
  const Eigen::MatrixXd r_d = Eigen::MatrixXd::Constant(1, 1, c.dot(model.R_per_sample() * c));
  const Eigen::MatrixXd q_d = Eigen::MatrixXd::Constant(1, 1, c.dot(model.Q_per_sample() * c));
  auto bounds = AllanConfidenceBounds(one, r_d, q_d);
  AdevSeries s;
  s.label = label;
  for (size_t k = 0; k < one.num_scales(); ++k) {
    s.tau_s.push_back(one.tau_s(k));
    s.adev_rad_s.push_back(std::sqrt(std::max(one.ac[k](0, 0), 0.0)));
    if (bounds.ok()) {
      s.lo_rad_s.push_back(bounds->adev_lo(static_cast<Eigen::Index>(k), 0));
      s.hi_rad_s.push_back(bounds->adev_hi(static_cast<Eigen::Index>(k), 0));
    }
  }
  return s;
}

}  // namespace

Status EnsureDirectory(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir)) {
    return NotFoundError(dir + ": cannot create the directory" + (ec ? " (" + ec.message() + ")" : ""));
  }
  return OkStatus();
}

Status WriteReport(const std::string& dir, const std::string& title, const std::string& body_markdown,
                   const AllanPlotData& plot, const std::vector<std::string>& extra_files) {
  VGYRO_RETURN_IF_ERROR(EnsureDirectory(dir));
  const std::filesystem::path d(dir);
  VGYRO_RETURN_IF_ERROR(WriteAllanPlot(plot, (d / "allan.svg").string()));
  VGYRO_RETURN_IF_ERROR(WriteAllanPlot(plot, (d / "allan.png").string()));
  std::ostringstream md;
  md << "# " << title << "\n\n"
     << "![Allan deviation of every gyro and of the virtual gyros](allan.png)\n\n"
     << "Allan deviation plot: [allan.svg](allan.svg) (vector), [allan.png](allan.png). Points are measured "
        "Allan deviations with their 68 % confidence bars (exact estimator variance under the model); thin lines "
        "are the per-gyro model fits; bold lines the predicted curves of the virtual gyros.\n\n"
     << body_markdown << "\n";
  if (!extra_files.empty()) {
    md << "## Files\n\n";
    for (const auto& f : extra_files) md << "- [" << f << "](" << f << ")\n";
  }
  return WriteTextFile((d / "report.md").string(), md.str());
}

Eigen::MatrixXd CorrelationMatrix(const Eigen::MatrixXd& m) {
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(m.rows(), m.cols());
  for (Eigen::Index i = 0; i < m.rows(); ++i) {
    for (Eigen::Index j = 0; j < m.cols(); ++j) {
      const double d = m(i, i) * m(j, j);
      c(i, j) = d > 0 ? m(i, j) / std::sqrt(d) : 0.0;
    }
  }
  return c;
}

namespace {

// The extra-term selection and the per-gyro terms (value ± se, or the bound of a term left out).
std::string ExtraTermsMarkdown(const ArrayNoiseModel& model) {
  const ModelFitInfo& fit = model.fit_info();
  const auto& terms = model.extra_terms();
  if (terms.empty() && fit.term_selection.empty()) return "";
  const int g = model.num_gyros();
  const auto& names = model.gyro_names();
  std::ostringstream os;
  os << "### Extra noise terms\n\n";
  if (!fit.term_selection.empty()) {
    std::vector<std::vector<std::string>> rows;
    for (const auto& t : fit.term_selection) {
      rows.push_back({t.term, t.candidate ? "yes" : "no", t.selected ? "**yes**" : "no",
                      t.candidate ? FormatNumber("%.4g", t.chi2_improvement) : "", t.candidate ? std::to_string(t.dof) : "",
                      t.candidate ? FormatNumber("%.3g", t.p_value) : "", t.note});
    }
    os << "Selection (likelihood ratio per family, docs/calibration.md §4):\n\n"
       << MarkdownTable({"term", "candidate", "selected", "likelihood ratio", "dof", "p", "note"}, rows) << "\n";
  }
  // Per gyro: value ± se for the fitted terms; "<= bound" for those left out.
  struct Col {
    const char* title;
    const char* key;
    double ExtraNoiseTerms::*field;
  };
  const Col cols[] = {{"quantization [rad]", "quantization_rad", &ExtraNoiseTerms::quantization_rad},
                      {"bias instability [rad/s]", "bias_instability_rad_s", &ExtraNoiseTerms::bias_instability_rad_s},
                      {"Gauss-Markov sigma [rad/s]", "gauss_markov_sigma_rad_s", &ExtraNoiseTerms::gauss_markov_sigma_rad_s},
                      {"Gauss-Markov Tc [s]", "gauss_markov_tau_s", &ExtraNoiseTerms::gauss_markov_tau_s},
                      {"rate ramp [rad/s²]", "rate_ramp_rad_s2", &ExtraNoiseTerms::rate_ramp_rad_s2}};
  std::vector<std::vector<std::string>> rows;
  for (int i = 0; i < g; ++i) {
    std::vector<std::string> row = {names[static_cast<size_t>(i)]};
    for (const Col& c : cols) {
      const double v = i < static_cast<int>(terms.size()) ? terms[static_cast<size_t>(i)].*c.field : 0.0;
      const double se = Lookup(fit, "terms[" + std::to_string(i) + "]." + c.key);
      const double ub = i < static_cast<int>(fit.term_upper_bounds.size())
                            ? fit.term_upper_bounds[static_cast<size_t>(i)].*c.field
                            : 0.0;
      if (v > 0.0) {
        row.push_back(FormatNumber("%.3e", v) + (std::isfinite(se) && se > 0 ? " ± " + FormatNumber("%.1e", se) : ""));
      } else if (ub > 0.0 && c.field != &ExtraNoiseTerms::gauss_markov_tau_s) {
        row.push_back("≤ " + FormatNumber("%.2e", ub) + " (not selected)");
      } else {
        row.push_back("—");
      }
    }
    rows.push_back(std::move(row));
  }
  std::vector<std::string> head = {"gyro"};
  for (const Col& c : cols) head.push_back(c.title);
  os << MarkdownTable(head, rows) << "\n";
  return os.str();
}

}  // namespace

std::string ModelMarkdown(const ArrayNoiseModel& model) {
  const int g = model.num_gyros();
  const auto& names = model.gyro_names();
  const ModelFitInfo& fit = model.fit_info();
  std::ostringstream os;
  os << "## Noise model (" << g << " gyros, T = " << FormatNumber("%g", model.sample_period_s()) << " s";
  if (!fit.empty()) os << ", fitted: " << fit.method << " method, " << fit.estimator << " estimator";
  os << ")\n\n";
  std::vector<std::vector<std::string>> rows;
  for (int i = 0; i < g; ++i) {
    const double r = model.R_rad2_per_s()(i, i);
    const double q = model.Q_rad2_per_s3()(i, i);
    const double r_se = Lookup(fit, StderrKey("R_rad2_per_s", i, i));
    const double q_se = Lookup(fit, StderrKey("Q_rad2_per_s3", i, i));
    const double arw = PsdToArwDegPerSqrtH(std::max(r, 0.0));
    const double rrw = PsdToRrwDegPerHPerSqrtH(std::max(q, 0.0));
    // Delta method, scaled like the value; no SE (nan) for a term at or below zero.
    const double arw_se = SqrtStderr(r, r_se, ArwPerSqrtPsdFactor(), SqrtStderrAtZero::kNaN);
    const double rrw_se = SqrtStderr(q, q_se, RrwPerSqrtPsdFactor(), SqrtStderrAtZero::kNaN);
    // The fit's own verdicts when it recorded them (bounds, misfit inflation, the longest-tau check),
    // else the 2-standard-error rule on the model file's numbers.
    const GyroIdentification* id = nullptr;
    for (const auto& gi : fit.identified) {
      if (gi.gyro == names[static_cast<size_t>(i)]) id = &gi;
    }
    const bool q_identified = id != nullptr ? id->rrw : q > 0 && (!std::isfinite(q_se) || q > 2 * q_se);
    const bool r_identified = id != nullptr ? id->arw : r > 0 && (!std::isfinite(r_se) || r > 2 * r_se);
    std::string q_cell = q_identified ? "yes" : "no (< 2 se)";
    if (id != nullptr && !id->rrw && id->rrw_upper_bound_deg_per_h_per_sqrt_h > 0) {
      q_cell = "no (≤ " + FormatNumber("%.4g", id->rrw_upper_bound_deg_per_h_per_sqrt_h) + ")";
    }
    std::string r_cell = r_identified ? (id != nullptr && id->arw_biased ? "yes, **biased**" : "yes") : "no (< 2 se)";
    if (id != nullptr && !id->arw && id->arw_upper_bound_deg_per_sqrt_h > 0) {
      r_cell = "no (≤ " + FormatNumber("%.4g", id->arw_upper_bound_deg_per_sqrt_h) + ")";
    }
    rows.push_back({names[static_cast<size_t>(i)], FormatNumber("%.4f", arw), FormatNumber("%.4f", arw_se),
                    FormatNumber("%.4f", rrw), FormatNumber("%.4f", rrw_se), FormatNumber("%.3e", r),
                    FormatNumber("%.3e", q), r_cell, q_cell});
  }
  os << MarkdownTable({"gyro", "ARW [deg/√h]", "± se", "RRW [deg/h/√h]", "± se", "R [rad²/s]", "Q [rad²/s³]",
                       "ARW identified", "RRW identified"},
                      rows)
     << "\n";
  os << "White-noise correlation R_ij / sqrt(R_ii R_jj):\n\n"
     << MatrixMarkdown(names, CorrelationMatrix(model.R_rad2_per_s()), "%+.3f") << "\n";
  os << "Drift (rate random walk) correlation Q_ij / sqrt(Q_ii Q_jj):\n\n"
     << MatrixMarkdown(names, CorrelationMatrix(model.Q_rad2_per_s3()), "%+.3f") << "\n";
  if (!model.is_psd()) os << "**Q is not positive semidefinite** (the paper's Algorithm 2 does not enforce it).\n\n";
  os << ExtraTermsMarkdown(model);

  // Predicted virtual gyros.
  std::vector<std::vector<std::string>> frows;
  std::vector<std::string> notes;
  double avg_q = std::numeric_limits<double>::quiet_NaN();
  for (FuserKind kind : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kOlcPinv,
                         FuserKind::kOlcRegularized, FuserKind::kKalman}) {
    FuserOptions fo;
    fo.kind = kind;
    auto f = MakeFuser(fo, model);
    if (!f.ok()) {
      notes.push_back(std::string(FuserKindName(kind)) + ": " + f.status().message());
      continue;
    }
    const PredictedNoise p = (*f)->Predicted();
    if (kind == FuserKind::kAverage) avg_q = p.rrw_psd_rad2_per_s3;
    std::string w;
    const Eigen::VectorXd& c = (*f)->weights();
    for (Eigen::Index i = 0; i < c.size(); ++i) w += (i ? " " : "") + FormatNumber("%+.4f", c[i]);
    frows.push_back({(*f)->name(), FormatNumber("%.4f", PsdToArwDegPerSqrtH(p.arw_psd_rad2_per_s)),
                     FormatNumber("%.4f", PsdToRrwDegPerHPerSqrtH(p.rrw_psd_rad2_per_s3)),
                     FormatNumber("%.2f", avg_q / p.rrw_psd_rad2_per_s3), w.empty() ? (*f)->Describe() : w});
  }
  os << "## Predicted virtual gyros\n\n"
     << MarkdownTable({"fuser", "ARW [deg/√h]", "RRW [deg/h/√h]", "drift gain over average", "weights c"}, frows);
  auto rb = model.ArwBound();
  auto qb = model.DriftBound();
  os << "\nBounds: ARW " << (rb.ok() ? FormatNumber("%.4f", PsdToArwDegPerSqrtH(*rb)) : "n/a")
     << " deg/√h (1/(1'R⁻¹1)), RRW " << (qb.ok() ? FormatNumber("%.4f", PsdToRrwDegPerHPerSqrtH(*qb)) : "n/a")
     << " deg/h/√h (1/(1'Q⁻¹1), reached by OLC).\n";
  for (const auto& n : notes) os << "\n- " << n;
  if (!fit.empty()) {
    os << "\n## Fit\n\n- method " << fit.method << ", estimator " << fit.estimator << ", " << fit.scales_m.size()
       << " scales (m = " << (fit.scales_m.empty() ? 0 : fit.scales_m.front()) << " .. "
       << (fit.scales_m.empty() ? 0 : fit.scales_m.back()) << ")\n- iterations " << fit.iterations << ", termination "
       << fit.termination << ", cost " << FormatNumber("%.6g", fit.cost) << ", chi²/dof "
       << FormatNumber("%.3f", fit.chi2_per_dof) << "\n";
    if (fit.olc_drift_predicted_rad2_per_s3 > 0.0) {
      const double se = Lookup(fit, "olc_drift_predicted_rad2_per_s3");
      os << "- OLC drift predicted for the weights under the true Q: "
         << FormatNumber("%.4g", fit.olc_drift_predicted_rad2_per_s3)
         << (std::isfinite(se) ? " ± " + FormatNumber("%.2g", se) : std::string()) << " rad²/s³ (RRW "
         << FormatNumber("%.4g", PsdToRrwDegPerHPerSqrtH(fit.olc_drift_predicted_rad2_per_s3))
         << " deg/h/√h); 1/(1'Q⁻¹1) of the Q below is the in-sample minimum, biased low\n";
    }
    if (fit.predicted_efficiency > 0.0) {
      os << "- predicted efficiency of the OLC weights E[eff] = " << FormatNumber("%.4f", fit.predicted_efficiency)
         << " from a record of " << FormatNumber("%.6g", fit.record_duration_s)
         << " s (first order in the covariance of Q; `vgyro plan` gives the record for a target)"
         << (fit.predicted_efficiency < kPredictedEfficiencyReliable ? "; **rough**: see the notes" : "") << "\n";
    }
    for (const auto& n : fit.notes) os << "- " << n << "\n";
  }
  return os.str();
}

AdevSeries GyroAdevSeries(std::string label, const AllanCovarianceSet& set,
                          const StatusOr<AllanDeviationBounds>& bounds, int i) {
  AdevSeries s;
  s.label = std::move(label);
  for (size_t k = 0; k < set.num_scales(); ++k) {
    s.tau_s.push_back(set.tau_s(k));
    s.adev_rad_s.push_back(std::sqrt(std::max(set.ac[k](i, i), 0.0)));
    if (bounds.ok()) {
      s.lo_rad_s.push_back(bounds->adev_lo(static_cast<Eigen::Index>(k), i));
      s.hi_rad_s.push_back(bounds->adev_hi(static_cast<Eigen::Index>(k), i));
    }
  }
  return s;
}

AllanPlotData CalibrationPlot(const AllanCovarianceSet& set, const ArrayNoiseModel& model, const std::string& title) {
  AllanPlotData d;
  d.title = title;
  const int g = set.num_gyros();
  auto bounds = AllanConfidenceBounds(set, model.R_per_sample(), model.Q_per_sample());
  for (int i = 0; i < g; ++i) {
    d.gyros.push_back(GyroAdevSeries(GyroNameOr(set.gyro_names, i), set, bounds, i));
    if (i < model.num_gyros()) {
      AdevModelCurve mc{d.gyros.back().label, model.R_rad2_per_s()(i, i), model.Q_rad2_per_s3()(i, i)};
      const auto& terms = model.extra_terms();
      if (i < static_cast<int>(terms.size()) && terms[static_cast<size_t>(i)].any() && set.num_scales() > 1) {
        // The fitted curve with the extra terms (white + RW + each term), tabulated on a fine log grid.
        const double t0 = set.tau_s(0), t1 = set.tau_s(set.num_scales() - 1);
        for (int k = 0; k <= 200; ++k) {
          const double tau = t0 * std::pow(t1 / t0, k / 200.0);
          const double av = mc.r_rad2_per_s / tau + mc.q_rad2_per_s3 * tau / 3.0 +
                            ExtraTermsAllanVariance(terms[static_cast<size_t>(i)], tau, model.sample_period_s());
          mc.tau_s.push_back(tau);
          mc.adev_rad_s.push_back(std::sqrt(std::max(av, 0.0)));
        }
      }
      d.gyro_models.push_back(std::move(mc));
    }
  }
  // Virtual gyros need the cross terms of the set.
  if (set.diagonal_only) return d;
  for (FuserKind kind : {FuserKind::kAverage, FuserKind::kOlc}) {
    FuserOptions fo;
    fo.kind = kind;
    auto f = MakeFuser(fo, model);
    if (!f.ok() || (*f)->weights().size() != g) continue;
    const Eigen::VectorXd c = (*f)->weights();
    d.virtual_measured.push_back(VirtualSeries(set, c, model, (*f)->name()));
    d.virtual_models.push_back({(*f)->name(), (*f)->Predicted().arw_psd_rad2_per_s, (*f)->Predicted().rrw_psd_rad2_per_s3});
  }
  return d;
}

}  // namespace vgyro::tools
