// `vgyro demo`'s large-array section (demo_large_array.h).
#include "demo_large_array.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <cmath>
#include <optional>
#include <sstream>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "progress.h"
#include "text_table.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/large_reference_array.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

namespace vgyro::tools {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// One calibration of the section: its name, the options, and what the table shows of it.
struct LargeArrayMethod {
  std::string name;
  std::string file;  // the model file in LargeArrayDemoOptions::out_dir
  CalibrationOptions options;
};

// The array's white noise is correlated (20 % common): the joint fits are shown with their default diagonal R and
// with --full-r; the whittle fit tests the white noise and fits a full R by itself.
std::vector<LargeArrayMethod> Methods() {
  std::vector<LargeArrayMethod> out;
  out.push_back({"joint (default: full Q, diagonal R)", "large_model_joint.json", {}});
  CalibrationOptions joint_full_r;
  joint_full_r.joint.full_r = true;
  out.push_back({"joint --full-r", "large_model_joint_full_r.json", joint_full_r});
  CalibrationOptions joint_auto = joint_full_r;
  joint_auto.joint.q_structure = QStructure::kAuto;
  out.push_back({"joint --full-r --q-structure auto", "large_model_joint_full_r_auto.json", joint_auto});
  CalibrationOptions whittle;
  // Defaults: the factor rank by BIC, that factor model against the full Q by AIC, R by the white-noise
  // correlation test (vgyro/calib/whittle.h).
  whittle.method = CalibrationMethod::kWhittle;
  out.push_back({"whittle (defaults)", "large_model_whittle.json", whittle});
  return out;
}

std::string StructureText(const ModelFitInfo& fit) {
  if (fit.q_structure == "factor") return "factor r = " + std::to_string(fit.q_factors.cols());
  return fit.q_structure.empty() ? "full" : fit.q_structure;
}

}  // namespace

StatusOr<GyroRecord> SimulateDemoRecord(const ArrayNoiseModel& model, std::int64_t samples, std::uint64_t seed,
                                        const std::string& what, bool progress) {
  SimulatorOptions so;
  so.seed = seed;
  VGYRO_ASSIGN_OR_RETURN(ArraySimulator sim, ArraySimulator::Create(model, so));
  GyroRecord record;
  record.sample_period_s = model.sample_period_s();
  record.gyro_names = model.gyro_names();
  record.samples.resize(model.num_gyros(), samples);
  Progress p(what, samples, progress);
  constexpr Eigen::Index kChunk = 1 << 16;
  for (Eigen::Index k = 0; k < samples; k += kChunk) {
    const Eigen::Index n = std::min<Eigen::Index>(kChunk, samples - k);
    sim.Generate(record.samples.middleCols(k, n));
    p.Update(k + n);
  }
  return record;
}

StatusOr<std::string> LargeArrayDemoSection(const LargeArrayDemoOptions& options) {
  if (options.num_gyros < 2) return InvalidArgumentError("the large array needs at least 2 gyros");
  if (options.samples < 4096) {
    return InvalidArgumentError("--large-array-samples must be 0 (no large-array section) or at least 4096 (got " +
                                std::to_string(options.samples) + ")");
  }
  const int g = options.num_gyros;
  const ArrayNoiseModel truth = ReferenceLargeArrayModel(g);
  const Eigen::MatrixXd& qt = truth.Q_rad2_per_s3();
  const Eigen::VectorXd avg = Eigen::VectorXd::Constant(g, 1.0 / g);
  const double avg_drift = avg.dot(qt * avg);
  VGYRO_ASSIGN_OR_RETURN(const double best_drift, InverseOnesQuadratic(qt));
  const double possible_gain = avg_drift / best_drift;

  Progress::Stage("large array: simulating " + std::to_string(g) + " gyros x " + std::to_string(options.samples) +
                      " epochs",
                  options.progress);
  VGYRO_ASSIGN_OR_RETURN(const GyroRecord record, SimulateDemoRecord(truth, options.samples, options.seed,
                                                                    "large array: simulating", options.progress));
  const double hours = static_cast<double>(options.samples) * truth.sample_period_s() / 3600.0;
  const std::filesystem::path dir(options.out_dir);
  if (!options.out_dir.empty()) VGYRO_RETURN_IF_ERROR(SaveModel(truth, (dir / "large_model_true.json").string()));

  std::vector<TableRow> rows;
  rows.push_back({"plain average", "-", "-", "-", "1.00", "-", "-", "-"});
  std::vector<std::string> failures;
  for (const LargeArrayMethod& m : Methods()) {
    Progress::Stage("large array: calibrating, " + m.name, options.progress);
    const auto t0 = std::chrono::steady_clock::now();
    CalibrationOptions copt = m.options;
    copt.require_identified_q = false;  // the table says what is identified; the section never stops on it
    auto cal = CalibrateRecord(record, copt);
    const double seconds = Seconds(t0);
    if (!cal.ok()) {
      rows.push_back({m.name, "failed", FormatNumber("%.1f s", seconds), "-", "-", "-", "-", "-"});
      failures.push_back(m.name + ": " + cal.status().message());
      continue;
    }
    const ArrayNoiseModel& model = cal->model;
    if (!options.out_dir.empty()) VGYRO_RETURN_IF_ERROR(SaveModel(model, (dir / m.file).string()));
    std::string efficiency = "-", gain = "-";
    auto c = OlcWeights(model.Q_rad2_per_s3());
    if (c.ok()) {
      const double drift = c->dot(qt * *c);
      efficiency = FormatNumber("%.3f", best_drift / drift);
      gain = FormatNumber("%.1f", avg_drift / drift);
    } else {
      failures.push_back(m.name + ": no OLC weights (" + c.status().message() + ")");
    }
    const bool tested = cal->adequacy.has_value();
    const bool misfit = tested && !cal->adequacy->adequate;
    std::string predicted = "-", plan = "-";
    if (cal->predicted_efficiency != 0.0) {
      // First order in the fit's covariance and conditional on the chosen Q structure: flagged below
      // kPredictedEfficiencyReliable (docs/calibration.md §10) and when the model does not fit the statistics.
      const std::string flag = misfit ? " (m)" : cal->predicted_efficiency < kPredictedEfficiencyReliable ? " (*)" : "";
      predicted = FormatNumber("%.3f", cal->predicted_efficiency) + flag;
      const double need_s = RecordDurationForEfficiency(cal->record_duration_s, cal->predicted_efficiency, 0.95);
      if (std::isfinite(need_s) && need_s > 0.0) plan = FormatNumber("%.0f h", need_s / 3600.0) + flag;
    }
    const std::string verdict = !tested ? "not tested" : misfit ? "MISFIT" : "adequate";
    rows.push_back({m.name, StructureText(model.fit_info()), FormatNumber("%.1f s", seconds), efficiency, gain, predicted,
                    plan, verdict});
  }
  rows.push_back({"true model (possible)", "-", "-", "1.000", FormatNumber("%.1f", possible_gain), "-", "-", "-"});

  std::ostringstream os;
  os << "Large array: " << g << " gyros whose drift is dominated by two common factors with varied loadings, "
     << "white noise 20 % common (ReferenceLargeArrayModel), "
     << options.samples << " epochs at " << FormatNumber("%g", 1.0 / truth.sample_period_s()) << " Hz ("
     << FormatNumber("%.1f", hours) << " h), seed " << options.seed << ". OLC weights from each calibration, judged "
     << "under the true model:\n"
     << AlignTable({"calibration", "Q structure", "time", "efficiency", "drift gain", "predicted E[eff]",
                    "record for 0.95", "verdict"},
                   rows);
  os << WrapText("efficiency: the true drift of the optimal weights over the true drift of the fitted ones (1 = "
                 "optimal); drift gain: the true drift (RRW PSD) of the plain average over that of the weights; "
                 "predicted E[eff]: the fit's own expectation of that efficiency, and the record "
                 "duration it says would reach 0.95 (`vgyro plan`), given the chosen Q structure; (*) = below " +
                     FormatNumber("%.1f", kPredictedEfficiencyReliable) +
                     ", where the prediction is rough; (m) = from a model the adequacy test "
                 "rejects. verdict: the fit's model-adequacy test (whittle: each gyro's Allan variances).")
     << "\n";
  for (const std::string& f : failures) os << "  " << f << "\n";
  return os.str();
}

}  // namespace vgyro::tools
