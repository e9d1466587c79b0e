// `vgyro demo [--out-dir DIR]`: the main job on the embedded 6-gyro reference array (MATH.md §8).
// Simulates N epochs, calibrates them with both methods (the paper's Algorithms 1-2 and the joint fit),
// runs every fuser on the record with the joint model, and prints what a navigation engineer needs:
// per virtual gyro the weights, ARW and RRW predicted / measured / true, and the drift gain over the
// plain average. Writes the models, the comparison JSON, a Kalibr imu.yaml of the OLC virtual gyro and
// a report (Allan plot SVG + PNG, report.md) into DIR.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "cmd_imu.h"
#include "commands.h"
#include "compare.h"
#include "demo_large_array.h"
#include "kalibr_export.h"
#include "progress.h"
#include "report.h"
#include "text_table.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

namespace vgyro::tools {
namespace {

struct DemoArgs {
  std::string out_dir = "vgyro-demo";
  std::int64_t samples = std::int64_t{1} << 20;
  std::uint64_t seed = 1;
  bool quiet = false;
  bool write_record = false;
  std::int64_t large_array_samples = LargeArrayDemoOptions{}.samples;  // 0: no large-array section
};

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

struct MethodSummary {
  std::string method;
  std::string estimator;
  double seconds = 0.0;
  double r_rel_err = 0.0;       // mean |R_ii - R_ii,true| / R_ii,true
  double q_rel_err = 0.0;       // mean over i <= j of |Q_ij - Q_ij,true| / sqrt(Q_ii,true Q_jj,true)
  double efficiency = NAN;      // OLC drift efficiency under the true Q
  double true_gain = NAN;       // true drift of the average / true drift of this model's OLC
  bool q_psd = true;
  std::string termination;
};

// One calibration of the demo record (calib layer: Allan covariances on octaves with the method's
// default estimator, then the paper's Algorithms 1-2 or the joint fit).
struct DemoFit {
  CalibrationResult cal;
  double seconds = 0.0;
};

StatusOr<DemoFit> Calibrate(const GyroRecord& record, CalibrationMethod method) {
  const auto t0 = std::chrono::steady_clock::now();
  CalibrationOptions options;
  options.method = method;
  DemoFit out;
  VGYRO_ASSIGN_OR_RETURN(out.cal, CalibrateRecord(record, options));
  out.seconds = Seconds(t0);
  return out;
}

MethodSummary Summarize(const ArrayNoiseModel& model, const ArrayNoiseModel& truth, double seconds) {
  MethodSummary s;
  s.method = model.fit_info().method;
  s.estimator = model.fit_info().estimator;
  s.seconds = seconds;
  s.q_psd = model.is_psd();
  s.termination = model.fit_info().termination;
  const int g = truth.num_gyros();
  const Eigen::MatrixXd& R = model.R_rad2_per_s();
  const Eigen::MatrixXd& Q = model.Q_rad2_per_s3();
  const Eigen::MatrixXd& Rt = truth.R_rad2_per_s();
  const Eigen::MatrixXd& Qt = truth.Q_rad2_per_s3();
  int n = 0;
  for (int i = 0; i < g; ++i) {
    s.r_rel_err += std::abs(R(i, i) - Rt(i, i)) / Rt(i, i) / g;
    for (int j = i; j < g; ++j, ++n) s.q_rel_err += std::abs(Q(i, j) - Qt(i, j)) / std::sqrt(Qt(i, i) * Qt(j, j));
  }
  s.q_rel_err /= n;
  auto eff = DriftEfficiency(Q, Qt);
  if (eff.ok()) s.efficiency = *eff;
  auto c = OlcWeights(Q);
  if (c.ok()) {
    const Eigen::VectorXd avg = Eigen::VectorXd::Constant(g, 1.0 / g);
    s.true_gain = avg.dot(Qt * avg) / c->dot(Qt * *c);
  }
  return s;
}

std::string CalibrationTable(const std::vector<MethodSummary>& methods) {
  std::vector<TableRow> rows;
  for (const auto& m : methods) {
    rows.push_back({m.method, m.estimator, FormatNumber("%.2f s", m.seconds), FormatNumber("%.1f %%", 100 * m.r_rel_err),
                    FormatNumber("%.1f %%", 100 * m.q_rel_err), m.q_psd ? "yes" : "NO",
                    FormatNumber("%.3f", m.efficiency), FormatNumber("%.2f", m.true_gain)});
  }
  return AlignTable({"method", "estimator", "time", "R error", "Q error", "Q PSD", "OLC efficiency", "OLC gain (true)"},
                    rows);
}

const char* kCalibrationLegend =
    "R error: mean |R_ii - R_ii,true| / R_ii,true; Q error: mean over i <= j of |Q_ij - Q_ij,true| / "
    "sqrt(Q_ii Q_jj)_true; OLC efficiency: [1/(1'Q\u207b\u00b91)] / (c'Qc) with c the OLC weights of the fitted Q "
    "and Q the true one (1 = optimal); OLC gain: true drift of the average over the true drift of those weights.";

Status RunDemo(const DemoArgs& a) {
  const bool progress = !a.quiet;
  const auto t_start = std::chrono::steady_clock::now();
  const ArrayNoiseModel truth = ReferenceSixGyroModel();
  if (a.samples < 1024) return InvalidArgumentError("--samples must be at least 1024 (got " + std::to_string(a.samples) + ")");
  VGYRO_RETURN_IF_ERROR(EnsureDirectory(a.out_dir));
  const std::filesystem::path dir(a.out_dir);
  auto path = [&dir](const char* name) { return (dir / name).string(); };

  // 1. Simulate.
  auto t0 = std::chrono::steady_clock::now();
  VGYRO_ASSIGN_OR_RETURN(const GyroRecord record, SimulateDemoRecord(truth, a.samples, a.seed, "simulating", progress));
  const double t_sim = Seconds(t0);
  if (a.write_record) {
    VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<RecordWriter> w,
                           RecordWriter::Open(path("record.bin"), record.gyro_names, record.sample_period_s, {}));
    VGYRO_RETURN_IF_ERROR(w->Append(record.samples));
    VGYRO_RETURN_IF_ERROR(w->Close());
  }

  // 2. Calibrate with both methods.
  std::vector<MethodSummary> methods;
  std::optional<CalibrationResult> joint;
  for (CalibrationMethod method : {CalibrationMethod::kPaper, CalibrationMethod::kJoint}) {
    const bool paper = method == CalibrationMethod::kPaper;
    Progress::Stage(std::string("calibrating (") + CalibrationMethodName(method) + ")", progress);
    VGYRO_ASSIGN_OR_RETURN(DemoFit fit, Calibrate(record, method));
    methods.push_back(Summarize(fit.cal.model, truth, fit.seconds));
    VGYRO_RETURN_IF_ERROR(SaveModel(fit.cal.model, path(paper ? "model_paper.json" : "model_joint.json")));
    if (!paper) joint = std::move(fit.cal);
  }
  VGYRO_RETURN_IF_ERROR(SaveModel(truth, path("model_true.json")));

  // 3. Every fuser on the record, designed on the joint model, measured and checked against the truth.
  t0 = std::chrono::steady_clock::now();
  CompareOptions copt;
  copt.progress = progress;
  VGYRO_ASSIGN_OR_RETURN(const ComparisonReport rep, CompareFusers(record, joint->model, &truth, copt));
  const double t_cmp = Seconds(t0);
  VGYRO_RETURN_IF_ERROR(WriteTextFile(path("comparison.json"), ComparisonToJson(rep)));

  // 4. Exports and report.
  FuserOptions olc;
  olc.kind = FuserKind::kOlc;
  VGYRO_ASSIGN_OR_RETURN(const KalibrGyro kalibr, KalibrForFuser(joint->model, olc, path("model_joint.json")));
  VGYRO_RETURN_IF_ERROR(WriteKalibrYaml(kalibr, path("imu_olc.yaml")));

  // Virtual IMU (issue 18): a 3-axis array, fused to a body rate (cmd_imu.cc).
  VGYRO_ASSIGN_OR_RETURN(const std::string imu_section, VirtualImuDemoSection(a.seed));

  // Large array (issue 16): 28 gyros with common drift factors, the drift gain each calibration realizes.
  std::string large_section;
  double t_large = 0.0;
  if (a.large_array_samples != 0) {
    t0 = std::chrono::steady_clock::now();
    LargeArrayDemoOptions lo;
    lo.samples = a.large_array_samples;
    lo.seed = a.seed;
    lo.progress = progress;
    lo.out_dir = a.out_dir;
    VGYRO_ASSIGN_OR_RETURN(large_section, LargeArrayDemoSection(lo));
    t_large = Seconds(t0);
  }

  std::ostringstream head;
  head << "Simulated the 6-gyro reference array of MATH.md §8: " << a.samples << " epochs at "
       << FormatNumber("%g", 1.0 / truth.sample_period_s()) << " Hz (" << FormatNumber("%.1f", a.samples * truth.sample_period_s() / 3600.0)
       << " h), seed " << a.seed << ".";
  std::ostringstream md;
  md << head.str() << "\n\n## Calibration (the truth is known)\n\n```\n" << CalibrationTable(methods) << "```\n\n"
     << kCalibrationLegend << "\n\n## Virtual gyros (fusers designed on the joint model)\n\n"
     << ComparisonMarkdown(rep) << "\n" << ModelMarkdown(joint->model) << "\n## Virtual IMU\n\n```\n" << imu_section
     << "```\n";
  if (!large_section.empty()) md << "\n## Large array\n\n```\n" << large_section << "```\n";
  ComparisonPlotOptions popt;
  popt.fusers = {"average", "diagonal", "olc", "kalman"};
  VGYRO_RETURN_IF_ERROR(WriteReport(a.out_dir, "vgyro demo: 6-gyro reference array", md.str(),
                                    ComparisonPlot(rep, joint->model, "6-gyro array: gyros and virtual gyros", popt),
                                    {"model_true.json", "model_paper.json", "model_joint.json", "comparison.json",
                                     "imu_olc.yaml"}));

  // 5. The summary on stdout.
  std::cout << "vgyro demo: " << head.str() << "\n\n"
            << "Calibration (simulated, so the truth is known):\n"
            << CalibrationTable(methods) << WrapText(kCalibrationLegend) << "\n"
            << "Virtual gyros from the joint model (" << rep.fusers.size() << " fusers on the same record):\n"
            << FormatComparisonTable(rep) << "\n"
            << imu_section << "\n"
            << (large_section.empty() ? "" : large_section + "\n")
            << "Timing: simulate " << FormatNumber("%.2f", t_sim) << " s, calibrate paper "
            << FormatNumber("%.2f", methods[0].seconds) << " s + joint " << FormatNumber("%.2f", methods[1].seconds)
            << " s, fuse and analyse " << FormatNumber("%.2f", t_cmp) << " s"
            << (large_section.empty() ? "" : ", large array " + FormatNumber("%.1f", t_large) + " s") << ", total " << FormatNumber("%.1f", Seconds(t_start))
            << " s.\n"
            << "Wrote " << a.out_dir << "/: report.md, allan.png, allan.svg, model_{true,paper,joint}.json, comparison.json, "
            << "imu_olc.yaml (Kalibr)" << (a.write_record ? ", record.bin" : "")
            << (large_section.empty() ? "" : ", large_model_{true,joint,joint_full_r,joint_full_r_auto,whittle}.json")
            << ".\n";
  return OkStatus();
}

}  // namespace

void RegisterDemo(CLI::App& app, int* result) {
  auto args = std::make_shared<DemoArgs>();
  CLI::App* sub = app.add_subcommand(
      "demo",
      "Simulate the embedded 6-gyro reference array, calibrate it (paper and joint), fuse it with every fuser, "
      "print the comparison table and write models, comparison JSON, Kalibr yaml and a report; then a 28-gyro "
      "array: the drift gain each calibration method realizes against the possible one");
  sub->add_option("--out-dir", args->out_dir, "directory for the files (created if missing)")->capture_default_str();
  sub->add_option("--samples", args->samples, "number of epochs to simulate (T = 1 s)")
      ->check(CLI::Range(std::int64_t{1024}, std::int64_t{1} << 30))
      ->capture_default_str();
  sub->add_option("--seed", args->seed, "simulator seed")->capture_default_str();
  sub->add_option("--large-array-samples", args->large_array_samples,
                  "epochs of the large-array section (28 gyros, common drift factors, 100 Hz; 0 = leave it out)")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1} << 27))
      ->capture_default_str();
  sub->add_flag("--write-record", args->write_record,
                "also write the simulated record as DIR/record.bin (+ .json sidecar), e.g. for vgyro compare");
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args, result]() {
    const Status s = RunDemo(*args);
    *result = s.ok() ? kExitOk : ReportError(s);
  });
}

}  // namespace vgyro::tools
