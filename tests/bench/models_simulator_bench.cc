// Simulator throughput (issue 2 target: >= 50 M gyro-samples/s). items_per_second = gyro-samples/s
// (epochs x gyros). Run from a Release build on an otherwise idle machine:
//   build/release/tests/bench/bench_models_simulator
#include <benchmark/benchmark.h>

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// The 6-gyro reference array (MATH.md §8), chunks of state.range(0) epochs.
void BM_SimulateReferenceArray(benchmark::State& state) {
  SimulatorOptions opt;
  opt.seed = 42;
  opt.sampling = state.range(1) ? RandomWalkSampling::kIntervalAverage : RandomWalkSampling::kPoint;
  auto sim = ArraySimulator::Create(ReferenceSixGyroModel(), opt);
  if (!sim.ok()) {
    state.SkipWithError(sim.status().ToString().c_str());
    return;
  }
  Eigen::MatrixXd chunk(sim->num_gyros(), state.range(0));
  for (auto _ : state) {
    sim->Generate(chunk);
    benchmark::DoNotOptimize(chunk.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * chunk.size());
  state.SetLabel("gyro-samples");
}
BENCHMARK(BM_SimulateReferenceArray)->Args({65536, 1})->Args({65536, 0})->Args({4096, 1})->Unit(benchmark::kMillisecond);

// A larger array: cost per gyro-sample grows with g (g x g products).
void BM_SimulateIdentityArray(benchmark::State& state) {
  const int g = static_cast<int>(state.range(0));
  auto model = ArrayNoiseModel::Create(1.0, Eigen::MatrixXd::Identity(g, g), 1e-6 * Eigen::MatrixXd::Identity(g, g));
  auto sim = ArraySimulator::Create(*model, {});
  Eigen::MatrixXd chunk(g, 65536);
  for (auto _ : state) {
    sim->Generate(chunk);
    benchmark::DoNotOptimize(chunk.data());
  }
  state.SetItemsProcessed(state.iterations() * chunk.size());
}
BENCHMARK(BM_SimulateIdentityArray)->Arg(2)->Arg(28)->Unit(benchmark::kMillisecond);

// The normal generator alone (items = normals).
void BM_FillNormal(benchmark::State& state) {
  NormalRng rng(7);
  Eigen::VectorXd buf(1 << 16);
  for (auto _ : state) {
    rng.FillNormal(buf.data(), buf.size());
    benchmark::DoNotOptimize(buf.data());
  }
  state.SetItemsProcessed(state.iterations() * buf.size());
}
BENCHMARK(BM_FillNormal);

}  // namespace
}  // namespace vgyro
