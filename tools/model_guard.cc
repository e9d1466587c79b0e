#include "model_guard.h"

#include <iostream>
#include <sstream>

namespace vgyro::tools {

std::string ModelOverrideFlag(const ArrayNoiseModel& model) {
  std::string flag;
  for (const auto& f : model.fit_info().OverrideFlags()) flag += (flag.empty() ? "" : ",") + f;
  return flag;
}

std::string ModelOverrideReason(const ArrayNoiseModel& model) {
  const ModelFitInfo& f = model.fit_info();
  std::ostringstream os;
  os.precision(4);
  if (f.adequacy.misfit()) {
    os << "the fit is a misfit (chi2 = " << f.adequacy.chi2 << " for " << f.adequacy.dof << " dof, p = " << f.adequacy.p_value
       << " < " << f.adequacy.significance;
    if (!f.adequacy.worst_gyros.empty()) {
      os << "; worst gyros";
      for (const auto& g : f.adequacy.worst_gyros) os << " " << g;
    }
    os << ")";
  }
  std::string sep = f.adequacy.misfit() ? "; " : "";
  if (!f.adequacy.computed && !f.adequacy_error.empty()) {
    os << sep << "the model's adequacy could not be assessed (" << f.adequacy_error << ")";
    sep = "; ";
  }
  std::string unid_arw, unid;
  for (const auto& g : f.identified) {
    if (!g.arw) unid_arw += (unid_arw.empty() ? "" : ", ") + g.gyro;
    if (!g.rrw) unid += (unid.empty() ? "" : ", ") + g.gyro;
  }
  if (!unid_arw.empty()) {
    os << sep << "white noise (ARW) not identified for " << unid_arw;
    sep = "; ";
  }
  if (!unid.empty()) os << sep << "rate random walk not identified for " << unid;
  return os.str();
}

Status CheckModelForFusion(const ArrayNoiseModel& model, const std::string& path, bool allow, const std::string& command,
                           const std::string& used_option) {
  const std::string flag = ModelOverrideFlag(model);
  if (flag.empty()) return OkStatus();
  if (allow) {
    std::cerr << command << ": warning: " << path << ": " << ModelOverrideReason(model)
              << "; used anyway (" << used_option << "), the outputs carry model_override = " << flag << "\n";
    return OkStatus();
  }
  return OutOfRangeError(path + ": " + ModelOverrideReason(model) +
                         "; a virtual gyro designed on it would promise a drift the data does not support. Refit (e.g. "
                         "a longer record), or pass --allow-misfit to use it anyway");
}

}  // namespace vgyro::tools
