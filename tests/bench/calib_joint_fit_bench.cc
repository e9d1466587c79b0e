// Speed target of issue 18 item 2: the joint calibration of an m = 24 gyro array (8 IMUs x 3 axes,
// full R with cross-correlations, full Q) on N = 10^6 epochs within 10 s for the whole command. This
// benchmark times the joint fit alone (FitJoint with --full-r's options, paper start included) on
// Allan statistics computed once from a simulated record, as `vgyro calibrate --full-r` computes them
// (overlapping estimator, octave scales). Run from a Release build, alone:
//   build/release/tests/bench/bench_calib_joint_fit
// Counters: reweightings, solver iterations, chi2/dof (the same numbers on every run: fixed seed).
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include <Eigen/Core>
#include <benchmark/benchmark.h>

#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// 8 IMUs x 3 axes, T = 0.01 s. R: ARW 0.2-0.5 deg/sqrt(h) per gyro, correlation 0.30 within an IMU
// and 0.08 across IMUs. Q: two common drift factors plus individual drifts, RRW 3-8 deg/h/sqrt(h).
ArrayNoiseModel ImuArray24() {
  constexpr int g = 24;
  constexpr double kDeg = M_PI / 180.0;
  NormalRng rng(18);
  Eigen::VectorXd arw(g), rrw(g);
  Eigen::MatrixXd f(g, 2);
  for (int i = 0; i < g; ++i) {
    arw(i) = (0.2 + 0.3 * rng.Uniform()) * kDeg / 60.0;          // rad/sqrt(s)
    rrw(i) = (3.0 + 5.0 * rng.Uniform()) * kDeg / 3600.0 / 60.0;  // rad/s/sqrt(s)
    f(i, 0) = 0.5 * rng.Normal();
    f(i, 1) = 0.5 * rng.Normal();
  }
  Eigen::MatrixXd r(g, g), q(g, g);
  for (int i = 0; i < g; ++i) {
    for (int j = 0; j < g; ++j) {
      const double c = (i == j ? 0.70 : 0.0) + (i / 3 == j / 3 ? 0.22 : 0.0) + 0.08;
      r(i, j) = arw(i) * arw(j) * c;
      q(i, j) = rrw(i) * rrw(j) * (f.row(i).dot(f.row(j)) + (i == j ? 1.0 : 0.0));
    }
  }
  auto m = ArrayNoiseModel::Create(0.01, r, q);
  if (!m.ok()) std::abort();
  return *m;
}

const AllanCovarianceSet& Set24() {
  static const AllanCovarianceSet* set = [] {
    constexpr std::int64_t kN = 1000000;
    SimulatorOptions so;
    so.seed = 7;
    auto sim = ArraySimulator::Create(ImuArray24(), so);
    if (!sim.ok()) std::abort();
    Eigen::MatrixXd y(24, kN);
    sim->Generate(y);
    auto m = MakeScales("octave", kN, AllanEstimator::kOverlapping);
    if (!m.ok()) std::abort();
    auto s = ComputeAllanCovariance(y, 0.01, InputKind::kRate, AllanEstimator::kOverlapping, *m);
    if (!s.ok()) std::abort();
    return new AllanCovarianceSet(std::move(*s));
  }();
  return *set;
}

void BM_JointFit_24Gyros_FullR_1e6(benchmark::State& state) {
  const AllanCovarianceSet& set = Set24();
  JointFitOptions opt;
  opt.full_r = true;
  for (auto _ : state) {
    auto fit = FitJoint(set, opt);
    if (!fit.ok()) {
      state.SkipWithError(fit.status().message().c_str());
      return;
    }
    state.counters["reweightings"] = fit->summary.reweightings;
    state.counters["solver_iterations"] = fit->summary.solver_iterations;
    state.counters["chi2_per_dof"] = fit->summary.chi2_per_dof;
    benchmark::DoNotOptimize(fit->q_d(0, 0));
  }
}
BENCHMARK(BM_JointFit_24Gyros_FullR_1e6)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace vgyro
