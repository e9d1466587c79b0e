// `vgyro allan`: Allan deviation per gyro with 68 % bounds and, with --covariance, the signed Allan
// covariances of every pair (INTERFACES.md, "Allan table"). The non-overlapping estimator at the
// default octave scales streams the record (memory independent of its length); everything else
// reads the record into memory. Progress and the timing summary go to standard error.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "commands.h"
#include "scale_cost.h"
#include "safety.h"
#include "vgyro/core/output_file.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {
namespace {

struct AllanArgs {
  std::string input;
  std::string estimator = "overlapping";
  std::string taus = "octave";
  bool covariance = false;
  std::string out;
  double sample_rate_hz = 0.0;
  std::string rate_unit = "rad/s";
  std::string input_kind = "rate";
  std::vector<std::string> columns;
  int precision = 10;
  bool quiet = false;
  std::int64_t max_memory_mib = ReadOptions().max_record_bytes >> 20;  // --max-memory
};

// Streams the record through the octave accumulator, reporting progress every 2 s.
StatusOr<AllanCovarianceSet> StreamOctaves(RecordReader* reader, InputKind kind, bool quiet) {
  NonOverlappingOctaveAccumulator acc(reader->num_gyros(), reader->sample_period_s(), kind, false);
  Eigen::MatrixXd chunk;
  const auto start = std::chrono::steady_clock::now();
  auto last = start;
  while (true) {
    VGYRO_ASSIGN_OR_RETURN(Eigen::Index n, reader->Next(&chunk, 65536));
    if (n == 0) break;
    VGYRO_RETURN_IF_ERROR(acc.Push(chunk.leftCols(n)));
    const auto now = std::chrono::steady_clock::now();
    if (!quiet && now - last > std::chrono::seconds(2)) {
      last = now;
      std::cerr << "vgyro allan: " << acc.num_samples() << " samples read ("
                << static_cast<std::int64_t>(static_cast<double>(acc.num_samples()) /
                                             std::chrono::duration<double>(now - start).count())
                << " samples/s)\n";
    }
  }
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, acc.Finish());
  set.gyro_names = reader->gyro_names();
  return set;
}

Status WriteTable(const AllanCovarianceSet& set, const AllanDeviationBounds& b, double unit, bool covariance,
                  int precision, std::ostream& os) {
  const int g = set.num_gyros();
  os.precision(precision);
  os << "m,tau_s,count";
  for (const auto& n : set.gyro_names) os << ",adev_" << n << ",adev_lo_" << n << ",adev_hi_" << n;
  if (covariance) {
    for (int i = 0; i < g; ++i) {
      for (int j = i + 1; j < g; ++j) os << ",acov_" << set.gyro_names[i] << "_" << set.gyro_names[j];
    }
  }
  for (const auto& n : set.gyro_names) os << ",edf_" << n;
  os << "\n";
  for (size_t k = 0; k < set.num_scales(); ++k) {
    const Eigen::Index kk = static_cast<Eigen::Index>(k);
    os << set.m[k] << "," << set.tau_s(k) << "," << set.count[k];
    for (int i = 0; i < g; ++i) {
      os << "," << b.adev(kk, i) / unit << "," << b.adev_lo(kk, i) / unit << "," << b.adev_hi(kk, i) / unit;
    }
    if (covariance) {
      for (int i = 0; i < g; ++i) {
        for (int j = i + 1; j < g; ++j) os << "," << set.ac[k](i, j) / (unit * unit);
      }
    }
    for (int i = 0; i < g; ++i) os << "," << b.edf(kk, i);
    os << "\n";
  }
  if (!os) return InvalidArgumentError("write failed");
  return OkStatus();
}

int RunAllan(const AllanArgs& a) {
  if (Status s = CheckDistinctPaths({{"input", a.input}}, {{"-o", a.out}}); !s.ok()) {
    std::cerr << "vgyro allan: error: " << s.message() << "\n";
    return kExitUsage;
  }
  auto est = ParseAllanEstimator(a.estimator);
  if (!est.ok()) {
    std::cerr << "vgyro allan: --estimator: " << est.status().message() << "\n";
    return kExitUsage;
  }
  auto unit = ParseRateUnit(a.rate_unit);
  if (!unit.ok()) {
    std::cerr << "vgyro allan: --rate-unit: " << unit.status().message() << "\n";
    return kExitUsage;
  }
  ReadOptions ro;
  ro.sample_rate_hz = a.sample_rate_hz;
  ro.rate_unit = *unit;
  ro.input = a.input_kind == "angle" ? InputKind::kAngle : InputKind::kRate;
  ro.columns = a.columns;
  ro.max_record_bytes = a.max_memory_mib << 20;  // the record (the overlapping estimator works in place)
  ro.keep_times = false;  // the sample period is used, not the time stamps (checked while reading)
  // Malformed scale specs are usage errors; check the syntax before reading anything.
  {
    auto probe = MakeScales(a.taus, std::int64_t{1} << 20, *est);
    if (!probe.ok() && probe.status().code() == StatusCode::kInvalidArgument) {
      std::cerr << "vgyro allan: --taus: " << probe.status().message() << "\n";
      return kExitUsage;
    }
  }

  const auto start = std::chrono::steady_clock::now();
  AllanCovarianceSet set;
  TimingReport timing;
  if (*est == AllanEstimator::kNonOverlapping && a.taus == "octave") {
    auto reader = RecordReader::Open(a.input, ro);
    if (!reader.ok()) return ReportError(reader.status());
    auto s = StreamOctaves(reader->get(), ro.input, a.quiet);
    if (!s.ok()) return ReportError(s.status());
    set = std::move(*s);
    timing = (*reader)->timing();
  } else {
    auto rec = ReadRecord(a.input, ro, &timing);
    if (!rec.ok()) return ReportError(WithMemoryFlag(rec.status()));
    const std::int64_t n = rec->kind == InputKind::kAngle ? rec->num_epochs() - 1 : rec->num_epochs();
    auto m = MakeScales(a.taus, n, *est);
    if (!m.ok()) return ReportError(m.status());
    if (!a.quiet) std::cerr << "vgyro allan: " << a.input << " read, computing " << m->size() << " scales\n";
    // A grid that runs for minutes (--taus all on a long record) is announced, even with -q; the results
    // are the same as ever (scale_cost.h).
    if (const std::string slow = LongScaleGridWarning(n, *m, *est); !slow.empty()) {
      std::cerr << "vgyro allan: warning: " << a.input << ": " << slow << "\n";
    }
    // The record is not needed afterwards: the estimator may reuse its storage (peak ~1x the record).
    auto s = ComputeAllanCovarianceConsuming(&*rec, *est, *m, a.covariance);
    if (!s.ok()) return ReportError(s.status());
    set = std::move(*s);
  }
  if (!a.quiet || timing.gaps > 0 || timing.rate_changes > 0) {
    // Gaps and rate changes are shown even with -q: they change what the Allan deviation means.
    std::cerr << "vgyro allan: " << (a.quiet ? "warning: " : "") << a.input << ": " << timing.Summary() << "\n";
  }
  auto bounds = AllanConfidenceBounds(set);
  if (!bounds.ok()) return ReportError(bounds.status());

  const double u = RateUnitToRadPerS(*unit);
  // The whole table is formatted first and written in one go (to a temporary file renamed into place).
  std::ostringstream table;
  Status st = WriteTable(set, *bounds, u, a.covariance, a.precision, table);
  if (st.ok()) st = WriteFileAtomically(a.out, table.str());
  if (!st.ok()) return ReportError(st);
  if (!a.quiet) {
    std::cerr << "vgyro allan: " << set.num_gyros() << " gyros, " << set.num_samples << " rate samples, "
              << set.num_scales() << " scales (" << AllanEstimatorName(set.estimator) << ") -> "
              << (a.out == "-" ? "<stdout>" : a.out) << " in "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() << " s\n";
  }
  return kExitOk;
}

}  // namespace

void RegisterAllan(CLI::App& app, int* result) {
  auto args = std::make_shared<AllanArgs>();
  CLI::App* cmd = app.add_subcommand(
      "allan",
      "Allan deviation of every gyro with 68 % bounds (chi-square with the estimator's exact equivalent degrees "
      "of freedom under a white + random-walk fit), and with --covariance the signed Allan covariance of every "
      "pair. CSV: m,tau_s,count, adev/adev_lo/adev_hi per gyro, acov_<a>_<b> per pair, edf per gyro.");
  cmd->add_option("input", args->input, "record (CSV or binary, optionally .gz; '-' = stdin)")->required();
  cmd->add_option("--estimator", args->estimator, "overlapping | nonoverlapping")
      ->check(CLI::IsMember({"overlapping", "nonoverlapping"}))
      ->capture_default_str();
  cmd->add_option("--taus", args->taus,
                  "scales: octave (non-overlapping: the paper's 2..2^(floor(log2 N)-3), streamed), decade, all, "
                  "K/decade or an explicit list m1,m2,...")
      ->capture_default_str();
  cmd->add_flag("--covariance", args->covariance, "also write the signed Allan covariance of every pair");
  cmd->add_option("-o,--output", args->out, "output CSV ('-' = stdout)")->required();
  cmd->add_option("--sample-rate", args->sample_rate_hz, "Hz (required when the file has no time column)")->check(FinitePositive);
  cmd->add_option("--rate-unit", args->rate_unit, "rad/s | deg/s | deg/h (also the unit of the output)")
      ->capture_default_str();
  cmd->add_option("--input", args->input_kind, "rate | angle")
      ->check(CLI::IsMember({"rate", "angle"}))
      ->capture_default_str();
  cmd->add_option("--columns", args->columns, "gyro columns to use, by name")->delimiter(',');
  cmd->add_option("--precision", args->precision, "significant digits in the CSV")
      ->check(CLI::Range(1, 17))
      ->capture_default_str();
  cmd->add_option("--max-memory", args->max_memory_mib,
                  "MiB the record may take in memory (all but the streamed non-overlapping octaves read it whole); "
                  "beyond it: exit 4 before allocating")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 30))
      ->capture_default_str();
  cmd->add_flag("-q,--quiet", args->quiet, "no progress or summary on standard error");
  cmd->callback([args, result]() { *result = RunAllan(*args); });
}

}  // namespace vgyro::tools
