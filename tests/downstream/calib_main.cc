// Downstream consumer of vgyro::calib (links Ceres): the joint fit of a simulated two-gyro array,
// checked against the model it was simulated from. Exit 0 only when every check passes.
#include <cmath>
#include <cstdio>

#include <Eigen/Core>

#include "vgyro/allan/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

int main() {
  // Two gyros, T = 1 s, correlated white noise and independent random walks.
  Eigen::MatrixXd R(2, 2), Q(2, 2);
  R << 4e-6, 1e-6, 1e-6, 9e-6;
  Q << 1e-10, 0, 0, 2e-10;
  auto model = vgyro::ArrayNoiseModel::Create(1.0, R, Q);
  if (!model.ok()) {
    std::fprintf(stderr, "calib_fit: model: %s\n", model.status().ToString().c_str());
    return 1;
  }
  vgyro::SimulatorOptions sim_options;
  sim_options.seed = 5;
  auto sim = vgyro::ArraySimulator::Create(*model, sim_options);
  if (!sim.ok()) {
    std::fprintf(stderr, "calib_fit: simulator: %s\n", sim.status().ToString().c_str());
    return 1;
  }
  const Eigen::Index n = 1 << 18;
  Eigen::MatrixXd y(2, n);
  sim->Generate(y);
  auto m = vgyro::MakeScales("octave", n, vgyro::AllanEstimator::kNonOverlapping);
  if (!m.ok()) {
    std::fprintf(stderr, "calib_fit: %s\n", m.status().ToString().c_str());
    return 1;
  }
  auto set = vgyro::ComputeAllanCovariance(y, 1.0, vgyro::InputKind::kRate, vgyro::AllanEstimator::kNonOverlapping, *m);
  if (!set.ok()) {
    std::fprintf(stderr, "calib_fit: %s\n", set.status().ToString().c_str());
    return 1;
  }
  auto fit = vgyro::FitJoint(*set);
  if (!fit.ok()) {
    std::fprintf(stderr, "calib_fit: FitJoint: %s\n", fit.status().ToString().c_str());
    return 1;
  }
  // The white-noise variances are resolved to a fraction of a percent by 2^18 samples; the fit's GLS
  // standard errors describe their sampling error, so allow 5 of them (a normal estimate is outside
  // with probability 6e-7; the seed is fixed).
  int failures = 0;
  for (int i = 0; i < 2; ++i) {
    const double want = model->R_per_sample()(i, i);
    const double got = fit->r_d(i, i);
    const double se = fit->r_d_stderr(i, i);
    const bool ok = std::isfinite(got) && se > 0.0 && std::abs(got - want) <= 5.0 * se;
    std::printf("calib_fit: R_d(%d,%d) = %.6e +- %.1e, model %.6e %s\n", i, i, got, se, want, ok ? "ok" : "FAIL");
    if (!ok) ++failures;
  }
  if (failures != 0) return 1;
  std::printf("calib_fit: OK\n");
  return 0;
}
