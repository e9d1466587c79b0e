// Performance targets of the Allan engine (issue 3). Single thread. Run from a Release build, alone:
//   build/release/tests/bench/bench_calib_allan --benchmark_min_time=1x
// Data: i.i.d. normal samples (timing does not depend on the noise model). Memory: g = 28, N = 1e7
// holds 2.2 GB.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <benchmark/benchmark.h>

#include "vgyro/calib/allan.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr std::int64_t kN = 10000000;

const Eigen::MatrixXd& Data(int g, std::int64_t n) {
  static Eigen::MatrixXd* cached = nullptr;
  if (cached == nullptr || cached->rows() != g || cached->cols() != n) {
    delete cached;
    cached = new Eigen::MatrixXd(g, n);
    NormalRng rng(12345);
    rng.FillNormal(cached->data(), cached->size());
  }
  return *cached;
}

// About 100 log-spaced cluster sizes from 1 to 1e6 (tau up to N/10).
std::vector<std::int64_t> LogScales() {
  std::vector<std::int64_t> m;
  for (int i = 0; i < 100; ++i) {
    const auto v = static_cast<std::int64_t>(std::llround(std::pow(10.0, 6.0 * i / 99.0)));
    if (m.empty() || v != m.back()) m.push_back(v);
  }
  return m;
}

// Target 1: one gyro, N = 1e7, fully overlapping, ~100 log-spaced tau: <= 0.3 s.
void BM_Overlapping_1Gyro_1e7_LogTaus(benchmark::State& state) {
  const Eigen::MatrixXd& y = Data(1, kN);
  const std::vector<std::int64_t> m = LogScales();
  for (auto _ : state) {
    auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, m, false);
    benchmark::DoNotOptimize(set->ac.back()(0, 0));
  }
  state.counters["scales"] = static_cast<double>(m.size());
}
BENCHMARK(BM_Overlapping_1Gyro_1e7_LogTaus)->Unit(benchmark::kMillisecond)->MinTime(2.0);

// Target 2: g = 28, N = 1e7, full non-overlapping octave covariance within 3x of one plain summing pass.
void BM_NonOverlappingOctave_28Gyros_1e7(benchmark::State& state) {
  const Eigen::MatrixXd& y = Data(28, kN);
  auto m = MakeScales("octave", kN, AllanEstimator::kNonOverlapping);
  for (auto _ : state) {
    auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kNonOverlapping, *m);
    benchmark::DoNotOptimize(set->ac.back()(0, 1));
  }
  state.counters["scales"] = static_cast<double>(m->size());
}
BENCHMARK(BM_NonOverlappingOctave_28Gyros_1e7)->Unit(benchmark::kMillisecond)->Iterations(3);

// The memory floor for target 2: one pass that only sums the same 28 x 1e7 doubles.
void BM_PlainSumPass_28Gyros_1e7(benchmark::State& state) {
  const Eigen::MatrixXd& y = Data(28, kN);
  for (auto _ : state) {
    // Column by column (contiguous, vectorized across gyros); Eigen's rowwise().sum() on a
    // column-major matrix walks each row with a stride and is not a memory-floor pass.
    Eigen::VectorXd s = Eigen::VectorXd::Zero(28);
    for (Eigen::Index k = 0; k < y.cols(); ++k) s += y.col(k);
    benchmark::DoNotOptimize(s(0));
  }
}
BENCHMARK(BM_PlainSumPass_28Gyros_1e7)->Unit(benchmark::kMillisecond)->Iterations(5);

// Target 2 on a shared host: the two benchmarks above run minutes apart, and other machines' memory traffic
// can change the plain pass between them by 2-3x. Here each iteration runs the octave covariance and then the
// plain pass, back to back; the counters are the minimum of each over the iterations, the ratio of those
// minima and the median of the per-iteration ratios. Only a plain pass near its quiet value (about 125 ms
// on the reference machine) says anything about the 3x target: under memory contention the plain pass
// slows more than the compute-bound octave pass and the ratio drops.
void BM_OctaveOverPlain_28Gyros_1e7(benchmark::State& state) {
  const Eigen::MatrixXd& y = Data(28, kN);
  auto m = MakeScales("octave", kN, AllanEstimator::kNonOverlapping);
  std::vector<double> octave, plain, ratio;
  using Clock = std::chrono::steady_clock;
  for (auto _ : state) {
    const auto t0 = Clock::now();
    auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kNonOverlapping, *m);
    benchmark::DoNotOptimize(set->ac.back()(0, 1));
    const auto t1 = Clock::now();
    Eigen::VectorXd s = Eigen::VectorXd::Zero(28);
    for (Eigen::Index k = 0; k < y.cols(); ++k) s += y.col(k);
    benchmark::DoNotOptimize(s(0));
    const auto t2 = Clock::now();
    octave.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    plain.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    ratio.push_back(octave.back() / plain.back());
  }
  const double o = *std::min_element(octave.begin(), octave.end());
  const double p = *std::min_element(plain.begin(), plain.end());
  std::sort(ratio.begin(), ratio.end());
  state.counters["octave_min_ms"] = o;
  state.counters["plain_min_ms"] = p;
  state.counters["ratio_of_mins"] = o / p;
  state.counters["median_ratio"] = ratio[ratio.size() / 2];
}
BENCHMARK(BM_OctaveOverPlain_28Gyros_1e7)->Unit(benchmark::kMillisecond)->Iterations(7);

// Target 3: g = 6, N = 1e7, full fully-overlapping covariance at octave tau: <= 2 s.
void BM_OverlappingOctaveCovariance_6Gyros_1e7(benchmark::State& state) {
  const Eigen::MatrixXd& y = Data(6, kN);
  auto m = MakeScales("octave", kN, AllanEstimator::kOverlapping);
  for (auto _ : state) {
    auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, *m);
    benchmark::DoNotOptimize(set->ac.back()(0, 1));
  }
  state.counters["scales"] = static_cast<double>(m->size());
}
BENCHMARK(BM_OverlappingOctaveCovariance_6Gyros_1e7)->Unit(benchmark::kMillisecond)->Iterations(3);

// Naive baseline for target 3: cumulative sums, then one scale at a time, one epoch at a time, a
// scalar loop over the 21 pairs (no blocking, no vectorized rank update). Linear in N; run on N = 1e7.
void BM_NaiveCumsumOverlappingCovariance_6Gyros_1e7(benchmark::State& state) {
  const Eigen::MatrixXd& y = Data(6, kN);
  auto m = MakeScales("octave", kN, AllanEstimator::kOverlapping);
  for (auto _ : state) {
    Eigen::MatrixXd s(6, kN + 1);
    s.col(0).setZero();
    for (std::int64_t k = 0; k < kN; ++k) s.col(k + 1) = s.col(k) + y.col(k);
    double total = 0.0;
    for (std::int64_t mm : *m) {
      double acc[6][6] = {};
      for (std::int64_t k = 0; k + 2 * mm <= kN; ++k) {
        double d[6];
        for (int i = 0; i < 6; ++i) d[i] = s(i, k + 2 * mm) - 2.0 * s(i, k + mm) + s(i, k);
        for (int i = 0; i < 6; ++i) {
          for (int j = 0; j <= i; ++j) acc[i][j] += d[i] * d[j];
        }
      }
      total += acc[1][0];
    }
    benchmark::DoNotOptimize(total);
  }
}
BENCHMARK(BM_NaiveCumsumOverlappingCovariance_6Gyros_1e7)->Unit(benchmark::kMillisecond)->Iterations(1);

// Kernel table for the fits (exact overlapping estimator covariance, all octave pairs).
void BM_OverlappingKernelTable_1e7(benchmark::State& state) {
  auto m = MakeScales("octave", kN, AllanEstimator::kOverlapping);
  for (auto _ : state) {
    auto t = ComputeKernelTable(AllanEstimator::kOverlapping, kN, *m);
    benchmark::DoNotOptimize(t.kernels.back().c_q);
  }
}
BENCHMARK(BM_OverlappingKernelTable_1e7)->Unit(benchmark::kMillisecond);

void BM_NonOverlappingKernelTable_1e7(benchmark::State& state) {
  auto m = MakeScales("octave", kN, AllanEstimator::kNonOverlapping);
  for (auto _ : state) {
    auto t = ComputeKernelTable(AllanEstimator::kNonOverlapping, kN, *m);
    benchmark::DoNotOptimize(t.kernels.back().c_q);
  }
}
BENCHMARK(BM_NonOverlappingKernelTable_1e7)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace vgyro
