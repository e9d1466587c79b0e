// Record reading and writing throughput (issue 2 target: CSV reading >= 100 MB/s).
// bytes_per_second is the uncompressed file size divided by the time to stream the whole record
// (RecordReader::Next in chunks of 65536 epochs, the way the commands read). The record is a
// realistic 6-gyro array: the reference model's simulated output with a t_s column, written by
// RecordWriter at 17 significant digits (exact round trip, ~175 bytes a line) and at 9 digits
// (a typical logger, ~100 bytes a line). Files live in the system temp directory and are removed at exit.
//   build/release/tests/bench/bench_core_record_io
#include <benchmark/benchmark.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <unistd.h>

#include <Eigen/Core>

#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr Eigen::Index kEpochs = Eigen::Index{1} << 18;

class TempFiles {
 public:
  ~TempFiles() {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  // Path of a record written once with the given name and options.
  const std::string& Get(const std::string& name, const WriteOptions& opt) {
    auto it = paths_.find(name);
    if (it != paths_.end()) return it->second;
    std::filesystem::create_directories(dir_);
    const std::string path = (dir_ / name).string();
    auto sim = ArraySimulator::Create(ReferenceSixGyroModel(), {});
    auto writer = RecordWriter::Open(path, ReferenceSixGyroModel().gyro_names(), 0.01, opt);
    Eigen::MatrixXd chunk(6, 65536);
    for (Eigen::Index done = 0; done < kEpochs; done += chunk.cols()) {
      sim->Generate(chunk);
      chunk *= 100.0;  // rates of ~0.03 rad/s: every cell has a full mantissa
      if (!(*writer)->Append(chunk).ok()) std::abort();
    }
    if (!(*writer)->Close().ok()) std::abort();
    return paths_.emplace(name, path).first->second;
  }

 private:
  std::filesystem::path dir_ =
      std::filesystem::temp_directory_path() / ("vgyro_bench_record_io_" + std::to_string(::getpid()));
  std::map<std::string, std::string> paths_;
};

TempFiles& Files() {
  static TempFiles files;
  return files;
}


void ReadAll(benchmark::State& state, const std::string& path, std::int64_t bytes) {
  Eigen::MatrixXd chunk;
  for (auto _ : state) {
    auto reader = RecordReader::Open(path, {});
    if (!reader.ok()) {
      state.SkipWithError(reader.status().ToString().c_str());
      return;
    }
    Eigen::Index total = 0;
    while (true) {
      auto n = (*reader)->Next(&chunk, 65536);
      if (!n.ok()) {
        state.SkipWithError(n.status().ToString().c_str());
        return;
      }
      if (*n == 0) break;
      total += *n;
    }
    if (total != kEpochs) state.SkipWithError("wrong epoch count");
    benchmark::DoNotOptimize(chunk.data());
  }
  state.SetBytesProcessed(state.iterations() * bytes);
  state.counters["file_MB"] = static_cast<double>(bytes) / 1e6;
  state.counters["epochs_per_s"] =
      benchmark::Counter(static_cast<double>(kEpochs), benchmark::Counter::kIsIterationInvariantRate);
}

std::int64_t FileSize(const std::string& path) { return static_cast<std::int64_t>(std::filesystem::file_size(path)); }

void BM_ReadCsv(benchmark::State& state) {
  WriteOptions opt;
  opt.precision = static_cast<int>(state.range(0));
  const std::string& p = Files().Get("rec" + std::to_string(opt.precision) + ".csv", opt);
  ReadAll(state, p, FileSize(p));
}
BENCHMARK(BM_ReadCsv)->Arg(17)->Arg(9)->Unit(benchmark::kMillisecond);

void BM_ReadCsvGz(benchmark::State& state) {
  WriteOptions plain;
  plain.precision = 17;
  const std::string& csv = Files().Get("rec17.csv", plain);
  WriteOptions gz = plain;
  gz.gzip = true;
  const std::string& p = Files().Get("rec17.csv.gz", gz);
  ReadAll(state, p, FileSize(csv));  // MB/s of the uncompressed text
  state.counters["gz_MB"] = static_cast<double>(FileSize(p)) / 1e6;
}
BENCHMARK(BM_ReadCsvGz)->Unit(benchmark::kMillisecond);

void BM_ReadBinary(benchmark::State& state) {
  const std::string& p = Files().Get("rec.bin", {});
  ReadAll(state, p, FileSize(p));
}
BENCHMARK(BM_ReadBinary)->Unit(benchmark::kMillisecond);

void BM_ReadBinaryGz(benchmark::State& state) {
  const std::string& bin = Files().Get("rec.bin", {});
  WriteOptions gz;
  gz.gzip = true;
  const std::string& p = Files().Get("rec.bin.gz", gz);
  ReadAll(state, p, FileSize(bin));
}
BENCHMARK(BM_ReadBinaryGz)->Unit(benchmark::kMillisecond);

// Writing (bytes = the file written).
void BM_WriteCsv(benchmark::State& state) {
  Eigen::MatrixXd chunk = Eigen::MatrixXd::Random(6, 65536) * 0.03;
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("vgyro_bench_write_" + std::to_string(::getpid()) + ".csv")).string();
  std::int64_t bytes = 0;
  for (auto _ : state) {
    auto writer = RecordWriter::Open(path, {"g0", "g1", "g2", "g3", "g4", "g5"}, 0.01, {});
    for (int r = 0; r < 4; ++r) {
      if (!(*writer)->Append(chunk).ok()) std::abort();
    }
    if (!(*writer)->Close().ok()) std::abort();
    bytes = FileSize(path);
  }
  state.SetBytesProcessed(state.iterations() * bytes);
  std::remove(path.c_str());
}
BENCHMARK(BM_WriteCsv)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace vgyro
