#include "calibration_report.h"

#include "kalibr_export.h"
#include "report.h"
#include "vgyro/filters/fuser.h"

namespace vgyro::tools {

Status WriteCalibrationReport(const CalibrationResult& cal, const std::string& dir, const std::string& source) {
  std::string body = "Record `" + source + "`: " + std::to_string(cal.acov.num_samples) + " samples, " +
                     std::to_string(cal.model.num_gyros()) + " gyros.\n\n## Summary\n\n```\n" +
                     FormatCalibrationSummary(cal) + "```\n\n" + ModelMarkdown(cal.model);
  if (!cal.notes.empty()) {
    body += "\n## Notes\n\n";
    for (const auto& n : cal.notes) body += "- " + n + "\n";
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
