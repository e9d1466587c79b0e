#include "input_options.h"

#include <iostream>

#include "progress.h"
#include "safety.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {

void AddInputOptions(CLI::App* app, InputArgs* args) {
  app->add_option("--sample-rate", args->sample_rate_hz,
                  "sample rate in Hz (required when the file has neither a time column nor a sidecar)")->check(FinitePositive);
  app->add_option("--rate-unit", args->rate_unit, "unit of the gyro columns")
      ->check(CLI::IsMember({"rad/s", "deg/s", "deg/h"}))
      ->capture_default_str();
  app->add_option("--input", args->input, "rate samples, or angle = integrated rate (delta angles, phase data)")
      ->check(CLI::IsMember({"rate", "angle"}))
      ->capture_default_str();
  app->add_option("--columns", args->columns, "gyro columns to use, by name (default: every non-time column)")
      ->delimiter(',');
}

StatusOr<ReadOptions> ToReadOptions(const InputArgs& args) {
  ReadOptions o;
  o.sample_rate_hz = args.sample_rate_hz;
  VGYRO_ASSIGN_OR_RETURN(o.rate_unit, ParseRateUnit(args.rate_unit));
  VGYRO_ASSIGN_OR_RETURN(o.input, ParseInputKind(args.input));
  o.columns = args.columns;
  o.max_record_bytes = args.max_record_bytes;
  VGYRO_RETURN_IF_ERROR(o.Validate());
  return o;
}

StatusOr<GyroRecord> ReadInput(const std::string& path, const InputArgs& args, bool progress) {
  VGYRO_ASSIGN_OR_RETURN(ReadOptions options, ToReadOptions(args));
  options.keep_times = false;  // the commands here use the sample period, not the time stamps
  Progress::Stage("reading " + (path == "-" ? std::string("<stdin>") : path), progress);
  TimingReport timing;
  // ReadRecord grows the record in place (peak <= 1.25 x the record, instead of chunks + a copy).
  VGYRO_ASSIGN_OR_RETURN(GyroRecord rec, ReadRecord(path, options, &timing));
  rec.time_s.resize(0);  // the commands here use the sample period, not the time stamps
  if (progress || timing.gaps > 0 || timing.rate_changes > 0) {
    std::cerr << "vgyro: " << (progress ? "" : "warning: ") << path << ": " << timing.Summary() << "\n";
  }
  VGYRO_RETURN_IF_ERROR(rec.Validate());
  if (rec.kind == InputKind::kAngle) {
    // GyroRecord::AsRate's numbers, differenced in place (column k + 1 is still the angle when column k is
    // written) and shrunk by one column: no second record-sized array.
    const Eigen::Index n = rec.samples.cols();
    if (n < 2) return rec.AsRate();
    for (Eigen::Index k = 0; k + 1 < n; ++k) {
      rec.samples.col(k) = (rec.samples.col(k + 1) - rec.samples.col(k)) / rec.sample_period_s;
    }
    rec.samples.conservativeResize(Eigen::NoChange, n - 1);
    rec.kind = InputKind::kRate;
  }
  return rec;
}

}  // namespace vgyro::tools
