// Binary record writing throughput (issue 14: the binary writer ran at ~52 MB/s while reading reached ~1 GB/s),
// with its baselines measured in the same run, on the same bytes and the same folder:
//   BM_WriteBinary/g        RecordWriter::Open("....bin") + Append of 4 chunks of 65536 epochs + Close (the
//                           data file's rename and the sidecar included), g gyros;
//   BM_RawWriteBaseline/g   the same bytes with open(2) + one write(2) per chunk + close(2) + rename(2): what
//                           the file system allows;
//   BM_MemcpyBaseline/g     the same bytes memcpy'd into a buffer: what memory allows.
// bytes_per_second is the size of the data file (epochs x g x 8 bytes) over the wall time of one whole write.
// Files live in the system temp directory and are removed at exit.
//   build/release/tests/bench/bench_core_binary_write
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

constexpr Eigen::Index kChunkEpochs = 65536;
constexpr int kChunks = 4;

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("vgyro_bench_" + std::to_string(::getpid()) + "_" + name)).string();
}

std::vector<std::string> Names(int g) {
  std::vector<std::string> n;
  for (int i = 0; i < g; ++i) n.push_back("g" + std::to_string(i));
  return n;
}

void SetCounters(benchmark::State& state, int g) {
  const std::int64_t bytes = std::int64_t{kChunks} * kChunkEpochs * g * 8;
  state.SetBytesProcessed(state.iterations() * bytes);
  state.counters["file_MB"] = static_cast<double>(bytes) / 1e6;
}

void BM_WriteBinary(benchmark::State& state) {
  const int g = static_cast<int>(state.range(0));
  const Eigen::MatrixXd chunk = Eigen::MatrixXd::Random(g, kChunkEpochs) * 0.03;
  const std::string path = TempPath("w.bin");
  for (auto _ : state) {
    auto writer = RecordWriter::Open(path, Names(g), 0.01, {});
    if (!writer.ok()) {
      state.SkipWithError(writer.status().ToString().c_str());
      return;
    }
    for (int r = 0; r < kChunks; ++r) {
      if (!(*writer)->Append(chunk).ok()) std::abort();
    }
    if (!(*writer)->Close().ok()) std::abort();
  }
  if (std::filesystem::file_size(path) != static_cast<std::uintmax_t>(kChunks * kChunkEpochs * g * 8)) {
    state.SkipWithError("wrong file size");
  }
  SetCounters(state, g);
  std::remove(path.c_str());
  std::remove((path + ".json").c_str());
}
BENCHMARK(BM_WriteBinary)->Arg(1)->Arg(6)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RawWriteBaseline(benchmark::State& state) {
  const int g = static_cast<int>(state.range(0));
  const Eigen::MatrixXd chunk = Eigen::MatrixXd::Random(g, kChunkEpochs) * 0.03;  // epoch-major already
  const std::string path = TempPath("raw.bin"), tmp = path + ".tmp";
  const size_t n = static_cast<size_t>(chunk.size()) * 8;
  for (auto _ : state) {
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) std::abort();
    for (int r = 0; r < kChunks; ++r) {
      const char* p = reinterpret_cast<const char*>(chunk.data());
      size_t left = n;
      while (left > 0) {
        const ssize_t w = ::write(fd, p, left);
        if (w <= 0) std::abort();
        p += w;
        left -= static_cast<size_t>(w);
      }
    }
    if (::close(fd) != 0 || std::rename(tmp.c_str(), path.c_str()) != 0) std::abort();
  }
  SetCounters(state, g);
  std::remove(path.c_str());
}
BENCHMARK(BM_RawWriteBaseline)->Arg(1)->Arg(6)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_MemcpyBaseline(benchmark::State& state) {
  const int g = static_cast<int>(state.range(0));
  const Eigen::MatrixXd chunk = Eigen::MatrixXd::Random(g, kChunkEpochs) * 0.03;
  const size_t n = static_cast<size_t>(chunk.size()) * 8;
  std::vector<char> buf(n * kChunks);
  for (auto _ : state) {
    for (int r = 0; r < kChunks; ++r) std::memcpy(buf.data() + static_cast<size_t>(r) * n, chunk.data(), n);
    benchmark::DoNotOptimize(buf.data());
    benchmark::ClobberMemory();
  }
  SetCounters(state, g);
}
BENCHMARK(BM_MemcpyBaseline)->Arg(1)->Arg(6)->Arg(64)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace vgyro
