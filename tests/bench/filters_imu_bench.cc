// Virtual IMU throughput (issue 18 targets): 3-axis OLC batch >= 100 M gyro-samples/s at m = 24; the
// steady-state 3-axis Kalman filter <= 1 us per epoch at m = 24; the parity FDI per epoch (steady state).
// Run from a Release build on an idle machine: build/release/tests/bench/bench_filters_imu
#include <benchmark/benchmark.h>

#include "filters/imu_array_util.h"
#include "vgyro/filters/imu_fdi.h"
#include "vgyro/filters/imu_fuser.h"

namespace vgyro {
namespace {

void BM_ImuOlcBatch(benchmark::State& state) {
  const int n_imu = static_cast<int>(state.range(0));
  const int m = 3 * n_imu;
  const Eigen::MatrixXd H = testing::RandomImuArrayH(n_imu, 1);
  const ArrayNoiseModel model = testing::ImuArrayModel(m, 1e-6, 1e-8, 2);
  const Eigen::Index n = 1 << 16;
  auto sim = ArraySimulator::Create(model, {});
  Eigen::MatrixXd y(m, n);
  sim->Generate(y);
  FuserOptions opt;
  auto f = MakeImuFuser(opt, model, H);
  ImuFuseBatch out;
  Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(n, 0.0, static_cast<double>(n - 1) * 0.01);
  for (auto _ : state) {
    benchmark::DoNotOptimize((*f)->UpdateBatch(t, y, &out));
    t.array() += static_cast<double>(n) * 0.01;
    benchmark::ClobberMemory();
  }
  state.counters["gyro_samples_per_s"] =
      benchmark::Counter(static_cast<double>(state.iterations() * n * m), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ImuOlcBatch)->Arg(2)->Arg(8);

void BM_ImuKalmanSteadyStateEpoch(benchmark::State& state) {
  const int n_imu = static_cast<int>(state.range(0));
  const int m = 3 * n_imu;
  const Eigen::MatrixXd H = testing::RandomImuArrayH(n_imu, 3);
  const ArrayNoiseModel model = testing::ImuArrayModel(m, 1e-6, 1e-6, 4);
  FuserOptions opt;
  opt.kind = FuserKind::kKalman;
  opt.kalman_steady_state = true;
  auto created = KalmanImuFuser::Create(opt, model, H);
  KalmanImuFuser& f = **created;
  auto sim = ArraySimulator::Create(model, {});
  Eigen::MatrixXd y(m, 4096);
  sim->Generate(y);
  double t = 0.0;
  while (!f.using_steady_gain()) {   // warm-up (time-varying) outside the timing
    (void)f.Update(t, y.col(0));
    t += 0.01;
  }
  Eigen::Index k = 0;
  for (auto _ : state) {
    auto r = f.Update(t, y.col(k));
    benchmark::DoNotOptimize(r);
    t += 0.01;
    k = (k + 1) & 4095;
  }
  state.counters["epochs_per_s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ImuKalmanSteadyStateEpoch)->Arg(8);

void BM_ParityFdiEpoch(benchmark::State& state) {
  const Eigen::MatrixXd H = testing::RandomImuArrayH(8, 5);
  const ArrayNoiseModel model = testing::ImuArrayModel(24, 1e-6, 1e-6, 6);
  auto f = ParityFdi::Create(model, H, {});
  auto sim = ArraySimulator::Create(model, {});
  Eigen::MatrixXd y(24, 4096);
  sim->Generate(y);
  for (int w = 0; w < 20000; ++w) (void)f->Update(y.col(w & 4095));   // past the time-varying phase
  Eigen::Index k = 0;
  for (auto _ : state) {
    auto r = f->Update(y.col(k));
    benchmark::DoNotOptimize(r);
    k = (k + 1) & 4095;
  }
}
BENCHMARK(BM_ParityFdiEpoch);

}  // namespace
}  // namespace vgyro
