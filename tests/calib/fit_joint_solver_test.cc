// The joint fit's own Levenberg-Marquardt (SolveStructured, calib/src/fit_joint_solve.cc) against
// Ceres's (Solve) on the same normal-equation residual |Uc phin(theta) - w|^2: the same minimizer, so
// from the same start both must stop after the same number of iterations at the same theta (to
// rounding), for a full and a diagonal R, a Cholesky and a factor Q, an interior and a PSD-boundary
// target, capped and uncapped. Internal test: includes calib/src (tests/calib/CMakeLists.txt).
#include <cmath>

#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/QR>
#include <gtest/gtest.h>

#include "anderson_mixing.h"
#include "fit_joint_internal.h"
#include "vgyro/models/simulator.h"

namespace vgyro::joint_internal {
namespace {

struct Case {
  bool full_r;
  int q_rank;        // < 0: Cholesky Q
  int target_rank;   // rank of the target Q (< g: on the PSD boundary)
  int max_iterations;
  double chi2_tolerance;
};

// Normal equations with a random well-conditioned Uc and w = Uc phin_target + noise, phin_target
// from a random R and a Q of the given rank; theta starts at identity-like factors. On the boundary
// Levenberg-Marquardt converges sublinearly and rounding decides where a long run stops, so the
// boundary cases are capped (10 iterations) or stopped by the chi^2 callback.
void RunCase(const Case& c, std::uint64_t seed) {
  const int g = 5;
  Layout lay = MakeLayout(g, c.full_r);
  lay.q_rank = c.q_rank;
  const int n = lay.n_phi();
  NormalRng rng(seed);
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = rng.Normal();
  const Eigen::MatrixXd h = a.transpose() * a / n + Eigen::MatrixXd::Identity(n, n);
  NormalEquations ne;
  ne.uc = h.llt().matrixU();
  Eigen::MatrixXd fr(g, g), fq(g, c.target_rank);
  for (int i = 0; i < g; ++i) {
    for (int j = 0; j < g; ++j) fr(i, j) = rng.Normal();
    for (int k = 0; k < c.target_rank; ++k) fq(i, k) = rng.Normal();
  }
  const Eigen::MatrixXd r = fr * fr.transpose() + Eigen::MatrixXd::Identity(g, g), q = fq * fq.transpose();
  Eigen::VectorXd phin(n);
  for (int p = 0; p < lay.n_pairs; ++p) {
    const int i = lay.pairs[p].first, j = lay.pairs[p].second;
    phin(lay.off_q() + p) = q(i, j);
    if (c.full_r) phin(p) = r(i, j);
  }
  if (!c.full_r) {
    for (int i = 0; i < g; ++i) phin(i) = r(i, i);
  }
  Eigen::VectorXd noise(n);
  // Interior targets get little noise (the minimum stays inside the cone, where LM converges fast);
  // boundary targets (rank < g) more, so that the unconstrained minimum is outside the cone.
  const double noise_sd = c.target_rank < g ? 0.3 : 0.01;
  for (int i = 0; i < n; ++i) noise(i) = noise_sd * rng.Normal();
  ne.w = ne.uc * phin + noise;
  Theta th0;
  const Eigen::MatrixXd l0 = Eigen::MatrixXd::Identity(g, g);
  th0.lq = lay.factor() ? FactorThetaFromQ(l0, lay) : MatrixToTri(l0);
  if (c.full_r) {
    th0.r = MatrixToTri(2.0 * l0);
  } else {
    th0.r.assign(static_cast<size_t>(g), std::log(2.0));
  }
  Theta tc = th0, ts = th0;
  ceres::Problem problem;
  SetupProblem(&problem, lay, &tc, ne);
  const SolveOutcome oc = Solve(&problem, c.max_iterations, c.chi2_tolerance);
  const SolveOutcome os = SolveStructured(ne, lay, &ts, c.max_iterations, c.chi2_tolerance);
  ASSERT_TRUE(oc.ok) << oc.message;
  ASSERT_TRUE(os.ok) << os.message;
  EXPECT_EQ(os.iterations, oc.iterations) << oc.message << " / " << os.message;
  EXPECT_NEAR(os.initial_cost, oc.initial_cost, 1e-10 * oc.initial_cost);
  EXPECT_NEAR(os.final_cost, oc.final_cost, 1e-8 * oc.final_cost + 1e-12);
  // A run to a tolerance ends where the cost changes by less than 1e-12 of itself (Solve's
  // function_tolerance): on a flat valley theta is fixed only to about sqrt(1e-12) there, and rounding
  // decides the last steps. Capped runs follow the same steps and agree closely.
  const double tol = c.max_iterations <= 10 ? 1e-9 : 1e-5;
  for (size_t i = 0; i < tc.lq.size(); ++i) EXPECT_NEAR(ts.lq[i], tc.lq[i], tol * (1.0 + std::abs(tc.lq[i]))) << i;
  for (size_t i = 0; i < tc.r.size(); ++i) EXPECT_NEAR(ts.r[i], tc.r[i], tol * (1.0 + std::abs(tc.r[i]))) << i;
}

TEST(SolveStructured, SameMinimizerAsCeres) {
  const Case cases[] = {
      {true, -1, 5, 10, 0.0},   {true, -1, 2, 10, 0.0},   {true, -1, 2, 200, 1e-4}, {false, -1, 2, 10, 0.0},
      {false, -1, 5, 200, 0.0}, {true, 1, 1, 10, 0.0},    {true, 2, 2, 200, 1e-4},  {false, 1, 2, 50, 0.0},
  };
  std::uint64_t seed = 11;
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << "full_r " << c.full_r << " q_rank " << c.q_rank << " target rank "
                                      << c.target_rank << " max_iterations " << c.max_iterations);
    RunCase(c, seed++);
  }
}

// Anderson acceleration on a linear contraction x <- A x + b (A symmetric, eigenvalues 0.5..0.97): the
// plain iteration needs ln(1e-10) / ln(0.97) ~ 760 steps for 1e-10; the accelerated one, with the
// memory the reweighting uses, must reach the exact fixed point (I - A)^-1 b far sooner (measured: 748
// plain, 92 accelerated; memory 5: 43). The bound (a quarter of the plain count) is loose: it fails when
// the extrapolation does not work (a proposal equal to G(x) gives the plain count).
TEST(AndersonMixing, AcceleratesALinearContractionToItsFixedPoint) {
  const int n = 8;
  Eigen::MatrixXd u = Eigen::MatrixXd::Identity(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) u(i, j) += 0.1 * std::sin(1.0 + 3 * i + 7 * j);
  }
  const Eigen::HouseholderQR<Eigen::MatrixXd> qr(u);
  const Eigen::MatrixXd v = qr.householderQ();
  Eigen::VectorXd lambda(n);
  for (int i = 0; i < n; ++i) lambda(i) = 0.5 + 0.47 * i / (n - 1);
  const Eigen::MatrixXd a = v * lambda.asDiagonal() * v.transpose();
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) b(i) = std::cos(0.3 * i);
  const Eigen::VectorXd fixed = (Eigen::MatrixXd::Identity(n, n) - a).lu().solve(b);
  auto steps = [&](int memory) {
    AndersonMixing mixing(memory);
    Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
    for (int k = 1; k <= 5000; ++k) {
      bool extrapolated = false;
      x = mixing.Propose(x, a * x + b, &extrapolated);
      if (memory == 0) {
        EXPECT_FALSE(extrapolated);
      }
      if ((x - fixed).norm() < 1e-10 * fixed.norm()) return k;
    }
    return 5001;
  };
  const int plain = steps(0);
  const int accelerated = steps(3);
  EXPECT_GT(plain, 600);
  EXPECT_LT(plain, 900);
  EXPECT_LT(accelerated, plain / 4) << "plain " << plain;
}

}  // namespace
}  // namespace vgyro::joint_internal
