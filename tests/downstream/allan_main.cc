// Downstream consumer of vgyro::allan alone (no Ceres may be needed to find or link it): the Allan
// covariance of a simulated array, checked against the model. Exit 0 only when every check passes.
#include <cmath>
#include <cstdio>

#include <Eigen/Core>

#include "vgyro/allan/allan.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

int main() {
  // Two gyros with correlated white noise only (Q = 0), T = 1 s.
  Eigen::MatrixXd R(2, 2);
  R << 4e-6, 1e-6, 1e-6, 9e-6;
  auto model = vgyro::ArrayNoiseModel::Create(1.0, R, Eigen::MatrixXd::Zero(2, 2));
  if (!model.ok()) {
    std::fprintf(stderr, "allan_only: model: %s\n", model.status().ToString().c_str());
    return 1;
  }
  vgyro::SimulatorOptions sim_options;
  sim_options.seed = 11;
  auto sim = vgyro::ArraySimulator::Create(*model, sim_options);
  if (!sim.ok()) {
    std::fprintf(stderr, "allan_only: simulator: %s\n", sim.status().ToString().c_str());
    return 1;
  }
  const Eigen::Index n = 65536;
  const std::int64_t m = 16;
  Eigen::MatrixXd y(2, n);
  sim->Generate(y);
  auto set = vgyro::ComputeAllanCovariance(y, 1.0, vgyro::InputKind::kRate, vgyro::AllanEstimator::kNonOverlapping,
                                           {m});
  if (!set.ok()) {
    std::fprintf(stderr, "allan_only: %s\n", set.status().ToString().c_str());
    return 1;
  }
  // White noise: E[AC(m)] = R_d / m. The M - 1 second differences d_c of the non-overlapping estimator
  // are MA(1) with lag-one correlation -1/2, so Var(AV) = 2 AV^2 (1 + 2 (1/2)^2) / (M - 1) = 3 AV^2 / (M - 1);
  // allow 5 standard errors.
  const double clusters = static_cast<double>(n / m);
  int failures = 0;
  for (int i = 0; i < 2; ++i) {
    const double expected = model->R_per_sample()(i, i) / static_cast<double>(m);
    const double got = set->ac[0](i, i);
    const double tol = 5.0 * expected * std::sqrt(3.0 / (clusters - 1.0));
    const bool ok = std::isfinite(got) && std::abs(got - expected) <= tol;
    std::printf("allan_only: AC_%d%d(m=%lld) = %.6e, model %.6e (tol %.1e) %s\n", i, i, static_cast<long long>(m),
                got, expected, tol, ok ? "ok" : "FAIL");
    if (!ok) ++failures;
  }
  // The cross term has the model's sign and is symmetric.
  const double cross = set->ac[0](0, 1);
  if (!(cross > 0.0) || cross != set->ac[0](1, 0)) {
    std::printf("allan_only: AC_01 = %.6e, AC_10 = %.6e: FAIL (expected positive, symmetric)\n", cross,
                set->ac[0](1, 0));
    ++failures;
  }
  if (failures != 0) return 1;
  std::printf("allan_only: OK\n");
  return 0;
}
