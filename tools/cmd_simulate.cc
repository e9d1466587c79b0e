// `vgyro simulate`: a synthetic array record from a model file (INTERFACES.md), streamed in chunks
// so that any number of samples works in constant memory.
#include <chrono>
#include <cstdint>
#include <iostream>
#include <memory>
#include <string>

#include <Eigen/Core>

#include "commands.h"
#include "safety.h"
#include "vgyro/core/record_io.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

namespace vgyro::tools {
namespace {

struct SimulateArgs {
  std::string model_path;
  std::int64_t samples = 0;
  std::uint64_t seed = 1;
  std::string rate = "zero";
  std::string sampling = "average";
  std::int64_t chunk = 65536;
  std::string out;
  int precision = 17;
  bool quiet = false;
};

int RunSimulate(const SimulateArgs& a) {
  if (Status c = CheckDistinctPaths({{"--model", a.model_path}}, {{"-o", a.out}}); !c.ok()) {
    std::cerr << "vgyro simulate: error: " << c.message() << "\n";
    return kExitUsage;
  }
  auto model = LoadModel(a.model_path);
  if (!model.ok()) return ReportError(model.status());
  if (Status c = CheckChunkMemory("--chunk", a.chunk, model->num_gyros()); !c.ok()) {
    std::cerr << "vgyro simulate: error: " << c.message() << "\n";
    return kExitUsage;
  }
  SimulatorOptions opt;
  opt.seed = a.seed;
  auto profile = RateProfile::Parse(a.rate);
  if (!profile.ok()) {
    std::cerr << "vgyro simulate: --rate: " << profile.status().message() << "\n";
    return kExitUsage;
  }
  opt.profile = *profile;
  opt.sampling = a.sampling == "point" ? RandomWalkSampling::kPoint : RandomWalkSampling::kIntervalAverage;
  auto sim = ArraySimulator::Create(*model, opt);
  if (!sim.ok()) return ReportError(sim.status());

  WriteOptions wopt;
  wopt.precision = a.precision;
  auto writer = RecordWriter::Open(a.out, model->gyro_names(), model->sample_period_s(), wopt);
  if (!writer.ok()) return ReportError(writer.status());

  const int g = model->num_gyros();
  Eigen::MatrixXd chunk(g, static_cast<Eigen::Index>(std::min<std::int64_t>(a.chunk, a.samples)));
  const auto start = std::chrono::steady_clock::now();
  auto last_report = start;
  const bool show_progress = !a.quiet;
  std::int64_t done = 0;
  InstallInterruptHandler();
  while (done < a.samples) {
    if (const int sig = InterruptSignal(); sig != 0) {
      std::cerr << "vgyro simulate: interrupted by signal " << sig << " after " << done << " epochs; "
                << (a.out == "-" ? std::string("standard output ends with the last complete row")
                                 : a.out + " not written (the previous file, if any, is unchanged)")
                << "\n";
      return kExitInterrupted;  // the writer's destructor removes its temporary file
    }
    const Eigen::Index n = static_cast<Eigen::Index>(std::min<std::int64_t>(chunk.cols(), a.samples - done));
    auto block = chunk.leftCols(n);
    sim->Generate(block);
    Status s = (*writer)->Append(block);
    if (!s.ok()) return ReportError(s);
    done += n;
    const auto now = std::chrono::steady_clock::now();
    if (show_progress && now - last_report > std::chrono::seconds(2)) {
      last_report = now;
      const double secs = std::chrono::duration<double>(now - start).count();
      std::cerr << "vgyro simulate: " << done << " / " << a.samples << " epochs ("
                << static_cast<int>(100.0 * static_cast<double>(done) / static_cast<double>(a.samples)) << " %, "
                << static_cast<std::int64_t>(static_cast<double>(done) / secs) << " epochs/s)\n";
    }
  }
  if (InterruptSignal() != 0) {
    std::cerr << "vgyro simulate: interrupted by signal " << InterruptSignal() << "; "
              << (a.out == "-" ? std::string("standard output ends with the last complete row")
                               : a.out + " not written (the previous file, if any, is unchanged)")
              << "\n";
    return kExitInterrupted;
  }
  Status s = (*writer)->Close();
  if (!s.ok()) return ReportError(s);
  if (!a.quiet) {
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::cerr << "vgyro simulate: " << g << " gyros, " << a.samples << " epochs, "
              << static_cast<double>(a.samples) * model->sample_period_s() << " s simulated (T = "
              << model->sample_period_s() << " s, seed " << a.seed << ", " << a.sampling << " sampling, rate "
              << a.rate << ") -> " << (a.out == "-" ? "<stdout>" : a.out) << " in " << secs << " s\n";
  }
  return kExitOk;
}

}  // namespace

void RegisterSimulate(CLI::App& app, int* result) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "simulate",
      "Synthetic array record from a model: correlated white noise (R) and random walk (Q), the model's extra "
      "terms, and an optional true-rate profile. Output is CSV (t_s column, rad/s) or, for *.bin, float64 binary "
      "with a <file>.json sidecar; *.gz is compressed; '-' is standard output.");
  cmd->add_option("--model", args->model_path, "model file (vgyro-model JSON)")->required();
  cmd->add_option("--samples", args->samples, "number of epochs N")->required()->check(CLI::Range(std::int64_t{1},
                                                                                                  INT64_MAX));
  cmd->add_option("--seed", args->seed, "random seed (same seed, same record)")->capture_default_str();
  cmd->add_option("--rate", args->rate,
                  "true rate common to all gyros: zero, const:W, sin:AMP:FREQ_HZ, steps:SIZE:PERIOD_S (rad/s, Hz, s)")
      ->capture_default_str();
  cmd->add_option("--sampling", args->sampling,
                  "average: each sample averages the continuous random walk over its interval (AV = R/tau + Q tau/3 "
                  "exactly); point: the plain discrete model")
      ->check(CLI::IsMember({"average", "point"}))
      ->capture_default_str();
  cmd->add_option("--chunk", args->chunk, "epochs generated and written per step (memory is g x K doubles)")
      ->check(CLI::Range(std::int64_t{1}, std::int64_t{1} << 26))
      ->capture_default_str();
  cmd->add_option("--precision", args->precision, "CSV significant digits (17: exact round trip)")
      ->check(CLI::Range(1, 17))
      ->capture_default_str();
  cmd->add_flag("-q,--quiet", args->quiet, "no progress or summary on standard error");
  cmd->add_option("-o,--output", args->out, "output record (.csv, .bin, optionally .gz; '-' = stdout)")->required();
  cmd->callback([args, result]() { *result = RunSimulate(*args); });
}

}  // namespace vgyro::tools
