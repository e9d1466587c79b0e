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
      fit.predicted_efficiency = f.value("predicted_efficiency", 0.0);
      fit.record_duration_s = f.value("record_duration_s", 0.0);
      fit.q_structure = f.value("q_structure", std::string());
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
    if (f.predicted_efficiency > 0.0) {
      j["fit"]["predicted_efficiency"] = f.predicted_efficiency;
      j["fit"]["record_duration_s"] = f.record_duration_s;
    }
    if (!f.q_structure.empty()) j["fit"]["q_structure"] = f.q_structure;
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
