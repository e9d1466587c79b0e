// `vgyro plan`: the record duration a calibration needs to reach a target drift efficiency, from a
// model file whose fit block holds the predicted efficiency of its own record (docs/tool.md).
// With eff = 1 / (1 + x), E[x] falls as 1/(record duration) and does not depend on the sample rate
// (docs/calibration.md section 10), so T_needed = T_record (1/E[eff] - 1) / (1/target - 1).
#include <iostream>
#include <memory>
#include <string>

#include "commands.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/model_io.h"

namespace vgyro::tools {
namespace {

struct PlanArgs {
  std::string model;
  double target = 0.95;
};

int RunPlan(const PlanArgs& a) {
  if (!(a.target > 0.0 && a.target < 1.0)) {
    std::cerr << "vgyro plan: --target-efficiency must be in (0, 1)\n";
    return kExitUsage;
  }
  auto m = LoadModel(a.model);
  if (!m.ok()) return ReportError(m.status());
  const ModelFitInfo& f = m->fit_info();
  if (!(f.predicted_efficiency > 0.0) || !(f.record_duration_s > 0.0)) {
    return ReportError(OutOfRangeError(a.model + ": the model's fit block has no predicted_efficiency and "
                                       "record_duration_s (calibrate with --method joint or whittle, with "
                                       "standard errors)"));
  }
  const double need = RecordDurationForEfficiency(f.record_duration_s, f.predicted_efficiency, a.target);
  std::cout.precision(4);
  std::cout << "model " << a.model << " (" << f.method << " fit";
  if (!f.q_structure.empty()) std::cout << ", Q " << f.q_structure;
  std::cout << "): predicted efficiency " << f.predicted_efficiency << " from a record of " << f.record_duration_s
            << " s (" << f.record_duration_s / 3600.0 << " h)\n";
  std::cout << "target efficiency " << a.target << " needs a record of about " << need << " s (" << need / 3600.0
            << " h)";
  if (need <= f.record_duration_s) std::cout << "; the record already suffices";
  std::cout << "\n(asymptotic prediction: with eff = 1/(1 + x), E[x] scales as 1/duration; valid while the record "
               "resolves Q)\n";
  return kExitOk;
}

}  // namespace

void RegisterPlan(CLI::App& app, int* result) {
  auto args = std::make_shared<PlanArgs>();
  CLI::App* cmd = app.add_subcommand(
      "plan", "Record duration needed to reach a target drift efficiency of the OLC weights, from a calibrated model.");
  cmd->add_option("--model", args->model, "calibrated model (JSON with a fit block)")->required();
  cmd->add_option("--target-efficiency", args->target, "target E[eff] in (0, 1)")->capture_default_str();
  cmd->callback([args, result]() { *result = RunPlan(*args); });
}

}  // namespace vgyro::tools
