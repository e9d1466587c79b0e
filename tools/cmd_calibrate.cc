// `vgyro calibrate`: fit the array noise model to a record (INTERFACES.md) and write the model JSON
// with its "fit" block. Progress and the summary go to standard error; the model to -o.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>

#include "calibrate_stream.h"
#include "calibration_report.h"
#include "calibration_summary.h"
#include "commands.h"
#include "scale_cost.h"
#include "safety.h"
#include "segments.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/output_file.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"
#include "vgyro/models/model_io.h"

namespace vgyro::tools {
namespace {

// --streaming auto streams a whittle calibration from files of this size on (2 million doubles: below it the
// memory hardly matters, and the model is bit for bit the library's CalibrateRecord).
constexpr std::uintmax_t kStreamFileBytes = std::uintmax_t{16} << 20;

struct CalibrateArgs {
  std::string input;
  std::string method = "joint";
  std::string estimator;  // empty: the method's default
  std::string taus = "octave";
  std::string out;
  std::string report_dir;
  std::string kalibr;
  double sample_rate_hz = 0.0;
  std::string rate_unit = "rad/s";
  std::string input_kind = "rate";
  std::vector<std::string> columns;
  bool full_r = false;
  bool diagonal_r = false;
  bool extra_terms = false;
  std::vector<std::string> terms;    // --terms: these extra terms, each required
  std::string q_structure;           // full | factor | auto; empty: the method's default (joint full, whittle auto)
  int factor_rank = -1;              // factor: fixed rank (< 0: selected)
  double taper_fraction = 0.03;      // whittle
  bool no_frequency_mask = false;    // whittle: fit every frequency bin (no line or colour band left out)
  bool allow_unidentified = false;
  bool allow_misfit = false;
  bool quiet = false;
  std::string streaming = "auto";  // --streaming: auto | on | off
  std::int64_t max_memory_mib = ReadOptions().max_record_bytes >> 20;  // --max-memory
  RealRecordArgs real;  // --map, --scale, --full-scale, --segments, ... (tools/segments.h)
};

// After the calibration (whole or streamed): the warnings, the model file, --kalibr, the report and the summary.
int WriteCalibration(const CalibrateArgs& a, StatusOr<CalibrationResult> cal, const TimingReport& timing) {
  if (!cal.ok()) return ReportError(cal.status());
  const bool timing_unusual = timing.gaps > 0 || timing.rate_changes > 0;
  // A misfit is a warning even with --quiet: the model file carries it (fit.adequacy), and fuse,
  // compare and --kalibr refuse such a model unless --allow-misfit is given.
  if (cal->adequacy && !cal->adequacy->adequate) {
    std::cerr << "vgyro calibrate: warning: " << cal->adequacy->Summary(cal->acov.gyro_names) << "\n";
  }
  // So is a fit on scales the screen found biased (too few unbiased ones left): its ARW carries the lines'
  // and the coloured noise's power (the notes in the model file name them).
  const std::string kept_biased = ScreenKeptBiasedScalesWarning(*cal);
  if (!kept_biased.empty()) std::cerr << "vgyro calibrate: warning: " << kept_biased << "\n";
  const std::string whittle_misfit = WhittleMisfitWarning(*cal);
  if (!whittle_misfit.empty()) std::cerr << "vgyro calibrate: warning: " << whittle_misfit << "\n";
  if (timing_unusual) {
    // Also in the model file (fit.notes), where a reader of the model sees it.
    ModelFitInfo fit = cal->model.fit_info();
    fit.notes.push_back("input timing: " + timing.Summary());
    cal->model.set_fit_info(std::move(fit));
  }
  Status s = SaveModel(cal->model, a.out);
  if (!s.ok()) return ReportError(s);
  if (!a.kalibr.empty()) {
    // The OLC virtual gyro designed on the fitted model (tools/calibration_report.h, also used by compare).
    // --allow-unidentified covers an unidentified RRW (the user asked for such a model), not a misfit.
    const bool allow = a.allow_misfit || (a.allow_unidentified && !cal->model.fit_info().adequacy.misfit());
    s = WriteCalibrationKalibr(cal->model, "olc", a.kalibr, a.input, allow);
    if (!s.ok()) return ReportError(s);
  }
  const std::string summary = FormatCalibrationSummary(*cal);
  if (!a.report_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(a.report_dir, ec);
    if (ec) return ReportError(InvalidArgumentError(a.report_dir + ": cannot create: " + ec.message()));
    s = WriteFileAtomically(a.report_dir + "/calibration.txt", summary);
    if (!s.ok()) return ReportError(s);
    // The Allan plot (SVG + PNG) and the Markdown page with the tables.
    s = WriteCalibrationReport(*cal, a.report_dir, a.input);
    if (!s.ok()) return ReportError(s);
    if (!a.quiet) std::cerr << "vgyro calibrate: report in " << a.report_dir << "/ (report.md, allan.svg, allan.png)\n";
  }
  if (!a.quiet) std::cerr << summary;
  return kExitOk;
}

int RunCalibrate(const CalibrateArgs& a) {
  std::vector<NamedPath> outs = {{"-o", a.out}, {"--kalibr", a.kalibr}};
  if (!a.report_dir.empty()) {
    for (const char* f : {"calibration.txt", "report.md", "allan.svg", "allan.png"}) {
      outs.push_back({"--report", (std::filesystem::path(a.report_dir) / f).string()});
    }
  }
  if (Status s = CheckDistinctPaths({{"input", a.input}}, outs); !s.ok()) {
    std::cerr << "vgyro calibrate: error: " << s.message() << "\n";
    return kExitUsage;
  }
  ReadOptions ro;
  ro.sample_rate_hz = a.sample_rate_hz;
  auto unit = ParseRateUnit(a.rate_unit);
  if (!unit.ok()) {
    std::cerr << "vgyro calibrate: --rate-unit: " << unit.status().message() << "\n";
    return kExitUsage;
  }
  ro.rate_unit = *unit;
  ro.input = a.input_kind == "angle" ? InputKind::kAngle : InputKind::kRate;
  ro.columns = a.columns;
  ro.max_record_bytes = a.max_memory_mib << 20;
  if (Status adj = AdjustReadOptions(a.real, &ro); !adj.ok()) {
    std::cerr << "vgyro calibrate: " << adj.message() << "\n";
    return kExitUsage;
  }

  CalibrationOptions opt;
  auto method = ParseCalibrationMethod(a.method);
  if (!method.ok()) {
    std::cerr << "vgyro calibrate: --method: " << method.status().message() << "\n";
    return kExitUsage;
  }
  opt.method = *method;
  if (!a.estimator.empty()) {
    auto e = ParseAllanEstimator(a.estimator);
    if (!e.ok()) {
      std::cerr << "vgyro calibrate: --estimator: " << e.status().message() << "\n";
      return kExitUsage;
    }
    opt.estimator = *e;
  }
  opt.taus = a.taus;
  opt.joint.full_r = a.full_r;
  opt.joint.extra_terms = a.extra_terms || !a.terms.empty();
  if (!a.terms.empty()) {
    // --terms: exactly these candidates, each one required (exit 4 when the data do not support it).
    opt.joint.extra_term_candidates.clear();
    for (const std::string& t : a.terms) {
      auto f = ParseExtraTermFamily(t);
      if (!f.ok()) {
        std::cerr << "vgyro calibrate: --terms: " << f.status().message() << "\n";
        return kExitUsage;
      }
      opt.joint.extra_term_candidates.push_back(*f);
      opt.joint.required_terms.push_back(*f);
    }
  }
  opt.whittle.full_r = a.full_r;
  opt.whittle.select_r = !a.diagonal_r;
  opt.whittle.factor_rank = a.factor_rank;
  opt.whittle.taper_fraction = a.taper_fraction;
  opt.whittle.mask.enabled = !a.no_frequency_mask;
  opt.joint.factor_rank = a.factor_rank;
  if (!a.q_structure.empty()) {
    auto qs = ParseQStructure(a.q_structure);
    if (!qs.ok()) {
      std::cerr << "vgyro calibrate: --q-structure: " << qs.status().message() << "\n";
      return kExitUsage;
    }
    opt.whittle.q_structure = *qs;
    opt.joint.q_structure = *qs;
  }
  if (a.factor_rank >= 0 && a.q_structure != "factor") {
    std::cerr << "vgyro calibrate: --factor-rank needs --q-structure factor\n";
    return kExitUsage;
  }
  if (opt.method != CalibrationMethod::kJoint && opt.joint.extra_terms) {
    std::cerr << "vgyro calibrate: --extra-terms and --terms need --method joint\n";
    return kExitUsage;
  }
  opt.require_identified_q = !a.allow_unidentified;
  if (!a.quiet) opt.progress = [](const std::string& s) { std::cerr << "vgyro calibrate: " << s << "\n"; };

  if (a.streaming == "on" && !StreamableCalibration(a.input, ro, a.real, opt) && !a.quiet) {
    std::cerr << "vgyro calibrate: " << a.input << ": read whole: --streaming needs --method whittle, rate input from "
              << "a file (not standard input), and no --segments, --map, --scale, --full-scale or --accel-columns\n";
  }
  if (a.streaming != "off" && StreamableCalibration(a.input, ro, a.real, opt)) {
    // The whittle method on a large record: streamed from the file (tools/calibrate_stream.h), the samples held
    // in single precision; the record is read whole instead when it needs the whole-record path.
    std::error_code ec;
    const auto size = std::filesystem::file_size(a.input, ec);
    if (a.streaming == "on" || (!ec && size >= kStreamFileBytes)) {
      auto st = CalibrateStreamed(a.input, ro, a.real, opt, ro.max_record_bytes, a.quiet ? nullptr : &std::cerr);
      if (!st.ok()) return ReportError(WithMemoryFlag(st.status()));
      if (st->result) {
        const bool unusual = st->timing.gaps > 0 || st->timing.rate_changes > 0;
        if (!a.quiet || unusual) {
          std::cerr << "vgyro calibrate: " << (a.quiet ? "warning: " : "") << a.input << ": " << st->timing.Summary()
                    << "\n";
        }
        return WriteCalibration(a, std::move(*st->result), st->timing);
      }
      if (!a.quiet) std::cerr << "vgyro calibrate: " << a.input << ": read whole: " << st->fallback_reason << "\n";
    }
  }
  TimingReport timing;
  // The time column (CSV) only serves the static detector (gaps, segments, messages): held compactly and exactly.
  TimeColumn times;
  auto rec = ReadRecord(a.input, ro, &timing, &times);
  if (!rec.ok()) return ReportError(WithMemoryFlag(rec.status()));
  const bool timing_unusual = timing.gaps > 0 || timing.rate_changes > 0;
  if (!a.quiet || timing_unusual) {
    std::cerr << "vgyro calibrate: " << (a.quiet ? "warning: " : "") << a.input << ": " << timing.Summary() << "\n";
  }
  {
    // The record plus the calibration's largest workspace, refused before it is allocated when the two exceed
    // --max-memory (ReadRecord has already refused a record that alone exceeds it). The whole-record joint and
    // paper fits work in place (CalibrateRecordConsuming): the workspace is the static detector's window
    // statistics or one gyro row, whichever is larger, plus the --accel-columns rows (PrepareRecord maps and
    // compacts the gyros in the record's storage). --segments, a --map with more gyros than columns read, the
    // whittle method and angle input are counted with one more record-sized array (e.g. a mapped copy);
    // conservative for angle input and for --segments with the overlapping estimator, which work in the
    // record's storage (tools/segments.cc, CalibrateSegmentedRecordConsuming).
    const std::int64_t n = rec->samples.cols();
    const std::int64_t record_bytes = static_cast<std::int64_t>(rec->samples.size()) * 8;
    const std::int64_t times_bytes = static_cast<std::int64_t>(rec->time_s.size()) * 8 + times.bytes();
    const bool in_place = opt.method != CalibrationMethod::kWhittle && a.real.segments.empty() &&
                          static_cast<Eigen::Index>(a.real.map.size()) <= rec->samples.rows() &&
                          rec->kind == InputKind::kRate;
    const std::int64_t workspace =
        in_place
            ? std::max<std::int64_t>(8 * n, StaticDetectorBytes(n, rec->samples.rows(), rec->sample_period_s, a.real)) +
                  8 * n * static_cast<std::int64_t>(a.real.accel_columns.size())
            : record_bytes + 8 * n;
    const std::int64_t need = record_bytes + times_bytes + workspace;
    const auto mib = [](std::int64_t bytes) { return std::to_string((bytes + (std::int64_t{1} << 20) - 1) >> 20); };
    if (need > ro.max_record_bytes) {
      return ReportError(OutOfRangeError(
          a.input + ": calibrating this record needs about " + mib(need) + " MiB (the record, " +
          mib(record_bytes + times_bytes) + " MiB, and " +
          (in_place ? "the static detector's workspace, " : "one more array of its size for the Allan statistics, ") +
          mib(workspace) + " MiB), more than the limit of " + std::to_string(a.max_memory_mib) +
          " MiB (--max-memory MIB raises it)"));
    }
  }
  if (opt.method != CalibrationMethod::kWhittle) {
    // The same rule and wording as `vgyro allan`: a grid that runs for minutes (--taus all on a long record)
    // is announced before the work, even with -q (scale_cost.h). The whittle method uses no Allan grid.
    const AllanEstimator est = opt.estimator.value_or(
        opt.method == CalibrationMethod::kPaper ? AllanEstimator::kNonOverlapping : AllanEstimator::kOverlapping);
    const std::int64_t n_rate = rec->num_epochs() - (rec->kind == InputKind::kAngle ? 1 : 0);
    auto m = MakeScales(opt.taus, n_rate, est);
    if (m.ok()) {
      const std::string slow = LongScaleGridWarning(n_rate, *m, est);
      if (!slow.empty()) std::cerr << "vgyro calibrate: warning: " << a.input << ": " << slow << "\n";
    }
  }
  auto cal = CalibrateRealRecord(std::move(*rec), a.real, RateUnitToRadPerS(ro.rate_unit), opt,
                                 a.quiet ? nullptr : &std::cerr, std::move(times));
  return WriteCalibration(a, std::move(cal), timing);
}

}  // namespace

void RegisterCalibrate(CLI::App& app, int* result) {
  auto args = std::make_shared<CalibrateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate",
      "Fit the array noise model (R, Q; optionally extra terms) to a record's Allan covariances: the paper's "
      "Algorithms 1-2 (--method paper) or the joint whitened fit (--method joint, default). Writes the "
      "vgyro-model JSON with its fit block.");
  cmd->add_option("input", args->input, "record (CSV or binary, optionally .gz; '-' = stdin)")->required();
  cmd->add_option("--method", args->method,
                  "paper | joint | whittle (spectral maximum likelihood of the differenced record, "
                  "docs/calibration.md section 7)")
      ->check(CLI::IsMember({"paper", "joint", "whittle"}))
      ->capture_default_str();
  cmd->add_option("--estimator", args->estimator,
                  "overlapping | nonoverlapping (default: overlapping for joint, nonoverlapping for paper)")
      ->check(CLI::IsMember({"overlapping", "nonoverlapping"}));
  cmd->add_option("--taus", args->taus, "scales: octave, decade, all, K/decade or m1,m2,...")->capture_default_str();
  cmd->add_option("-o,--output", args->out, "model file (JSON; '-' = stdout)")->required();
  cmd->add_option("--report", args->report_dir, "directory for the report: allan.svg/png (measured ADEV with bounds, fitted curves, virtual gyros), report.md, calibration.txt");
  cmd->add_option("--kalibr", args->kalibr, "also write a Kalibr IMU yaml (the OLC virtual gyro's noise)");
  cmd->add_option("--sample-rate", args->sample_rate_hz, "Hz (required when the file has no time column)")->check(FinitePositive);
  cmd->add_option("--rate-unit", args->rate_unit, "rad/s | deg/s | deg/h")->capture_default_str();
  cmd->add_option("--input", args->input_kind, "rate | angle")
      ->check(CLI::IsMember({"rate", "angle"}))
      ->capture_default_str();
  cmd->add_option("--columns", args->columns, "gyro columns to use, by name")->delimiter(',');
  auto* full_r = cmd->add_flag("--full-r", args->full_r, "fit a full (correlated) white-noise matrix R (joint, whittle)");
  cmd->add_flag("--diagonal-r", args->diagonal_r,
                "whittle: fit a diagonal R without testing (default: a full R when the white-noise cross-correlations "
                "reject a diagonal one; joint fits a diagonal R unless --full-r)")
      ->excludes(full_r);
  cmd->add_option("--q-structure", args->q_structure,
                  "joint, whittle: Q unstructured (full), a factor model F F' + D with its rank selected (factor), "
                  "or the better of the two (auto); default: full for joint, auto for whittle")
      ->check(CLI::IsMember({"full", "factor", "auto"}));
  cmd->add_option("--factor-rank", args->factor_rank, "joint, whittle, --q-structure factor: this rank instead of the selection")
      ->check(CLI::Range(0, 64));
  cmd->add_option("--taper-fraction", args->taper_fraction, "whittle: Tukey taper fraction")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_flag("--no-frequency-mask", args->no_frequency_mask,
                "whittle: fit every frequency bin (by default the bins of spectral lines and of the short-tau colour "
                "band above a cutoff are left out; docs/calibration.md)");
  cmd->add_flag("--extra-terms", args->extra_terms,
                "also fit quantization, bias instability, Gauss-Markov and rate ramp per gyro, keeping the families "
                "the data support (backward elimination, likelihood ratio at 1 %; joint)");
  cmd->add_option("--terms", args->terms,
                  "fit exactly these extra terms (comma-separated: quantization, bias_instability, gauss_markov, "
                  "rate_ramp); each must be supported by the data, else exit 4 (--allow-unidentified: note only)")
      ->delimiter(',');
  cmd->add_flag("--allow-unidentified", args->allow_unidentified,
                "write a model even when no gyro's rate random walk is identified (default: exit 4)");
  cmd->add_flag("--allow-misfit", args->allow_misfit,
                "write --kalibr even when the fit is a misfit or RRW is not identified (default: exit 4; the yaml "
                "then carries the flag)");
  AddRealRecordOptions(cmd, &args->real);
  cmd->add_option("--max-memory", args->max_memory_mib,
                  "MiB the record and the calibration's workspace may take (the whole-record joint and paper fits: "
                  "a fraction of the record; --segments, --map, --accel-columns, whittle: about 1x more); beyond it: "
                  "exit 4 before allocating")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 30))
      ->capture_default_str();
  cmd->add_option("--streaming", args->streaming,
                  "whittle: stream the record from its file, its samples held in single precision (half the memory "
                  "of the whole record; auto: files of 16 MiB or more; a record with gaps, missing samples or motion "
                  "is read whole)")
      ->check(CLI::IsMember({"auto", "on", "off"}))
      ->capture_default_str();
  cmd->add_flag("-q,--quiet", args->quiet, "no progress or summary on standard error");
  cmd->callback([args, result]() { *result = RunCalibrate(*args); });
}

}  // namespace vgyro::tools
