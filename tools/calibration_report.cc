#include "calibration_report.h"

#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "kalibr_export.h"
#include "report.h"
#include "vgyro/filters/fuser.h"

namespace vgyro::tools {

Status WriteCalibrationReport(const CalibrationResult& cal, const std::string& dir, const std::string& source) {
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
                     "```\n\n" + ModelMarkdown(cal.model);
  if (!others.empty()) {
    body += "\n## Notes\n\n";
    for (const auto& n : others) body += "- " + n + "\n";
  }
  const std::string method = cal.model.fit_info().method.empty() ? "model" : cal.model.fit_info().method + " fit";
  return WriteReport(dir, "vgyro calibrate: " + source, body,
                     CalibrationPlot(cal.acov, cal.model, "Allan deviation and fitted model (" + method + ")"));
}

Status WriteCalibrationKalibr(const ArrayNoiseModel& model, const std::string& fuser, const std::string& path,
                              const std::string& source) {
  FuserOptions fo;
  VGYRO_ASSIGN_OR_RETURN(fo.kind, ParseFuserKind(fuser));
  VGYRO_ASSIGN_OR_RETURN(const KalibrGyro k, KalibrForFuser(model, fo, source));
  return WriteKalibrYaml(k, path);
}

}  // namespace vgyro::tools
