#include "input_options.h"

#include <iostream>

#include "progress.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {

void AddInputOptions(CLI::App* app, InputArgs* args) {
  app->add_option("--sample-rate", args->sample_rate_hz,
                  "sample rate in Hz (required when the file has neither a time column nor a sidecar)")
      ->check(CLI::PositiveNumber);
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
  VGYRO_RETURN_IF_ERROR(o.Validate());
  return o;
}

StatusOr<GyroRecord> ReadInput(const std::string& path, const InputArgs& args, bool progress) {
  VGYRO_ASSIGN_OR_RETURN(const ReadOptions options, ToReadOptions(args));
  VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<RecordReader> reader, RecordReader::Open(path, options));
  const int g = reader->num_gyros();
  constexpr Eigen::Index kChunk = 1 << 16;
  std::vector<Eigen::MatrixXd> chunks;
  Eigen::MatrixXd chunk;
  Eigen::Index total = 0;
  Progress p("reading " + (path == "-" ? std::string("<stdin>") : path) + " (epochs)", 0, progress);
  for (;;) {
    VGYRO_ASSIGN_OR_RETURN(const Eigen::Index n, reader->Next(&chunk, kChunk));
    if (n == 0) break;
    chunks.push_back(chunk.leftCols(n));
    total += n;
    p.Update(total);
  }
  p.Done();
  GyroRecord rec;
  rec.gyro_names = reader->gyro_names();
  rec.sample_period_s = reader->sample_period_s();
  rec.kind = options.input;
  rec.samples.resize(g, total);
  Eigen::Index at = 0;
  for (const auto& c : chunks) {
    rec.samples.middleCols(at, c.cols()) = c;
    at += c.cols();
  }
  const TimingReport& timing = reader->timing();
  if (progress || timing.gaps > 0) std::cerr << "vgyro: " << path << ": " << timing.Summary() << "\n";
  VGYRO_RETURN_IF_ERROR(rec.Validate());
  if (rec.kind == InputKind::kAngle) return rec.AsRate();
  return rec;
}

}  // namespace vgyro::tools
