#include "vgyro/models/model_io.h"

#include <cmath>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

#include <nlohmann/json.hpp>

#include "vgyro/core/units.h"

namespace vgyro {
namespace {

using nlohmann::json;

StatusOr<Eigen::MatrixXd> MatrixFromJson(const json& j, const std::string& key, const std::string& source) {
  if (!j.contains(key)) return InvalidArgumentError(source + ": missing key \"" + key + "\"");
  const json& a = j.at(key);
  if (!a.is_array() || a.empty()) return InvalidArgumentError(source + ": \"" + key + "\" must be a non-empty array of rows");
  const size_t g = a.size();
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
      M(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(k)) = a[i][k].get<double>();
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

}  // namespace

StatusOr<ArrayNoiseModel> ModelFromJson(const std::string& text, const std::string& source,
                                        const ModelReadOptions& options) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for a number overflow
    return InvalidArgumentError(source + ": not valid JSON (" + e.what() + ")");
  }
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
    VGYRO_ASSIGN_OR_RETURN(Eigen::MatrixXd R, MatrixFromJson(j, "R_rad2_per_s", source));
    VGYRO_ASSIGN_OR_RETURN(Eigen::MatrixXd Q, MatrixFromJson(j, "Q_rad2_per_s3", source));
    std::vector<std::string> names;
    if (j.contains("gyros")) {
      if (!j.at("gyros").is_array()) return InvalidArgumentError(source + ": \"gyros\" must be an array of names");
      for (const auto& n : j.at("gyros")) {
        if (!n.is_string()) return InvalidArgumentError(source + ": \"gyros\" must hold strings");
        names.push_back(n.get<std::string>());
      }
    }
    auto made = options.allow_non_psd ? ArrayNoiseModel::CreateUnchecked(T, R, Q, names)
                                      : ArrayNoiseModel::Create(T, R, Q, names);
    if (!made.ok()) return made.status().WithPrefix(source + ": ");
    ArrayNoiseModel model = std::move(made).value();
    if (j.contains("terms")) {
      const json& t = j.at("terms");
      if (!t.is_array() || static_cast<int>(t.size()) != model.num_gyros()) {
        return InvalidArgumentError(source + ": \"terms\" must be an array with one object per gyro");
      }
      std::vector<ExtraNoiseTerms> terms;
      for (const auto& e : t) {
        ExtraNoiseTerms x;
        x.quantization_rad = e.value("quantization_rad", 0.0);
        x.bias_instability_rad_s = e.value("bias_instability_rad_s", 0.0);
        x.gauss_markov_sigma_rad_s = e.value("gauss_markov_sigma_rad_s", 0.0);
        x.gauss_markov_tau_s = e.value("gauss_markov_tau_s", 0.0);
        if (!(x.quantization_rad >= 0) || !(x.bias_instability_rad_s >= 0) || !(x.gauss_markov_sigma_rad_s >= 0) ||
            !(x.gauss_markov_tau_s >= 0)) {
          return InvalidArgumentError(source + ": \"terms\" values must be finite and >= 0");
        }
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
      }
      if (f.contains("identified") && f.at("identified").is_array()) {
        for (const json& e : f.at("identified")) {
          GyroIdentification gi;
          gi.gyro = e.value("gyro", std::string());
          gi.arw = e.value("arw", true);
          gi.rrw = e.value("rrw", true);
          gi.rrw_upper_bound_deg_per_h_sqrt_h = e.value("rrw_upper_bound_deg_per_h_sqrt_h", 0.0);
          gi.rrw_reason = e.value("rrw_reason", std::string());
          if (e.contains("terms")) gi.terms = e.at("terms").get<std::map<std::string, bool>>();
          fit.identified.push_back(std::move(gi));
        }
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
    for (const auto& x : m.extra_terms()) {
      t.push_back({{"quantization_rad", x.quantization_rad},
                   {"bias_instability_rad_s", x.bias_instability_rad_s},
                   {"gauss_markov_sigma_rad_s", x.gauss_markov_sigma_rad_s},
                   {"gauss_markov_tau_s", x.gauss_markov_tau_s}});
    }
    j["terms"] = t;
  }
  const ModelFitInfo& f = m.fit_info();
  if (!f.empty()) {
    j["fit"] = {{"method", f.method},     {"estimator", f.estimator},     {"scales_m", f.scales_m},
                {"iterations", f.iterations}, {"termination", f.termination}, {"cost", f.cost},
                {"chi2_per_dof", f.chi2_per_dof}, {"stderr", f.stderr_by_param}, {"notes", f.notes}};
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
                              {"excluded_scales", excluded}};
    }
    if (!f.identified.empty()) {
      json ids = json::array();
      for (const auto& gi : f.identified) {
        json e = {{"gyro", gi.gyro}, {"arw", gi.arw}, {"rrw", gi.rrw}};
        if (!gi.rrw) {
          e["rrw_upper_bound_deg_per_h_sqrt_h"] = gi.rrw_upper_bound_deg_per_h_sqrt_h;
          e["rrw_reason"] = gi.rrw_reason;
        }
        if (!gi.terms.empty()) e["terms"] = gi.terms;
        ids.push_back(e);
      }
      j["fit"]["identified"] = ids;
    }
  }
  return j.dump(2) + "\n";
}

StatusOr<ArrayNoiseModel> LoadModel(const std::string& path, const ModelReadOptions& options) {
  std::string text;
  if (path == "-") {
    text.assign(std::istreambuf_iterator<char>(std::cin), std::istreambuf_iterator<char>());
  } else {
    std::ifstream in(path, std::ios::binary);
    if (!in) return NotFoundError(path + ": cannot open model file");
    text.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return ModelFromJson(text, path == "-" ? "<stdin>" : path, options);
}

Status SaveModel(const ArrayNoiseModel& model, const std::string& path) {
  const std::string text = ModelToJson(model);
  if (path == "-") {
    std::cout << text;
    return std::cout ? OkStatus() : InternalError("cannot write to standard output");
  }
  std::ofstream out(path, std::ios::binary);
  if (!out) return NotFoundError(path + ": cannot open for writing");
  out << text;
  out.close();
  if (!out) return DataLossError(path + ": write failed");
  return OkStatus();
}

}  // namespace vgyro
