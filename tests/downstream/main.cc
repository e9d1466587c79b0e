// Downstream consumer (navigation-stack style): builds an array noise model in code, simulates it and
// checks the white-noise level against the model. Exit 0 only when every check passes.
#include <cmath>
#include <cstdio>

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

int main() {
  // Three gyros, T = 0.01 s, white noise only (Q = 0) so each sample has variance R_d = R / T.
  const double T = 0.01;
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(3, 3);
  R.diagonal() << 1e-6, 2e-6, 4e-6;
  const Eigen::MatrixXd Q = Eigen::MatrixXd::Zero(3, 3);
  auto model = vgyro::ArrayNoiseModel::Create(T, R, Q, {"a", "b", "c"});
  if (!model.ok()) {
    std::fprintf(stderr, "nav_fuse: model: %s\n", model.status().ToString().c_str());
    return 1;
  }
  vgyro::SimulatorOptions sim_options;
  sim_options.seed = 7;
  auto sim = vgyro::ArraySimulator::Create(*model, sim_options);
  if (!sim.ok()) {
    std::fprintf(stderr, "nav_fuse: simulator: %s\n", sim.status().ToString().c_str());
    return 1;
  }
  const Eigen::Index n = 200000;
  Eigen::MatrixXd y(3, n);
  sim->Generate(y);
  // Sample variance of N(0, s2) has standard error s2 sqrt(2 / (n - 1)); allow 5 standard errors.
  int failures = 0;
  for (int i = 0; i < 3; ++i) {
    const double mean = y.row(i).mean();
    const double var = (y.row(i).array() - mean).square().sum() / static_cast<double>(n - 1);
    const double expected = model->R_per_sample()(i, i);
    const double tol = 5.0 * expected * std::sqrt(2.0 / static_cast<double>(n - 1));
    const bool ok = std::isfinite(var) && std::abs(var - expected) <= tol;
    std::printf("nav_fuse: gyro %d sample variance %.6e, model %.6e (tol %.1e) %s\n", i, var, expected, tol,
                ok ? "ok" : "FAIL");
    if (!ok) ++failures;
  }
  if (failures != 0) return 1;
  std::printf("nav_fuse: OK\n");
  return 0;
}
