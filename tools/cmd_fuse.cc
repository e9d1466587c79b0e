// `vgyro fuse`: the virtual-gyro output of a record, one row per input epoch (INTERFACES.md), streamed
// chunk by chunk through a vgyro::filters Fuser, so any record length works in constant memory.
//
// Output CSV columns: t_s, rate_rad_s (fused rate), variance_rad2_per_s2 (predicted variance of
// rate - true rate), gyros_used (count), gyros_used_mask (bit i = model gyro i), status
// (all | subset | fallback | none). With --allow-missing, NaN gyro cells are missing samples (the
// fusers' dropout handling, docs/fusion.md); without it they are an error, as for every other command.
#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cmd_imu.h"
#include "column_match.h"
#include "commands.h"
#include "model_guard.h"
#include "safety.h"
#include "vgyro/core/output_file.h"
#include "vgyro/core/record_io.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/min_drift_weights.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/theory.h"

namespace vgyro::tools {
namespace {

struct FuseArgs {
  std::string input;
  std::string model_path;
  std::string fuser = "olc";
  std::string out;
  double sample_rate_hz = 0.0;
  std::string rate_unit = "rad/s";
  std::string input_kind = "rate";
  std::vector<std::string> columns;
  double q_w = 0.0;
  bool steady_state = false;
  std::string kalman_gm = "states";   // kalman: the model's Gauss-Markov terms as states, or off
  int pinv_drop = 1;
  double regularization = 1e-3;
  double target_tau_s = 0.0;   // olc-tau: the design averaging time, s
  std::int64_t chunk = 0;      // 0: DefaultFuseChunk(g) (the option itself takes >= 1)
  int precision = 17;
  bool quiet = false;
  bool allow_missing = false;
  bool allow_misfit = false;
  std::string match = "name";     // tools/column_match.h
  bool skip_noise_check = false;
  std::string array_path;   // --array: the virtual IMU (cmd_imu.cc)
  std::string kalibr;
  bool fdi = false, fdi_exclude = false;
  double fdi_false_alarm = 1e-6;
  int fdi_window = 16;
};

// The default step: about 512 KiB of working memory per step (the g samples, the time and the fused outputs
// of each epoch, ~8 g + 72 bytes), so that an epoch's data is still in cache from its reading to its
// writing; between 256 and 65536 epochs (4369 for 6 gyros). The output does not depend on the step.
std::int64_t DefaultFuseChunk(int g) {
  const std::int64_t epoch_bytes = 8 * static_cast<std::int64_t>(g) + 72;
  return std::clamp<std::int64_t>((std::int64_t{512} << 10) / epoch_bytes, 256, 65536);
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// One output row, formatted with std::to_chars: %.{precision}g for the doubles (the format of the
// iostream this replaced, so the text is unchanged) and plain integers.
class RowFormatter {
 public:
  explicit RowFormatter(int precision) : precision_(precision) {}
  void Row(double t, double rate, double var, int used, std::uint64_t mask, const char* status, std::string* out) {
    char line[256];
    char* p = line;
    char* const end = line + sizeof(line) - 2;
    p = Num(p, end, t);
    *p++ = ',';
    p = Num(p, end, rate);
    *p++ = ',';
    p = Num(p, end, var);
    *p++ = ',';
    p = std::to_chars(p, end, used).ptr;
    *p++ = ',';
    p = std::to_chars(p, end, mask).ptr;
    *p++ = ',';
    out->append(line, p);
    out->append(status);
    out->push_back('\n');
  }

 private:
  char* Num(char* p, char* end, double v) const {
    return std::to_chars(p, end, v, std::chars_format::general, precision_).ptr;
  }
  int precision_;
};

int RunFuse(const FuseArgs& a) {
  if (Status s = CheckDistinctPaths({{"input", a.input}, {"--model", a.model_path}}, {{"-o", a.out}}); !s.ok()) {
    std::cerr << "vgyro fuse: error: " << s.message() << "\n";
    return kExitUsage;
  }
  auto kind = ParseFuserKind(a.fuser);
  if (!kind.ok()) {
    std::cerr << "vgyro fuse: --fuser: " << kind.status().message() << "\n";
    return kExitUsage;
  }
  if (*kind == FuserKind::kOlcTau && !(a.target_tau_s > 0.0)) {
    std::cerr << "vgyro fuse: --fuser olc-tau needs --target-tau SECONDS (the averaging time to minimize the Allan "
                 "variance at)\n";
    return kExitUsage;
  }
  if (*kind != FuserKind::kOlcTau && a.target_tau_s > 0.0) {
    std::cerr << "vgyro fuse: --target-tau applies to --fuser olc-tau only\n";
    return kExitUsage;
  }
  if (!a.array_path.empty()) {   // the virtual IMU: 3-axis output
    if (a.input_kind != "rate" || !a.columns.empty()) {
      std::cerr << "vgyro fuse: --array takes rate input and selects the columns itself (no --input angle, --columns)\n";
      return kExitUsage;
    }
    ImuFuseArgs ia;
    ia.input = a.input;
    ia.model_path = a.model_path;
    ia.array_path = a.array_path;
    ia.out = a.out;
    ia.kalibr = a.kalibr;
    ia.fuser.kind = *kind;
    ia.fuser.kalman_q_w_rad2_per_s3 = a.q_w;
    ia.fuser.kalman_steady_state = a.steady_state;
    ia.fuser.kalman_gauss_markov = *ParseKalmanGaussMarkov(a.kalman_gm);
    ia.fuser.regularization = a.regularization;
    ia.fuser.target_tau_s = a.target_tau_s;
    ia.sample_rate_hz = a.sample_rate_hz;
    ia.rate_unit = a.rate_unit;
    ia.chunk = a.chunk > 0 ? a.chunk : 65536;
    ia.precision = a.precision;
    ia.quiet = a.quiet;
    ia.allow_missing = a.allow_missing;
    ia.fdi = a.fdi || a.fdi_exclude;
    ia.fdi_exclude = a.fdi_exclude;
    ia.fdi_false_alarm = a.fdi_false_alarm;
    ia.fdi_window = a.fdi_window;
    ia.allow_misfit = a.allow_misfit;
    ia.skip_noise_check = a.skip_noise_check;
    return RunFuseImu(ia);
  }
  if (!a.kalibr.empty() || a.fdi || a.fdi_exclude) {
    std::cerr << "vgyro fuse: --kalibr and --fdi need --array (the virtual IMU)\n";
    return kExitUsage;
  }
  auto unit = ParseRateUnit(a.rate_unit);
  if (!unit.ok()) {
    std::cerr << "vgyro fuse: --rate-unit: " << unit.status().message() << "\n";
    return kExitUsage;
  }
  ModelReadOptions mo;
  mo.allow_non_psd = true;   // e.g. a paper-method fit: OLC may still work, the Kalman filter says why not
  auto model = LoadModel(a.model_path, mo);
  if (!model.ok()) return ReportError(model.status());
  {
    const Status guard = CheckModelForFusion(*model, a.model_path, a.allow_misfit, "vgyro fuse");
    if (!guard.ok()) return ReportError(guard);
  }
  const std::string model_flag = ModelOverrideFlag(*model);

  // From here on SIGINT / SIGTERM only set a flag: the loop below stops between chunks, with whole rows.
  InstallInterruptHandler();
  ReadOptions ro;
  ro.sample_rate_hz = a.sample_rate_hz;
  ro.rate_unit = *unit;
  ro.input = a.input_kind == "angle" ? InputKind::kAngle : InputKind::kRate;
  ro.columns = a.columns;
  ro.allow_missing = a.allow_missing;
  if (Status ms = MatchColumnsToModel(a.input, *model, a.match, &ro); !ms.ok()) return ReportError(ms);
  if (!a.skip_noise_check && ro.input == InputKind::kRate) {
    if (Status ns = CheckRecordNoiseLevel(a.input, ro, *model); !ns.ok()) return ReportError(ns);
  }
  auto reader = RecordReader::Open(a.input, ro);
  if (!reader.ok()) return ReportError(reader.status());
  RecordReader& rd = **reader;
  const int g = model->num_gyros();
  const std::int64_t chunk_epochs = a.chunk > 0 ? a.chunk : DefaultFuseChunk(g);
  if (Status c = CheckChunkMemory("--chunk", chunk_epochs, g); !c.ok()) {
    std::cerr << "vgyro fuse: error: " << c.message() << "\n";
    return kExitUsage;
  }
  if (rd.num_gyros() != g) {
    return ReportError(InvalidArgumentError(a.input + ": the record has " + std::to_string(rd.num_gyros()) +
                                            " gyro columns, the model " + a.model_path + " has " +
                                            std::to_string(g) + " (select them with --columns)"));
  }
  const double T = model->sample_period_s();
  if (std::abs(rd.sample_period_s() - T) > 0.01 * T) {
    return ReportError(InvalidArgumentError(a.input + ": sample period " + std::to_string(rd.sample_period_s()) +
                                            " s differs from the model's " + std::to_string(T) +
                                            " s by more than 1 % (R/T and Q T would be wrong)"));
  }
  if (!a.quiet && rd.gyro_names() != model->gyro_names()) {
    std::cerr << "vgyro fuse: note: record columns are matched to the model's gyros by position\n";
  }

  FuserOptions fo;
  fo.kind = *kind;
  fo.kalman_q_w_rad2_per_s3 = a.q_w;
  fo.kalman_steady_state = a.steady_state;
  fo.kalman_gauss_markov = *ParseKalmanGaussMarkov(a.kalman_gm);
  fo.pinv_drop = a.pinv_drop;
  fo.regularization = a.regularization;
  fo.target_tau_s = a.target_tau_s;
  auto fuser = MakeFuser(fo, *model);
  if (!fuser.ok()) {
    // A model that cannot support the fuser (singular / indefinite Q): the data cannot give the result.
    if (fuser.status().code() == StatusCode::kFailedPrecondition) {
      std::cerr << "vgyro fuse: error: " << fuser.status().message() << "\n";
      return kExitUnsupported;
    }
    return ReportError(fuser.status());
  }
  Fuser& f = **fuser;

  // The output: a file is written to a temporary file and renamed into place when complete (an error or
  // an interruption leaves no torn file under its name); stdout is written progressively, whole rows only.
  // `-o x.bin` (or .bin.gz) writes a binary record with its JSON sidecar instead (vgyro/core/record_io.h):
  // four float64 columns rate_rad_s, variance_rad2_per_s2, gyros_used, gyros_used_mask per epoch, times
  // k T from the first output epoch (the status column follows from gyros_used).
  const bool binary = EndsWith(a.out, ".bin") || EndsWith(a.out, ".bin.gz");
  std::unique_ptr<OutputFile> text_out;
  std::unique_ptr<RecordWriter> bin_out;
  if (binary) {
    auto w = RecordWriter::Open(a.out, {"rate_rad_s", "variance_rad2_per_s2", "gyros_used", "gyros_used_mask"}, T,
                                {});
    if (!w.ok()) return ReportError(w.status());
    bin_out = std::move(*w);
  } else {
    auto o = OutputFile::Open(a.out, {});
    if (!o.ok()) return ReportError(o.status());
    text_out = std::move(*o);
    text_out->buffer() += "t_s,rate_rad_s,variance_rad2_per_s2,gyros_used,gyros_used_mask,status\n";
  }
  Eigen::MatrixXd bin_block;   // binary output: epochs waiting to be written (4 x bin_used of its columns)
  Eigen::Index bin_used = 0;
  std::uint64_t last_mask = 0;
  int last_used = 0;
  if (bin_out) {
    bin_block.resize(4, static_cast<Eigen::Index>(OutputFile::kFlushBytes / 32));   // 1 MiB
  }

  const auto start = std::chrono::steady_clock::now();
  Eigen::MatrixXd chunk, rates;
  Eigen::VectorXd times, t_rate;
  FuseBatch out;
  std::int64_t k_rate = 0, subset_epochs = 0, fallback_epochs = 0;
  std::vector<std::int64_t> missing(static_cast<size_t>(g), 0);  // per gyro (--allow-missing)
  Eigen::VectorXd last_angle;   // angle input: the previous epoch, to difference across chunks
  bool have_last = false;
  RowFormatter fmt(a.precision);
  auto interrupted = [&](int sig) {
    if (text_out) (void)text_out->Flush();
    std::cerr << "vgyro fuse: interrupted by signal " << sig << " after " << k_rate << " epochs; "
              << (a.out == "-" ? std::string("standard output ends with the last complete row")
                               : a.out + " not written (the previous file, if any, is unchanged)")
              << "\n";
    if (text_out) text_out->Abandon();
    bin_out.reset();  // without Close(): its temporary file is removed
    return kExitInterrupted;
  };
  while (true) {
    if (const int sig = InterruptSignal(); sig != 0) return interrupted(sig);
    auto n = rd.Next(&chunk, static_cast<Eigen::Index>(chunk_epochs), &times);
    if (!n.ok()) return ReportError(n.status());
    if (*n == 0) break;
    const bool has_time = rd.timing().has_time_column && times.size() >= *n;
    Eigen::Index m = *n;
    if (ro.input == InputKind::kAngle) {
      // rate_k = (theta_k - theta_{k-1}) / T, stamped at the later epoch.
      const Eigen::Index first = have_last ? 0 : 1;
      m = *n - first;
      rates.resize(g, m);
      t_rate.resize(m);
      for (Eigen::Index k = first; k < *n; ++k) {
        const Eigen::VectorXd prev = k == 0 ? last_angle : Eigen::VectorXd(chunk.col(k - 1));
        rates.col(k - first) = (chunk.col(k) - prev) / T;
        t_rate(k - first) = has_time ? times(k) : static_cast<double>(k_rate + k - first + 1) * T;
      }
      last_angle = chunk.col(*n - 1);
      have_last = true;
      if (m == 0) continue;
    } else if (has_time) {
      t_rate = times.head(m);
    } else {
      t_rate.resize(m);   // the times k T from the first epoch, in a buffer reused across chunks
      t_rate = (Eigen::VectorXd::LinSpaced(m, 0, static_cast<double>(m - 1)).array() * T +
                static_cast<double>(k_rate) * T).matrix();
    }
    // Rate input is fused where the reader put it (the chunk's first m columns), angle input from its differences.
    const Eigen::Ref<const Eigen::MatrixXd> y = ro.input == InputKind::kAngle
                                                    ? Eigen::Ref<const Eigen::MatrixXd>(rates)
                                                    : Eigen::Ref<const Eigen::MatrixXd>(chunk.leftCols(m));
    if (a.allow_missing) {
      for (Eigen::Index k = 0; k < m; ++k) {
        for (int i = 0; i < g; ++i) missing[static_cast<size_t>(i)] += std::isnan(y(i, k)) ? 1 : 0;
      }
    }
    Status s = f.UpdateBatch(t_rate, y, &out);
    if (!s.ok()) return ReportError(s.WithPrefix(a.input + ": "));
    for (const FuseStatus st : out.status) {
      subset_epochs += st == FuseStatus::kSubset ? 1 : 0;
      fallback_epochs += st == FuseStatus::kFallback ? 1 : 0;
    }
    if (bin_out) {
      // The four columns interleaved epoch by epoch (the file's layout), straight from the batch's arrays,
      // into a block of OutputFile::kFlushBytes that is written directly when full (no copy through the
      // output's buffer).
      for (Eigen::Index k = 0; k < m; ++k) {
        if (bin_used == bin_block.cols()) {
          if (Status w = bin_out->Append(bin_block); !w.ok()) return ReportError(w);
          bin_used = 0;
        }
        const std::uint64_t mask = out.gyros_used_mask[static_cast<size_t>(k)];
        if (mask != last_mask) {   // a popcount per change of the used set, not per epoch
          last_mask = mask;
          last_used = PopCount(mask);
        }
        double* b = bin_block.data() + 4 * bin_used++;
        b[0] = out.rate_rad_s(k);
        b[1] = out.variance_rad2_per_s2(k);
        b[2] = static_cast<double>(last_used);
        b[3] = static_cast<double>(mask);
      }
      k_rate += m;
      continue;
    }
    for (Eigen::Index k = 0; k < m; ++k) {
      const FuseResult r = out.At(k);
      fmt.Row(t_rate(k), r.rate_rad_s, r.variance_rad2_per_s2, r.gyros_used, r.gyros_used_mask,
              FuseStatusName(r.status), &text_out->buffer());
      if (text_out->buffer().size() >= OutputFile::kFlushBytes) {
        if (Status w = text_out->Flush(); !w.ok()) return ReportError(w);
      }
    }
    k_rate += m;
  }
  if (const int sig = InterruptSignal(); sig != 0) return interrupted(sig);  // e.g. while waiting for the end
  if (k_rate == 0) return ReportError(OutOfRangeError(a.input + ": no epochs to fuse"));
  if (bin_out && bin_used > 0) {
    if (Status w = bin_out->Append(bin_block.leftCols(bin_used)); !w.ok()) return ReportError(w);
  }
  if (Status w = text_out ? text_out->Commit() : bin_out->Close(); !w.ok()) return ReportError(w);
  if (rd.timing().gaps > 0 || rd.timing().rate_changes > 0) {
    // Never silent, not even with -q: gaps and rate changes change what the output means.
    if (a.quiet) std::cerr << "vgyro fuse: warning: " << a.input << ": " << rd.timing().Summary() << "\n";
  }
  if (!a.quiet) {
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const PredictedNoise p = f.Predicted();
    std::cerr << "vgyro fuse: " << a.input << ": " << rd.timing().Summary() << "\n"
              << "vgyro fuse: " << f.Describe() << ": " << k_rate << " epochs in " << secs << " s; predicted ARW "
              << p.arw_psd_rad2_per_s << " rad^2/s, RRW " << p.rrw_psd_rad2_per_s3 << " rad^2/s^3";
    if (f.weights().size() > 0) {
      std::cerr << "; weights";
      for (Eigen::Index i = 0; i < f.weights().size(); ++i) std::cerr << ' ' << f.weights()(i);
    }
    if (fo.kind == FuserKind::kOlcTau) {
      // What the design buys at its tau: the output's Allan deviation there, against OLC and the average.
      const double m = a.target_tau_s / T;
      const auto adev = [&](const Eigen::VectorXd& c) { return std::sqrt(TheoreticalVirtualAllanVariance(*model, c, m)); };
      std::cerr << "\nvgyro fuse: predicted ADEV at tau = " << a.target_tau_s << " s: " << adev(f.weights())
                << " rad/s (average " << adev(Eigen::VectorXd::Constant(g, 1.0 / g));
      auto olc = MinimumDriftWeights(model->Q_rad2_per_s3());
      if (olc.ok()) std::cerr << ", olc " << adev(olc->weights);
      std::cerr << ")";
    }
    if (!model_flag.empty()) std::cerr << "\nvgyro fuse: model_override = " << model_flag << " (--allow-misfit)";
    std::cerr << "\nvgyro fuse: epochs with a subset of gyros " << subset_epochs << ", fallback " << fallback_epochs
              << ", with no gyro " << f.epochs_without_gyros() << "\n";
    if (a.allow_missing) {
      std::cerr << "vgyro fuse: missing samples per gyro:";
      for (int i = 0; i < g; ++i) std::cerr << ' ' << model->gyro_names()[static_cast<size_t>(i)] << '=' << missing[static_cast<size_t>(i)];
      std::cerr << "\n";
    }
  }
  return kExitOk;
}

}  // namespace

void RegisterFuse(CLI::App& app, int* result) {
  auto args = std::make_shared<FuseArgs>();
  CLI::App* cmd = app.add_subcommand(
      "fuse",
      "Virtual gyro output of a record under a model: the average, diagonal-Q, optimal linear combination (OLC, "
      "with the Eq. 54 pseudo-inverse or a regularized Q as variants) or Kalman-filter fuser. One CSV row per "
      "input epoch: t_s, rate_rad_s, variance_rad2_per_s2, gyros_used, gyros_used_mask, status.");
  cmd->add_option("input", args->input, "input record (CSV or binary, optionally .gz; '-' = stdin)")->required();
  cmd->add_option("--model", args->model_path, "model file (vgyro-model JSON)")->required();
  cmd->add_option("--fuser", args->fuser, "average, diagonal, olc, olc-pinv, olc-reg, olc-tau or kalman")
      ->check(CLI::IsMember({"average", "diagonal", "olc", "olc-pinv", "olc-reg", "olc-tau", "kalman"}))
      ->capture_default_str();
  cmd->add_option("-o,--output", args->out,
                  "output CSV ('-' = stdout); a name ending in .bin or .bin.gz writes a binary record + .json sidecar "
                  "(rate_rad_s, variance_rad2_per_s2, gyros_used, gyros_used_mask as float64)")
      ->required();
  cmd->add_option("--sample-rate", args->sample_rate_hz, "sample rate, Hz (required without a time column)")->check(FinitePositive);
  cmd->add_option("--rate-unit", args->rate_unit, "unit of the gyro columns: rad/s, deg/s, deg/h")
      ->capture_default_str();
  cmd->add_option("--input", args->input_kind, "rate or angle (integrated rate)")
      ->check(CLI::IsMember({"rate", "angle"}))
      ->capture_default_str();
  cmd->add_option("--columns", args->columns, "gyro columns to use, in the model's order")->delimiter(',');
  cmd->add_option("--q-w", args->q_w,
                  "kalman: PSD of the true rate's random walk, rad^2/s^3 (0 = default 1e4 min R_ii / T^2; larger "
                  "tracks faster, smaller smooths more; see docs/fusion.md)")
      ->check(FiniteNonNegative)
      ->capture_default_str();
  cmd->add_flag("--steady-state", args->steady_state, "kalman: constant steady-state gain after the warm-up");
  cmd->add_option("--kalman-gm", args->kalman_gm,
                  "kalman: the model's Gauss-Markov terms as filter states (states) or ignored (off); a model "
                  "without them gives the plain filter either way (docs/fusion.md)")
      ->check(CLI::IsMember({"states", "off"}))
      ->capture_default_str();
  cmd->add_option("--pinv-drop", args->pinv_drop, "olc-pinv: number of smallest singular values of Q dropped")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--regularization", args->regularization, "olc-reg: lambda in Q + lambda tr(Q)/g I")
      ->check(FiniteNonNegative)
      ->capture_default_str();
  cmd->add_option("--target-tau", args->target_tau_s,
                  "olc-tau: averaging time, s, at which the weights minimize the output's Allan variance under the "
                  "model (>= the sample period; required by olc-tau; very long is olc)")
      ->check(FinitePositive);
  cmd->add_option("--chunk", args->chunk,
                  "epochs read and fused per step (default: about 512 KiB of working memory, 4369 epochs for 6 "
                  "gyros; --array: 65536)")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 24));
  cmd->add_option("--precision", args->precision, "CSV significant digits")->check(CLI::Range(1, 17))
      ->capture_default_str();
  cmd->add_flag("--allow-missing", args->allow_missing,
                 "read NaN (or empty) gyro cells as missing samples: each epoch is fused from the gyros present "
                 "(status subset / fallback / none; rate input only; counts in the summary)");
  cmd->add_flag("--allow-misfit", args->allow_misfit,
                "use a model whose fit is a misfit or whose rate random walk is not identified (default: exit 4)");
  cmd->add_option("--match", args->match,
                  "how record columns map to the model's gyros: name (default: the columns named like the model's "
                  "gyros, in its order) or position (the selected columns in their order)")
      ->check(CLI::IsMember({"name", "position"}))
      ->capture_default_str();
  cmd->add_flag("--skip-noise-check", args->skip_noise_check,
                "do not compare the record's white-noise level with the model's (a unit check: > 10x off is an error)");
  cmd->add_flag("-q,--quiet", args->quiet, "no summary on standard error");
  cmd->add_option("--array", args->array_path,
                  "vgyro-array JSON (docs/array_description.md): fuse to a 3-axis virtual IMU (columns t_s, "
                  "omega_x/y/z_rad_s, var_x/y/z_rad2_per_s2, gyros_used, gyros_used_mask, status)");
  cmd->add_option("--kalibr", args->kalibr, "--array: also write a Kalibr / OpenVINS imu.yaml of the virtual IMU");
  cmd->add_flag("--fdi", args->fdi, "--array: parity-space fault detection columns (fdi_statistic, fdi_threshold, "
                "fdi_alarm, fdi_isolated)");
  cmd->add_flag("--fdi-exclude", args->fdi_exclude, "--array: exclude an isolated gyro from then on (implies --fdi)");
  cmd->add_option("--fdi-false-alarm", args->fdi_false_alarm, "--fdi: false-alarm probability per epoch")
      ->check(CLI::Range(1e-15, 0.5))
      ->capture_default_str();
  cmd->add_option("--fdi-window", args->fdi_window, "--fdi: epochs summed by the test")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  cmd->callback([args, result]() { *result = RunFuse(*args); });
}

}  // namespace vgyro::tools
