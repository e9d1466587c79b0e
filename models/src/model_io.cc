#include "vgyro/models/model_io.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Eigenvalues>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

#include <nlohmann/json.hpp>

#include "json_strict.h"
#include "vgyro/core/atomic_file.h"
#include "vgyro/core/units.h"

namespace vgyro {
namespace {

using nlohmann::json;

StatusOr<Eigen::MatrixXd> MatrixFromJson(const json& j, const std::string& key, const std::string& source,
                                         int max_gyros) {
  if (!j.contains(key)) return InvalidArgumentError(source + ": missing key \"" + key + "\"");
  const json& a = j.at(key);
  if (!a.is_array() || a.empty()) return InvalidArgumentError(source + ": \"" + key + "\" must be a non-empty array of rows");
  const size_t g = a.size();
  // Checked before the g x g allocation (ModelReadOptions::max_gyros).
  if (g > static_cast<size_t>(max_gyros)) {
    return InvalidArgumentError(source + ": \"" + key + "\" has " + std::to_string(g) + " rows, more than the limit of " +
                                std::to_string(max_gyros) + " gyros (ModelReadOptions::max_gyros)");
  }
  Eigen::MatrixXd M(g, g);
  for (size_t i = 0; i < g; ++i) {
    if (!a[i].is_array() || a[i].size() != g) {
      return InvalidArgumentError(source + ": \"" + key + "\" row " + std::to_string(i) + " must have " +
                                  std::to_string(g) + " numbers");
    }
    for (size_t k = 0; k < g; ++k) {
      if (!a[i][k].is_number()) {
        return InvalidArgumentError(source + ": \"" + key + "\"[" + std::to_string(i) + "][" + std::to_string(k) +
                                    "] is not a number");
      }
      const double v = a[i][k].get<double>();
      if (!std::isfinite(v)) {
        return InvalidArgumentError(source + ": \"" + key + "\"[" + std::to_string(i) + "][" + std::to_string(k) +
                                    "] is not finite");
      }
      if (i == k && v < 0) {
        return InvalidArgumentError(source + ": \"" + key + "\"[" + std::to_string(i) + "][" + std::to_string(i) +
                                    "] = " + std::to_string(v) + " is a negative variance");
      }
      M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) = v;
    }
  }
  return M;
}

json MatrixToJson(const Eigen::MatrixXd& M) {
  json a = json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index k = 0; k < M.cols(); ++k) row.push_back(M(i, k));
    a.push_back(row);
  }
  return a;
}

// Parses JSON text and refuses duplicate keys in any object (json_strict.h).
StatusOr<json> ParseStrict(const std::string& text, const std::string& source) {
  std::string duplicate;
  VGYRO_ASSIGN_OR_RETURN(json j, internal::ParseJsonNotingDuplicates(text, source, &duplicate));
  if (!duplicate.empty()) {
    return InvalidArgumentError(source + ": key \"" + duplicate + "\" appears twice in one object");
  }
  return j;
}

// Gyro names: valid UTF-8, no control character, quote or comma (they become CSV header names).
Status CheckName(const std::string& n, const std::string& source) {
  if (n.empty()) return InvalidArgumentError(source + ": \"gyros\" holds an empty name");
  size_t i = 0;
  while (i < n.size()) {
    const auto c = static_cast<unsigned char>(n[i]);
    if (c < 0x20 || c == 0x7f || c == '"' || c == ',') {
      return InvalidArgumentError(source + ": gyro name '" + n.substr(0, 40) +
                                  "' contains a control character, a quote or a comma");
    }
    int len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
    if (len == 0 || i + static_cast<size_t>(len) > n.size()) {
      return InvalidArgumentError(source + ": gyro name is not valid UTF-8");
    }
    for (int k = 1; k < len; ++k) {
      if ((static_cast<unsigned char>(n[i + static_cast<size_t>(k)]) & 0xc0) != 0x80) {
        return InvalidArgumentError(source + ": gyro name is not valid UTF-8");
      }
    }
    i += static_cast<size_t>(len);
  }
  return OkStatus();
}

// One per-gyro extra-terms object (the model's "terms" and "fit.term_upper_bounds" entries): every
// field optional (0 = absent), finite and >= 0.
StatusOr<ExtraNoiseTerms> TermsFromJson(const json& e, const std::string& source, const char* key) {
  if (!e.is_object()) return InvalidArgumentError(source + ": \"" + key + "\" entries must be objects");
  ExtraNoiseTerms x;
  struct Field {
    const char* name;
    double ExtraNoiseTerms::*member;
  };
  const Field fields[] = {{"quantization_rad", &ExtraNoiseTerms::quantization_rad},
                          {"bias_instability_rad_s", &ExtraNoiseTerms::bias_instability_rad_s},
                          {"gauss_markov_sigma_rad_s", &ExtraNoiseTerms::gauss_markov_sigma_rad_s},
                          {"gauss_markov_tau_s", &ExtraNoiseTerms::gauss_markov_tau_s},
                          {"rate_ramp_rad_s2", &ExtraNoiseTerms::rate_ramp_rad_s2}};
  for (const Field& f : fields) {
    if (!e.contains(f.name)) continue;
    const json& v = e.at(f.name);
    if (!v.is_number()) {
      return InvalidArgumentError(source + ": \"" + key + "\"." + f.name + " must be a number");
    }
    x.*f.member = v.get<double>();
    if (!std::isfinite(x.*f.member) || !(x.*f.member >= 0)) {
      return InvalidArgumentError(source + ": \"" + key + "\" values must be finite and >= 0 (" + f.name + ")");
    }
  }
  return x;
}

json TermsToJson(const ExtraNoiseTerms& x) {
  return {{"quantization_rad", x.quantization_rad},
          {"bias_instability_rad_s", x.bias_instability_rad_s},
          {"gauss_markov_sigma_rad_s", x.gauss_markov_sigma_rad_s},
          {"gauss_markov_tau_s", x.gauss_markov_tau_s},
          {"rate_ramp_rad_s2", x.rate_ramp_rad_s2}};
}

}  // namespace

StatusOr<ArrayNoiseModel> ModelFromJson(const std::string& text, const std::string& source,
                                        const ModelReadOptions& options) {
  VGYRO_ASSIGN_OR_RETURN(json j, ParseStrict(text, source));
  try {
    if (!j.is_object()) return InvalidArgumentError(source + ": a model file must be a JSON object");
    if (!j.contains("format") || j.at("format") != "vgyro-model") {
      return InvalidArgumentError(source + ": \"format\" must be \"vgyro-model\"");
    }
    if (!j.contains("version") || !j.at("version").is_number_integer() || j.at("version").get<int>() != 1) {
      return InvalidArgumentError(source + ": unsupported \"version\" (this reader knows version 1)");
    }
    if (!j.contains("sample_period_s") || !j.at("sample_period_s").is_number()) {
      return InvalidArgumentError(source + ": missing or non-numeric \"sample_period_s\"");
    }
    const double T = j.at("sample_period_s").get<double>();
    VGYRO_ASSIGN_OR_RETURN(Eigen::MatrixXd R, MatrixFromJson(j, "R_rad2_per_s", source, options.max_gyros));
    VGYRO_ASSIGN_OR_RETURN(Eigen::MatrixXd Q, MatrixFromJson(j, "Q_rad2_per_s3", source, options.max_gyros));
    std::vector<std::string> names;
    if (j.contains("gyros")) {
      if (!j.at("gyros").is_array()) return InvalidArgumentError(source + ": \"gyros\" must be an array of names");
      for (const auto& n : j.at("gyros")) {
        if (!n.is_string()) return InvalidArgumentError(source + ": \"gyros\" must hold strings");
        VGYRO_RETURN_IF_ERROR(CheckName(n.get<std::string>(), source));
        names.push_back(n.get<std::string>());
      }
    }
    auto made = options.allow_non_psd ? ArrayNoiseModel::CreateUnchecked(T, R, Q, names)
                                      : ArrayNoiseModel::Create(T, R, Q, names);
    if (!made.ok()) return made.status().WithPrefix(source + ": ");
    if (options.allow_non_psd) {
      // The one exception allow_non_psd makes is an indefinite Q (the paper's Algorithm 2): R, the white-noise
      // covariance, must still be PSD, or every fused variance w' R w / T could come out negative.
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(made->R_rad2_per_s(), Eigen::EigenvaluesOnly);
      const double lmax = es.eigenvalues().cwiseAbs().maxCoeff();
      if (es.info() != Eigen::Success || es.eigenvalues().minCoeff() < -1e-12 * lmax) {
        return FailedPreconditionError(source + ": \"R_rad2_per_s\" is not positive semidefinite (smallest "
                                       "eigenvalue " + std::to_string(es.eigenvalues().minCoeff()) + ")");
      }
    }
    ArrayNoiseModel model = std::move(made).value();
    if (j.contains("terms")) {
      const json& t = j.at("terms");
      if (!t.is_array() || static_cast<int>(t.size()) != model.num_gyros()) {
        return InvalidArgumentError(source + ": \"terms\" must be an array with one object per gyro");
      }
      std::vector<ExtraNoiseTerms> terms;
      for (const auto& e : t) {
        VGYRO_ASSIGN_OR_RETURN(ExtraNoiseTerms x, TermsFromJson(e, source, "terms"));
        terms.push_back(x);
      }
      model.set_extra_terms(std::move(terms));
    }
    if (j.contains("fit") && j.at("fit").is_object()) {
      const json& f = j.at("fit");
      ModelFitInfo fit;
      fit.method = f.value("method", std::string());
      fit.estimator = f.value("estimator", std::string());
      if (f.contains("scales_m")) fit.scales_m = f.at("scales_m").get<std::vector<double>>();
      fit.iterations = f.value("iterations", 0);
      fit.termination = f.value("termination", std::string());
      fit.cost = f.value("cost", 0.0);
      fit.chi2_per_dof = f.value("chi2_per_dof", 0.0);
      if (f.contains("stderr")) fit.stderr_by_param = f.at("stderr").get<std::map<std::string, double>>();
      if (f.contains("notes")) fit.notes = f.at("notes").get<std::vector<std::string>>();
      fit.adequacy_error = f.value("adequacy_error", std::string());
      if (f.contains("adequacy") && f.at("adequacy").is_object()) {
        const json& a = f.at("adequacy");
        ModelAdequacyInfo& ad = fit.adequacy;
        ad.computed = true;
        ad.verdict = a.value("verdict", std::string());
        if (ad.verdict != "adequate" && ad.verdict != "misfit") {
          return InvalidArgumentError(source + ": \"fit.adequacy.verdict\" must be \"adequate\" or \"misfit\"");
        }
        ad.test = a.value("test", std::string());
        ad.covariance = a.value("covariance", std::string());
        ad.chi2 = a.value("chi2", 0.0);
        ad.dof = a.value("dof", 0);
        ad.num_entries = a.value("num_entries", 0);
        ad.num_parameters = a.value("num_parameters", 0);
        ad.p_value = a.value("p_value", 1.0);
        ad.significance = a.value("significance", 0.01);
        ad.se_inflation = a.value("se_inflation", 1.0);
        if (a.contains("covariance_calibration") && a.at("covariance_calibration").is_object()) {
          const json& c = a.at("covariance_calibration");
          ad.covariance_replicates = c.value("replicates", 0);
          ad.covariance_scale = c.value("scale", 1.0);
          ad.covariance_scale_stderr = c.value("scale_stderr", 0.0);
          ad.chi2_uncalibrated = c.value("chi2_uncalibrated", 0.0);
          if (ad.covariance_replicates < 0 || !(ad.covariance_scale > 0.0) || !std::isfinite(ad.covariance_scale)) {
            return InvalidArgumentError(source + ": \"fit.adequacy.covariance_calibration\" needs replicates >= 0 and a "
                                        "finite scale > 0");
          }
        }
        if (a.contains("worst_gyros")) ad.worst_gyros = a.at("worst_gyros").get<std::vector<std::string>>();
        if (a.contains("worst_tau_s")) ad.worst_tau_s = a.at("worst_tau_s").get<std::vector<double>>();
        if (a.contains("standardized_residuals") && a.at("standardized_residuals").is_object()) {
          const json& z = a.at("standardized_residuals");
          if (z.contains("tau_s")) ad.residual_tau_s = z.at("tau_s").get<std::vector<double>>();
          if (z.contains("pairs")) ad.residual_pairs = z.at("pairs").get<std::vector<std::vector<int>>>();
          if (z.contains("z")) ad.residual_z = z.at("z").get<std::vector<std::vector<double>>>();
        }
        if (a.contains("excluded_scales") && a.at("excluded_scales").is_array()) {
          for (const json& e : a.at("excluded_scales")) {
            ad.excluded_tau_s.push_back(e.value("tau_s", 0.0));
            ad.excluded_reasons.push_back(e.value("reason", std::string()));
          }
        }
        if (a.contains("biased_scales_kept") && a.at("biased_scales_kept").is_number_integer()) {
          ad.biased_scales_kept = std::max(0, a.at("biased_scales_kept").get<int>());
        }
      }
      if (f.contains("identified") && f.at("identified").is_array()) {
        for (const json& e : f.at("identified")) {
          GyroIdentification gi;
          gi.gyro = e.value("gyro", std::string());
          gi.arw = e.value("arw", true);
          gi.rrw = e.value("rrw", true);
          gi.arw_upper_bound_deg_per_sqrt_h = e.value("arw_upper_bound_deg_per_sqrt_h", 0.0);
          gi.arw_reason = e.value("arw_reason", std::string());
          gi.arw_biased = e.value("arw_biased", false);
          gi.arw_bias_reason = e.value("arw_bias_reason", std::string());
          // The key's first spelling (before the unit suffixes were made one) is still read and written.
          gi.rrw_upper_bound_deg_per_h_per_sqrt_h =
              e.value("rrw_upper_bound_deg_per_h_per_sqrt_h", e.value("rrw_upper_bound_deg_per_h_sqrt_h", 0.0));
          gi.rrw_reason = e.value("rrw_reason", std::string());
          if (e.contains("terms")) gi.terms = e.at("terms").get<std::map<std::string, bool>>();
          fit.identified.push_back(std::move(gi));
        }
      }
      if (f.contains("term_selection") && f.at("term_selection").is_array()) {
        for (const json& e : f.at("term_selection")) {
          TermSelectionInfo ts;
          ts.term = e.value("term", std::string());
          ts.candidate = e.value("candidate", false);
          ts.selected = e.value("selected", false);
          ts.chi2_improvement = e.value("chi2_improvement", 0.0);
          ts.dof = e.value("dof", 0);
          ts.p_value = e.value("p_value", 1.0);
          ts.note = e.value("note", std::string());
          fit.term_selection.push_back(std::move(ts));
        }
      }
      if (f.contains("term_upper_bounds") && f.at("term_upper_bounds").is_array()) {
        for (const json& e : f.at("term_upper_bounds")) {
          VGYRO_ASSIGN_OR_RETURN(ExtraNoiseTerms x, TermsFromJson(e, source, "fit.term_upper_bounds"));
          fit.term_upper_bounds.push_back(x);
        }
      }
      fit.predicted_efficiency = f.value("predicted_efficiency", 0.0);
      fit.record_duration_s = f.value("record_duration_s", 0.0);
      fit.olc_drift_predicted_rad2_per_s3 = f.value("olc_drift_predicted_rad2_per_s3", 0.0);
      fit.q_structure = f.value("q_structure", std::string());
      if (f.contains("frequency_mask") && f.at("frequency_mask").is_object()) {
        const json& fm = f.at("frequency_mask");
        FrequencyMaskInfo& mk = fit.frequency_mask;
        mk.computed = true;
        mk.enabled = fm.value("enabled", false);
        mk.bins_total = fm.value("bins_total", 0);
        mk.bins_kept = fm.value("bins_kept", 0);
        mk.frequencies_total = fm.value("frequencies_total", 0LL);
        mk.frequencies_kept = fm.value("frequencies_kept", 0LL);
        mk.colour_cutoff_hz = fm.value("colour_cutoff_hz", 0.0);
        if (mk.bins_kept < 0 || mk.bins_kept > mk.bins_total || mk.frequencies_kept < 0 ||
            mk.frequencies_kept > mk.frequencies_total) {
          return InvalidArgumentError(source + ": \"fit.frequency_mask\" needs 0 <= bins_kept <= bins_total and "
                                      "0 <= frequencies_kept <= frequencies_total");
        }
        if (fm.contains("bands") && fm.at("bands").is_array()) {
          for (const json& e : fm.at("bands")) {
            FrequencyMaskInfo::Band b;
            b.kind = e.value("kind", std::string());
            b.low_hz = e.value("low_hz", 0.0);
            b.high_hz = e.value("high_hz", 0.0);
            b.bins = e.value("bins", 0);
            b.frequencies = e.value("frequencies", 0LL);
            b.reason = e.value("reason", std::string());
            mk.bands.push_back(std::move(b));
          }
        }
      }
      if (f.contains("q_factors_rad_per_s1_5") && f.contains("q_specific_rad2_per_s3")) {
        const auto rows = f.at("q_factors_rad_per_s1_5").get<std::vector<std::vector<double>>>();
        const auto spec = f.at("q_specific_rad2_per_s3").get<std::vector<double>>();
        const size_t r = rows.empty() ? 0 : rows[0].size();
        fit.q_factors.resize(static_cast<Eigen::Index>(rows.size()), static_cast<Eigen::Index>(r));
        for (size_t i = 0; i < rows.size(); ++i) {
          if (rows[i].size() != r) return InvalidArgumentError(source + ": \"q_factors_rad_per_s1_5\" rows differ in length");
          for (size_t k = 0; k < r; ++k) fit.q_factors(i, k) = rows[i][k];
        }
        fit.q_specific = Eigen::Map<const Eigen::VectorXd>(spec.data(), static_cast<Eigen::Index>(spec.size()));
      }
      model.set_fit_info(std::move(fit));
    }
    return model;
  } catch (const json::exception& e) {
    return InvalidArgumentError(source + ": " + e.what());
  }
}

std::string ModelToJson(const ArrayNoiseModel& m) {
  json j;
  j["format"] = "vgyro-model";
  j["version"] = 1;
  j["sample_period_s"] = m.sample_period_s();
  j["gyros"] = m.gyro_names();
  j["R_rad2_per_s"] = MatrixToJson(m.R_rad2_per_s());
  j["Q_rad2_per_s3"] = MatrixToJson(m.Q_rad2_per_s3());
  // Informative, redundant keys for people reading the file.
  json info;
  info["R_per_sample_rad2_per_s2"] = MatrixToJson(m.R_per_sample());
  info["Q_per_sample_rad2_per_s2"] = MatrixToJson(m.Q_per_sample());
  json arw = json::array(), rrw = json::array();
  for (int i = 0; i < m.num_gyros(); ++i) {
    arw.push_back(PsdToArwDegPerSqrtH(std::max(0.0, m.R_rad2_per_s()(i, i))));
    rrw.push_back(PsdToRrwDegPerHPerSqrtH(std::max(0.0, m.Q_rad2_per_s3()(i, i))));
  }
  info["arw_deg_per_sqrt_h"] = arw;
  info["rrw_deg_per_h_per_sqrt_h"] = rrw;
  info["is_psd"] = m.is_psd();
  j["datasheet"] = info;
  if (!m.extra_terms().empty()) {
    json t = json::array();
    for (const auto& x : m.extra_terms()) t.push_back(TermsToJson(x));
    j["terms"] = t;
  }
  const ModelFitInfo& f = m.fit_info();
  if (!f.empty()) {
    j["fit"] = {{"method", f.method},     {"estimator", f.estimator},     {"scales_m", f.scales_m},
                {"iterations", f.iterations}, {"termination", f.termination}, {"cost", f.cost},
                {"chi2_per_dof", f.chi2_per_dof}, {"stderr", f.stderr_by_param}, {"notes", f.notes}};
    if (!f.adequacy_error.empty()) j["fit"]["adequacy_error"] = f.adequacy_error;
    const ModelAdequacyInfo& ad = f.adequacy;
    if (ad.computed) {
      json excluded = json::array();
      for (size_t k = 0; k < ad.excluded_tau_s.size(); ++k) {
        excluded.push_back({{"tau_s", ad.excluded_tau_s[k]},
                            {"reason", k < ad.excluded_reasons.size() ? ad.excluded_reasons[k] : std::string()}});
      }
      j["fit"]["adequacy"] = {{"verdict", ad.verdict},
                              {"test", ad.test},
                              {"covariance", ad.covariance},
                              {"chi2", ad.chi2},
                              {"dof", ad.dof},
                              {"num_entries", ad.num_entries},
                              {"num_parameters", ad.num_parameters},
                              {"p_value", ad.p_value},
                              {"significance", ad.significance},
                              {"se_inflation", ad.se_inflation},
                              {"worst_gyros", ad.worst_gyros},
                              {"worst_tau_s", ad.worst_tau_s},
                              {"standardized_residuals",
                               {{"tau_s", ad.residual_tau_s}, {"pairs", ad.residual_pairs}, {"z", ad.residual_z}}},
                              {"excluded_scales", excluded},
                              {"biased_scales_kept", ad.biased_scales_kept}};
      if (ad.covariance_replicates > 0) {
        j["fit"]["adequacy"]["covariance_calibration"] = {{"replicates", ad.covariance_replicates},
                                                          {"scale", ad.covariance_scale},
                                                          {"scale_stderr", ad.covariance_scale_stderr},
                                                          {"chi2_uncalibrated", ad.chi2_uncalibrated}};
      }
    }
    if (!f.identified.empty()) {
      json ids = json::array();
      for (const auto& gi : f.identified) {
        json e = {{"gyro", gi.gyro}, {"arw", gi.arw}, {"rrw", gi.rrw}};
        if (!gi.rrw) {
          e["rrw_upper_bound_deg_per_h_per_sqrt_h"] = gi.rrw_upper_bound_deg_per_h_per_sqrt_h;
          e["rrw_upper_bound_deg_per_h_sqrt_h"] = gi.rrw_upper_bound_deg_per_h_per_sqrt_h;  // old spelling, kept
          e["rrw_reason"] = gi.rrw_reason;
        }
        if (!gi.arw) {
          e["arw_upper_bound_deg_per_sqrt_h"] = gi.arw_upper_bound_deg_per_sqrt_h;
          e["arw_reason"] = gi.arw_reason;
        }
        if (gi.arw_biased) {
          e["arw_biased"] = true;
          e["arw_bias_reason"] = gi.arw_bias_reason;
        }
        if (!gi.terms.empty()) e["terms"] = gi.terms;
        ids.push_back(e);
      }
      j["fit"]["identified"] = ids;
    }
    if (!f.term_selection.empty()) {
      json ts = json::array();
      for (const auto& t : f.term_selection) {
        json e = {{"term", t.term},         {"candidate", t.candidate}, {"selected", t.selected},
                  {"chi2_improvement", t.chi2_improvement}, {"dof", t.dof}, {"p_value", t.p_value}};
        if (!t.note.empty()) e["note"] = t.note;
        ts.push_back(e);
      }
      j["fit"]["term_selection"] = ts;
    }
    if (!f.term_upper_bounds.empty()) {
      json tb = json::array();
      for (const auto& x : f.term_upper_bounds) tb.push_back(TermsToJson(x));
      j["fit"]["term_upper_bounds"] = tb;
    }
    if (f.predicted_efficiency > 0.0) {
      j["fit"]["predicted_efficiency"] = f.predicted_efficiency;
      j["fit"]["record_duration_s"] = f.record_duration_s;
    }
    if (f.olc_drift_predicted_rad2_per_s3 > 0.0) {
      j["fit"]["olc_drift_predicted_rad2_per_s3"] = f.olc_drift_predicted_rad2_per_s3;
    }
    if (!f.q_structure.empty()) j["fit"]["q_structure"] = f.q_structure;
    if (f.frequency_mask.computed) {
      const FrequencyMaskInfo& mk = f.frequency_mask;
      json bands = json::array();
      for (const auto& b : mk.bands) {
        bands.push_back({{"kind", b.kind}, {"low_hz", b.low_hz}, {"high_hz", b.high_hz}, {"bins", b.bins},
                         {"frequencies", b.frequencies}, {"reason", b.reason}});
      }
      j["fit"]["frequency_mask"] = {{"enabled", mk.enabled},
                                    {"bins_total", mk.bins_total},
                                    {"bins_kept", mk.bins_kept},
                                    {"frequencies_total", mk.frequencies_total},
                                    {"frequencies_kept", mk.frequencies_kept},
                                    {"colour_cutoff_hz", mk.colour_cutoff_hz},
                                    {"bands", bands}};
    }
    if (f.q_specific.size() > 0) {
      json rows = json::array();
      for (Eigen::Index i = 0; i < f.q_factors.rows(); ++i) {
        json row = json::array();
        for (Eigen::Index k = 0; k < f.q_factors.cols(); ++k) row.push_back(f.q_factors(i, k));
        rows.push_back(row);
      }
      j["fit"]["q_factors_rad_per_s1_5"] = rows;
      j["fit"]["q_specific_rad2_per_s3"] = std::vector<double>(f.q_specific.data(), f.q_specific.data() + f.q_specific.size());
    }
  }
  // Names are validated as UTF-8 where they are read; `replace` keeps a bad byte from throwing here.
  return j.dump(2, ' ', false, json::error_handler_t::replace) + "\n";
}

StatusOr<ArrayNoiseModel> LoadModel(const std::string& path, const ModelReadOptions& options) {
  std::string text;
  std::istream* in = &std::cin;
  std::ifstream file;
  if (path != "-") {
    file.open(path, std::ios::binary);
    if (!file) return NotFoundError(path + ": cannot open model file");
    in = &file;
  }
  // Bounded read (ModelReadOptions::max_file_bytes): a model is a few kB.
  char buf[65536];
  while (*in) {
    in->read(buf, sizeof buf);
    text.append(buf, static_cast<size_t>(in->gcount()));
    if (text.size() > options.max_file_bytes) {
      return InvalidArgumentError((path == "-" ? std::string("<stdin>") : path) + ": model file larger than " +
                                  std::to_string(options.max_file_bytes) + " bytes (ModelReadOptions::max_file_bytes)");
    }
  }
  return ModelFromJson(text, path == "-" ? "<stdin>" : path, options);
}

Status SaveModel(const ArrayNoiseModel& model, const std::string& path) {
  const std::string text = ModelToJson(model);
  if (path == "-") {
    std::cout << text << std::flush;
    return std::cout ? OkStatus() : DataLossError("<stdout>: write failed");
  }
  return WriteFileAtomically(path, text);
}

}  // namespace vgyro
