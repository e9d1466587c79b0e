// Downstream consumer (navigation-stack style) of vgyro::filters alone: builds an array noise model in
// code, simulates it, runs the optimal linear combination (OLC) fuser over it and checks the weights and
// the noise of the fused output against the model. Exit 0 only when every check passes.
#include <cmath>
#include <cstdio>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "vgyro/filters/fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

int main() {
  // Three gyros, T = 0.01 s; correlated drift (Q) so the OLC weights are not the average.
  const double T = 0.01;
  Eigen::MatrixXd R(3, 3), Q(3, 3);
  R << 1e-6, 0, 0,
       0, 2e-6, 0,
       0, 0, 4e-6;
  Q << 4e-10, 1e-10, 0,
       1e-10, 2e-10, -0.5e-10,
       0, -0.5e-10, 3e-10;
  auto model = vgyro::ArrayNoiseModel::Create(T, R, Q, {"a", "b", "c"});
  if (!model.ok()) {
    std::fprintf(stderr, "nav_fuse: model: %s\n", model.status().ToString().c_str());
    return 1;
  }
  vgyro::FuserOptions options;
  options.kind = vgyro::FuserKind::kOlc;
  auto fuser = vgyro::MakeFuser(options, *model);
  if (!fuser.ok()) {
    std::fprintf(stderr, "nav_fuse: MakeFuser: %s\n", fuser.status().ToString().c_str());
    return 1;
  }
  int failures = 0;
  // Weights: c = Q^-1 1 / (1'Q^-1 1), computed here independently.
  const Eigen::VectorXd qi1 = Q.ldlt().solve(Eigen::VectorXd::Ones(3));
  const Eigen::VectorXd c = qi1 / qi1.sum();
  const Eigen::VectorXd w = (*fuser)->weights();
  if (w.size() != 3 || !((w - c).cwiseAbs().maxCoeff() <= 1e-12)) {
    std::fprintf(stderr, "nav_fuse: OLC weights differ from Q^-1 1 / (1'Q^-1 1)\n");
    ++failures;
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
  vgyro::FuseBatch out;
  const vgyro::Status st = (*fuser)->UpdateBatch(0.0, y, &out);
  if (!st.ok() || out.size() != n || !out.rate_rad_s.allFinite()) {
    std::fprintf(stderr, "nav_fuse: UpdateBatch: %s\n", st.ToString().c_str());
    return 1;
  }
  // The fused output is a virtual gyro with white noise c'R_d c and random-walk increments c'Q_d c, so
  // its first differences have variance s2 = 2 c'R_d c + c'Q_d c (the simulator's interval averaging
  // changes the random-walk part by O(Q_d), below 1e-3 of s2 here, well inside the tolerance).
  // The differences are MA(1) with lag-1 correlation about -1/2, so the sample variance has standard
  // error s2 sqrt((2 / n) (1 + 2 (1/2)^2)) = s2 sqrt(3 / n); allow 5 standard errors.
  const Eigen::VectorXd d = out.rate_rad_s.tail(n - 1) - out.rate_rad_s.head(n - 1);
  const double var = d.squaredNorm() / static_cast<double>(n - 1);
  const double s2 = 2.0 * c.dot(model->R_per_sample() * c) + c.dot(model->Q_per_sample() * c);
  const double tol = 5.0 * s2 * std::sqrt(3.0 / static_cast<double>(n - 1));
  const bool ok = std::abs(var - s2) <= tol;
  std::printf("nav_fuse: %s fused output: variance of differences %.6e, model %.6e (tol %.1e) %s\n",
              (*fuser)->name().c_str(), var, s2, tol, ok ? "ok" : "FAIL");
  if (!ok) ++failures;
  const double pred_arw = (*fuser)->Predicted().arw_psd_rad2_per_s;
  if (!(std::abs(pred_arw - c.dot(R * c)) <= 1e-12 * c.dot(R * c))) {
    std::fprintf(stderr, "nav_fuse: predicted ARW %.6e is not c'Rc = %.6e\n", pred_arw, c.dot(R * c));
    ++failures;
  }
  if (failures != 0) return 1;
  std::printf("nav_fuse: OK\n");
  return 0;
}
