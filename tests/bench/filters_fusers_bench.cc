// Fuser throughput (issue 5 targets): OLC batch >= 200 M gyro-samples/s; steady-state Kalman filter
// <= 0.5 us per epoch at g = 28; time-varying Kalman filter <= 30 us per epoch at g = 28.
// Run from a Release build on an idle machine: build/release/tests/bench/bench_filters_fusers
#include <cstdint>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// g gyros at 100 Hz: white noise 1e-6 rad^2/s each, drift from two common factors plus an own part.
ArrayNoiseModel BenchModel(int g) {
  NormalRng rng(42);
  Eigen::MatrixXd A(g, 2);
  for (int i = 0; i < g; ++i) {
    A(i, 0) = rng.Normal();
    A(i, 1) = rng.Normal();
  }
  Eigen::MatrixXd Q = 1e-6 * (A * A.transpose());
  Q.diagonal().array() += 1e-6;
  auto m = ArrayNoiseModel::Create(0.01, 1e-6 * Eigen::MatrixXd::Identity(g, g), Q);
  return *m;
}

Eigen::MatrixXd Record(const ArrayNoiseModel& model, Eigen::Index n) {
  auto sim = ArraySimulator::Create(model, {});
  Eigen::MatrixXd y(model.num_gyros(), n);
  sim->Generate(y);
  return y;
}

void BM_StaticBatch(benchmark::State& state, FuserKind kind) {
  const int g = static_cast<int>(state.range(0));
  const ArrayNoiseModel model = BenchModel(g);
  const Eigen::Index n = 1 << 16;
  const Eigen::MatrixXd y = Record(model, n);
  FuserOptions opt;
  opt.kind = kind;
  auto f = MakeFuser(opt, model);
  FuseBatch out;
  double t0 = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize((*f)->UpdateBatch(t0, y, &out));
    t0 += static_cast<double>(n) * model.sample_period_s();
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * n * g);  // gyro-samples
  state.counters["gyro_samples_per_s"] = benchmark::Counter(static_cast<double>(state.iterations() * n * g),
                                                            benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_StaticBatch, olc, FuserKind::kOlc)->Arg(6)->Arg(28);
BENCHMARK_CAPTURE(BM_StaticBatch, average, FuserKind::kAverage)->Arg(6)->Arg(28);

// Streaming Update, one epoch per call (the navigation-loop path).
void BM_OlcStreaming(benchmark::State& state) {
  const int g = static_cast<int>(state.range(0));
  const ArrayNoiseModel model = BenchModel(g);
  const Eigen::Index n = 1 << 12;
  const Eigen::MatrixXd y = Record(model, n);
  FuserOptions opt;
  auto f = MakeFuser(opt, model);
  std::int64_t k = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize((*f)->Update(static_cast<double>(k) * 0.01, y.col(k % n)));
    ++k;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_OlcStreaming)->Arg(28);

// gauss_markov: every other gyro has a Gauss-Markov term (tc = 1 s), carried as a filter state (issue 12).
void BM_Kalman(benchmark::State& state, bool steady, bool dropout, bool gauss_markov = false) {
  const int g = static_cast<int>(state.range(0));
  ArrayNoiseModel model = BenchModel(g);
  if (gauss_markov) {
    std::vector<ExtraNoiseTerms> t(static_cast<size_t>(g));
    for (int i = 0; i < g; i += 2) {
      t[static_cast<size_t>(i)].gauss_markov_sigma_rad_s = 1e-3;
      t[static_cast<size_t>(i)].gauss_markov_tau_s = 1.0;
    }
    model.set_extra_terms(t);
  }
  const Eigen::Index n = 1 << 12;
  Eigen::MatrixXd y = Record(model, n);
  if (dropout) y.row(3).setConstant(std::numeric_limits<double>::quiet_NaN());
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_steady_state = steady;
  auto f = MakeFuser(opt, model);
  auto* kf = static_cast<KalmanFuser*>(f->get());
  std::int64_t k = 0;
  // Steady-state mode: get through the time-varying warm-up first (not timed).
  while (steady && !kf->using_steady_gain()) {
    (void)(*f)->Update(static_cast<double>(k) * 0.01, y.col(k % n));
    ++k;
  }
  for (auto _ : state) {
    benchmark::DoNotOptimize((*f)->Update(static_cast<double>(k) * 0.01, y.col(k % n)));
    ++k;
  }
  state.SetItemsProcessed(state.iterations());
  state.counters["us_per_epoch"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * 1e-6,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK_CAPTURE(BM_Kalman, steady_state, true, false)->Arg(6)->Arg(28);
BENCHMARK_CAPTURE(BM_Kalman, steady_state_one_gyro_missing, true, true)->Arg(28);
BENCHMARK_CAPTURE(BM_Kalman, time_varying, false, false)->Arg(6)->Arg(28);
BENCHMARK_CAPTURE(BM_Kalman, time_varying_one_gyro_missing, false, true)->Arg(28);
BENCHMARK_CAPTURE(BM_Kalman, steady_state_gauss_markov, true, false, true)->Arg(6)->Arg(28);
BENCHMARK_CAPTURE(BM_Kalman, time_varying_gauss_markov, false, false, true)->Arg(6)->Arg(28);

}  // namespace
}  // namespace vgyro
