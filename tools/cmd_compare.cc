// `vgyro compare IN --model MODEL.json [--truth TRUTH.json] [--json OUT.json] [--report DIR]`: every
// fuser on the same record; measured (Allan fit of each fused output) against predicted ARW and RRW,
// and against the truth when a true model is given (INTERFACES.md "Comparison report").
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "column_match.h"
#include "commands.h"
#include "scale_cost.h"
#include "model_guard.h"
#include "safety.h"
#include "compare.h"
#include "input_options.h"
#include "kalibr_export.h"
#include "progress.h"
#include "report.h"
#include "text_table.h"
#include "vgyro/allan/allan.h"
#include "vgyro/models/model_io.h"

namespace vgyro::tools {
namespace {

struct CompareArgs {
  std::string input;
  InputArgs in;
  std::string model;
  std::string truth;
  std::string json;
  std::string report;
  std::string kalibr;
  std::string kalibr_fuser = "olc";
  std::vector<std::string> fusers;
  std::string taus = "octave";
  int pinv_drop = 1;
  double regularization = 1e-3;
  double kalman_qw = 0.0;
  double target_tau_s = 0.0;  // olc-tau's design averaging time, s (0: olc-tau not run)
  bool quiet = false;
  bool allow_misfit = false;
  std::string match = "name";  // tools/column_match.h
  bool skip_noise_check = false;
  std::int64_t max_memory_mib = ReadOptions().max_record_bytes >> 20;  // --max-memory
};

Status RunCompare(const CompareArgs& a) {
  const bool progress = !a.quiet;
  ModelReadOptions mro;
  mro.allow_non_psd = true;  // fusers that need a PSD model are skipped with a note
  VGYRO_ASSIGN_OR_RETURN(const ArrayNoiseModel model, LoadModel(a.model, mro));
  VGYRO_RETURN_IF_ERROR(CheckModelForFusion(model, a.model, a.allow_misfit, "vgyro compare"));
  std::optional<ArrayNoiseModel> truth;
  if (!a.truth.empty()) {
    VGYRO_ASSIGN_OR_RETURN(truth, LoadModel(a.truth));
  }
  CompareOptions opt;
  opt.progress = progress;
  opt.taus = a.taus;
  opt.fuser.pinv_drop = a.pinv_drop;
  opt.fuser.regularization = a.regularization;
  opt.fuser.kalman_q_w_rad2_per_s3 = a.kalman_qw;
  opt.fuser.target_tau_s = a.target_tau_s;
  if (!a.fusers.empty()) {
    opt.kinds.clear();
    for (const auto& f : a.fusers) {
      VGYRO_ASSIGN_OR_RETURN(const FuserKind k, ParseFuserKind(f));
      opt.kinds.push_back(k);
    }
  } else if (a.target_tau_s > 0.0) {
    // The default set plus olc-tau, right after olc.
    for (size_t i = 0; i < opt.kinds.size(); ++i) {
      if (opt.kinds[i] == FuserKind::kOlc) {
        opt.kinds.insert(opt.kinds.begin() + static_cast<std::ptrdiff_t>(i) + 1, FuserKind::kOlcTau);
        break;
      }
    }
  }
  VGYRO_RETURN_IF_ERROR(opt.fuser.Validate());
  InputArgs in = a.in;
  in.max_record_bytes = a.max_memory_mib << 20;  // the record alone (ReadRecord refuses it before reading)
  {
    VGYRO_ASSIGN_OR_RETURN(ReadOptions ro, ToReadOptions(in));
    VGYRO_RETURN_IF_ERROR(MatchColumnsToModel(a.input, model, a.match, &ro));
    in.columns = ro.columns;
  }
  auto read = ReadInput(a.input, in, progress);
  if (!read.ok()) return WithMemoryFlag(read.status());
  GyroRecord record = std::move(*read);
  {
    // The record plus the comparison's largest workspace, one fused output of N + 1 doubles (its Allan
    // statistics, and then the gyros', reuse their own storage): refused before it is allocated when the two
    // exceed --max-memory (ReadRecord has already refused a record that alone exceeds it).
    const std::int64_t record_bytes = static_cast<std::int64_t>(record.samples.size()) * 8;
    const std::int64_t need = record_bytes + (static_cast<std::int64_t>(record.samples.cols()) + 1) * 8;
    const auto mib = [](std::int64_t bytes) { return std::to_string((bytes + (std::int64_t{1} << 20) - 1) >> 20); };
    if (need > in.max_record_bytes) {
      return OutOfRangeError(a.input + ": comparing the fusers on this record needs about " +
                             mib(need) + " MiB (the record, " + mib(record_bytes) + " MiB, and one fused output of " +
                             mib((record.samples.cols() + 1) * 8) +
                             " MiB), more than the limit of " + std::to_string(a.max_memory_mib) +
                             " MiB (--max-memory MIB raises it)");
    }
  }
  {
    // The same rule and wording as `vgyro allan`: a grid that runs for minutes (--taus all on a long record)
    // is announced before the work, even with -q (scale_cost.h). compare runs the overlapping estimator.
    auto m = MakeScales(a.taus, record.num_epochs(), AllanEstimator::kOverlapping);
    if (m.ok()) {
      const std::string slow = LongScaleGridWarning(record.num_epochs(), *m, AllanEstimator::kOverlapping);
      if (!slow.empty()) std::cerr << "vgyro compare: warning: " << a.input << ": " << slow << "\n";
    }
  }
  if (!a.skip_noise_check) VGYRO_RETURN_IF_ERROR(CheckNoiseLevel(record.samples, model, a.input));
  // The record is not needed afterwards: the gyros' Allan statistics reuse its storage (peak ~1 + 1/g x the record).
  VGYRO_ASSIGN_OR_RETURN(ComparisonReport rep,
                         CompareFusersConsuming(&record, model, truth ? &*truth : nullptr, opt));
  rep.model_override = ModelOverrideFlag(model);

  // The table goes to stdout unless the JSON does.
  std::ostream& table_out = a.json == "-" ? std::cerr : std::cout;
  table_out << "vgyro compare: " << rep.num_samples << " epochs of " << rep.gyro_names.size() << " gyros at "
            << FormatNumber("%g", 1.0 / rep.sample_period_s) << " Hz, model " << a.model
            << (truth ? ", truth " + a.truth : std::string()) << "\n\n"
            << FormatComparisonTable(rep);
  if (!a.json.empty()) VGYRO_RETURN_IF_ERROR(WriteTextFile(a.json, ComparisonToJson(rep)));
  if (!a.kalibr.empty()) {
    FuserOptions fo = opt.fuser;
    VGYRO_ASSIGN_OR_RETURN(fo.kind, ParseFuserKind(a.kalibr_fuser));
    VGYRO_ASSIGN_OR_RETURN(KalibrGyro k, KalibrForFuser(model, fo, a.model));
    k.model_override = rep.model_override;
    VGYRO_RETURN_IF_ERROR(WriteKalibrYaml(k, a.kalibr));
  }
  if (!a.report.empty()) {
    const std::string body = "Record `" + a.input + "`, model `" + a.model + "`" +
                             (truth ? ", true model `" + a.truth + "`" : std::string()) + ".\n\n## Virtual gyros\n\n" +
                             ComparisonMarkdown(rep) + "\n" + ModelMarkdown(model);
    VGYRO_RETURN_IF_ERROR(WriteReport(a.report, "vgyro compare", body,
                                      ComparisonPlot(rep, model, "Allan deviation: gyros and virtual gyros")));
    Progress::Stage("report written to " + a.report + "/report.md", progress);
  }
  return OkStatus();
}

}  // namespace

void RegisterCompare(CLI::App& app, int* result) {
  auto args = std::make_shared<CompareArgs>();
  CLI::App* sub = app.add_subcommand(
      "compare",
      "Run every fuser on the same record and compare measured ARW/RRW (Allan fit of each fused output) with "
      "the predicted ones, and with the truth when --truth is given");
  sub->add_option("input", args->input, "record file (CSV, binary with .json sidecar, .gz; - = stdin)")->required();
  sub->add_option("--model", args->model, "model JSON the fusers are designed on")->required();
  sub->add_option("--truth", args->truth, "true model JSON (simulated records): adds the fusers' true noise");
  sub->add_option("--json", args->json, "write the comparison JSON here (- = stdout; the table then goes to stderr)");
  sub->add_option("--report", args->report, "write a report (Allan plot SVG + PNG, report.md) into this directory");
  sub->add_option("--kalibr", args->kalibr, "write a Kalibr imu.yaml of one virtual gyro (- = stdout)");
  const std::vector<std::string> kFuserNames = {"average", "diagonal", "olc", "olc-pinv", "olc-reg", "olc-tau",
                                                "kalman"};
  sub->add_option("--kalibr-fuser", args->kalibr_fuser, "the virtual gyro of --kalibr")
      ->check(CLI::IsMember(kFuserNames))
      ->capture_default_str();
  sub->add_option("--fusers", args->fusers,
                  "fusers to run, comma separated (average,diagonal,olc,olc-pinv,olc-reg,olc-tau,kalman; default all, "
                  "olc-tau only with --target-tau)")
      ->delimiter(',')
      ->check(CLI::IsMember(kFuserNames));
  sub->add_option("--taus", args->taus, "Allan scales of the analysis of the fused outputs")->capture_default_str();
  sub->add_option("--pinv-drop", args->pinv_drop, "olc-pinv: smallest singular values of Q dropped (Eq. 54)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  sub->add_option("--regularization", args->regularization, "olc-reg: lambda in Q + lambda tr(Q)/g I")
      ->check(FiniteNonNegative)
      ->capture_default_str();
  sub->add_option("--target-tau", args->target_tau_s,
                  "olc-tau: averaging time, s, at which its weights minimize the output's Allan variance under the "
                  "model; adds olc-tau to the default fusers (required when --fusers or --kalibr-fuser names it)")
      ->check(FinitePositive);
  sub->add_option("--kalman-qw", args->kalman_qw, "kalman: true-rate random-walk PSD, rad^2/s^3 (0 = default)")
      ->check(FiniteNonNegative);
  AddInputOptions(sub, &args->in);
  sub->add_flag("--allow-misfit", args->allow_misfit,
                "use a model whose fit is a misfit or whose rate random walk is not identified (default: exit 4)");
  sub->add_option("--match", args->match,
                  "how record columns map to the model's gyros: name (default) or position")
      ->check(CLI::IsMember({"name", "position"}))
      ->capture_default_str();
  sub->add_flag("--skip-noise-check", args->skip_noise_check,
                "do not compare the record's white-noise level with the model's (> 10x off is an error)");
  sub->add_option("--max-memory", args->max_memory_mib,
                  "MiB the record and the comparison's workspace (one fused output, 1/g of the record) may take; "
                  "beyond it: exit 4 before allocating")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 30))
      ->capture_default_str();
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args, result]() {
    std::vector<NamedPath> outs = {{"--json", args->json}, {"--kalibr", args->kalibr}};
    if (!args->report.empty()) {
      for (const char* f : {"report.md", "allan.svg", "allan.png"}) {
        outs.push_back({"--report", (std::filesystem::path(args->report) / f).string()});
      }
    }
    if (Status c = CheckDistinctPaths({{"input", args->input}, {"--model", args->model}, {"--truth", args->truth}},
                                      outs);
        !c.ok()) {
      std::cerr << "vgyro compare: error: " << c.message() << "\n";
      *result = kExitUsage;
      return;
    }
    const bool wants_tau = args->kalibr_fuser == "olc-tau" ||
                           std::find(args->fusers.begin(), args->fusers.end(), "olc-tau") != args->fusers.end();
    if (wants_tau && !(args->target_tau_s > 0.0)) {
      std::cerr << "vgyro compare: error: olc-tau needs --target-tau SECONDS\n";
      *result = kExitUsage;
      return;
    }
    const Status s = RunCompare(*args);
    *result = s.ok() ? kExitOk : ReportError(s);
  });
}

}  // namespace vgyro::tools
