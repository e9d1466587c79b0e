// Exact estimator-covariance kernels (MATH.md §3) against an independent brute-force derivation.
//
// Brute force: each Allan estimate of one gyro is a quadratic form AC(m) = y' A_m y in the N rate
// samples. For zero-mean Gaussian y with covariance S, Cov(y'Ay, y'By) = 2 tr(A S B S). With
// S = R S_r + Q S_q (single gyro, S_r = I, S_q the random-walk sample covariance), the kernel
// structure of allan.h gives Cov = c_r R^2 + c_q Q^2 + c_x R Q, hence
//   c_r = 2 tr(A S_r B S_r),  c_q = 2 tr(A S_q B S_q),  c_x = 2 tr(A S_r B S_q) + 2 tr(A S_q B S_r).
// S_q: point sampling b_k = sum_{l<k} u_l -> min(k, l); interval average of a Brownian motion over
// [k, k+1): E[ybar_k ybar_l] = min(k, l) + 1/2 (k != l), k + 1/3 (k == l).
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/allan/allan.h"

namespace vgyro {
namespace {

// Rows: the second-difference filters (cluster-mean differences) used by the estimator; A = D'D/(2 n).
Eigen::MatrixXd DifferenceMatrix(AllanEstimator est, int n, int m) {
  std::vector<int> starts;
  if (est == AllanEstimator::kOverlapping) {
    for (int k = 0; k + 2 * m <= n; ++k) starts.push_back(k);
  } else {
    for (int c = 0; (c + 2) * m <= n; ++c) starts.push_back(c * m);
  }
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(starts.size()), n);
  for (size_t r = 0; r < starts.size(); ++r) {
    for (int t = 0; t < m; ++t) {
      d(static_cast<Eigen::Index>(r), starts[r] + t) -= 1.0 / m;
      d(static_cast<Eigen::Index>(r), starts[r] + m + t) += 1.0 / m;
    }
  }
  return d;
}

Eigen::MatrixXd QuadraticForm(AllanEstimator est, int n, int m) {
  const Eigen::MatrixXd d = DifferenceMatrix(est, n, m);
  return d.transpose() * d / (2.0 * static_cast<double>(d.rows()));
}

Eigen::MatrixXd RandomWalkCovariance(int n, RandomWalkSampling sampling) {
  Eigen::MatrixXd s(n, n);
  for (int k = 0; k < n; ++k) {
    for (int l = 0; l < n; ++l) {
      const double lo = std::min(k, l);
      s(k, l) = sampling == RandomWalkSampling::kPoint ? lo : (k == l ? lo + 1.0 / 3.0 : lo + 0.5);
    }
  }
  return s;
}

CovarianceKernel BruteForce(AllanEstimator est, int n, int m1, int m2, RandomWalkSampling sampling) {
  const Eigen::MatrixXd a = QuadraticForm(est, n, m1), b = QuadraticForm(est, n, m2);
  const Eigen::MatrixXd sq = RandomWalkCovariance(n, sampling);
  CovarianceKernel k;
  k.c_r = 2.0 * (a * b).trace();
  k.c_q = 2.0 * (a * sq * b * sq).trace();
  k.c_x = 2.0 * (a * b * sq).trace() + 2.0 * (a * sq * b).trace();
  return k;
}

void ExpectKernelNear(const CovarianceKernel& got, const CovarianceKernel& want, double rel) {
  EXPECT_NEAR(got.c_r, want.c_r, rel * std::abs(want.c_r));
  EXPECT_NEAR(got.c_q, want.c_q, rel * std::abs(want.c_q));
  EXPECT_NEAR(got.c_x, want.c_x, rel * std::abs(want.c_x));
}

struct Case {
  int n, m1, m2;
};

TEST(AllanKernels, MatchBruteForceTraceFormulaBothEstimatorsBothSamplings) {
  // Octave and non-octave pairs, N multiple and not multiple of the scales.
  const std::vector<Case> cases = {{64, 1, 1},  {64, 2, 8},  {67, 3, 3},  {67, 3, 5},  {100, 4, 6},
                                   {101, 7, 10}, {96, 8, 32}, {97, 16, 16}, {90, 5, 45}, {120, 12, 18}};
  for (AllanEstimator est : {AllanEstimator::kNonOverlapping, AllanEstimator::kOverlapping}) {
    for (RandomWalkSampling sampling : {RandomWalkSampling::kPoint, RandomWalkSampling::kIntervalAverage}) {
      for (const Case& c : cases) {
        SCOPED_TRACE(std::string(AllanEstimatorName(est)) + (sampling == RandomWalkSampling::kPoint ? " point" : " avg") +
                     " N=" + std::to_string(c.n) + " m1=" + std::to_string(c.m1) + " m2=" + std::to_string(c.m2));
        const CovarianceKernel want = BruteForce(est, c.n, c.m1, c.m2, sampling);
        ExpectKernelNear(EstimatorKernel(est, c.n, c.m1, c.m2, sampling), want, 1e-10);
        ExpectKernelNear(EstimatorKernel(est, c.n, c.m2, c.m1, sampling), want, 1e-10);  // symmetric
      }
    }
  }
}

// (Was named ...ForPointSamplingOctaves while comparing with the interval-average kernel.) The paper's
// closed forms are the interval-averaged random walk's kernel (allan.h), not the point-sampled one:
// their c_Q differs from the point-sampled kernel by far more than the 1e-9 agreement checked here.
TEST(AllanKernels, PaperClosedFormsEqualExactKernelForIntervalAveragedOctaves) {
  // MATH.md §3 closed forms (c_R, c_Q and the derived c_X) for m2 = p m1, N a multiple of m2.
  for (std::int64_t n : {std::int64_t{1} << 10, std::int64_t{1} << 14, std::int64_t{3} << 12}) {
    for (std::int64_t m1 = 1; m1 <= n / 16; m1 *= 2) {
      for (std::int64_t m2 = m1; m2 <= n / 8; m2 *= 2) {
        SCOPED_TRACE("N=" + std::to_string(n) + " m1=" + std::to_string(m1) + " m2=" + std::to_string(m2));
        const CovarianceKernel paper = PaperOctaveKernel(n, m1, m2);
        ExpectKernelNear(paper,
                         EstimatorKernel(AllanEstimator::kNonOverlapping, n, m1, m2, RandomWalkSampling::kIntervalAverage), 1e-9);
        const CovarianceKernel point = EstimatorKernel(AllanEstimator::kNonOverlapping, n, m1, m2, RandomWalkSampling::kPoint);
        // The conventions differ at small scales (the gap falls like 1/m2^2).
        if (m1 == 1 && m2 <= 8) {
          EXPECT_GT(std::abs(point.c_q / paper.c_q - 1.0), 1e-3);
        }
      }
    }
  }
}

TEST(AllanKernels, CovarianceOfEntriesHasWishartStructure) {
  // With Q = 0 the Allan covariance matrix estimate is a sum of outer products of Gaussian vectors
  // with covariance proportional to R: Cov(AC_ij, AC_kl) proportional to R_ik R_jl + R_il R_jk.
  Eigen::MatrixXd r(3, 3);
  r << 2.0, 0.3, -0.5, 0.3, 1.0, 0.2, -0.5, 0.2, 1.5;
  const Eigen::MatrixXd q = Eigen::MatrixXd::Zero(3, 3);
  const CovarianceKernel k = EstimatorKernel(AllanEstimator::kNonOverlapping, 256, 4, 4);
  EXPECT_DOUBLE_EQ(AllanEntryCovariance(k, r, q, 0, 1, 0, 1), 0.5 * k.c_r * (r(0, 0) * r(1, 1) + r(0, 1) * r(0, 1)));
  EXPECT_DOUBLE_EQ(AllanEntryCovariance(k, r, q, 0, 0, 0, 0), k.c_r * r(0, 0) * r(0, 0));
  const AllanKernelTable table = ComputeKernelTable(AllanEstimator::kNonOverlapping, 256, {2, 4, 8});
  const std::vector<AllanEntry> entries = AllanEntries(3, 3);
  ASSERT_EQ(entries.size(), 18u);
  const Eigen::MatrixXd c = AllanEstimateCovariance(table, r, r * 1e-3, entries);
  EXPECT_EIGEN_NEAR(c, c.transpose(), 0.0, 0.0);
  EXPECT_GT(c.selfadjointView<Eigen::Lower>().ldlt().vectorD().minCoeff(), 0.0);
  EXPECT_EQ(AllanEntries(3, 2, false).size(), 6u);
}

// AllanEstimateCovariance for a 3-gyro array, full R and Q, both estimators, three scales, all 18
// entries (i <= j): against the covariance of quadratic forms in the stacked samples x = vec(Y')
// (gyro-major, N per gyro), computed here without the kernels: AC_ij(m) = x' U x with
// U = sym(E_ij (x) A_m) (A_m the estimator's N x N form, E_ij the unit matrix), x ~ N(0, S),
// S = R_d (x) I + Q_d (x) S_q (interval-averaged random walk), and Cov(x'Ux, x'Vx) = 2 tr(U S V S).
TEST(AllanKernels, EstimateCovarianceMatchesStackedQuadraticForms) {
  const int n = 40, g = 3;
  Eigen::MatrixXd r(3, 3), q(3, 3);
  r << 2.0, 0.3, -0.5, 0.3, 1.0, 0.2, -0.5, 0.2, 1.5;
  q << 0.04, 0.01, 0.0, 0.01, 0.02, -0.005, 0.0, -0.005, 0.03;
  const std::vector<std::int64_t> scales = {1, 3, 8};
  const Eigen::MatrixXd sq = RandomWalkCovariance(n, RandomWalkSampling::kIntervalAverage);
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(g * n, g * n);
  for (int a = 0; a < g; ++a)
    for (int b = 0; b < g; ++b)
      S.block(a * n, b * n, n, n) = r(a, b) * Eigen::MatrixXd::Identity(n, n) + q(a, b) * sq;
  for (AllanEstimator est : {AllanEstimator::kNonOverlapping, AllanEstimator::kOverlapping}) {
    const AllanKernelTable table = ComputeKernelTable(est, n, scales);
    const std::vector<AllanEntry> entries = AllanEntries(g, scales.size());
    const Eigen::MatrixXd got = AllanEstimateCovariance(table, r, q, entries);
    std::vector<Eigen::MatrixXd> forms;
    for (const AllanEntry& e : entries) {
      const Eigen::MatrixXd A = QuadraticForm(est, n, static_cast<int>(scales[static_cast<size_t>(e.scale)]));
      Eigen::MatrixXd U = Eigen::MatrixXd::Zero(g * n, g * n);
      U.block(e.i * n, e.j * n, n, n) += 0.5 * A;
      U.block(e.j * n, e.i * n, n, n) += 0.5 * A;
      forms.push_back(U * S);
    }
    const Eigen::Index p = static_cast<Eigen::Index>(entries.size());
    Eigen::MatrixXd want(p, p);
    for (Eigen::Index a = 0; a < p; ++a)
      for (Eigen::Index b = 0; b < p; ++b) want(a, b) = 2.0 * (forms[a] * forms[b]).trace();
    SCOPED_TRACE(AllanEstimatorName(est));
    EXPECT_EIGEN_NEAR(got, want, 1e-10, 1e-14 * want.cwiseAbs().maxCoeff());
    // A check that can fail: a different Q gives a different covariance.
    EXPECT_GT((AllanEstimateCovariance(table, r, 2.0 * q, entries) - want).cwiseAbs().maxCoeff(),
              1e-3 * want.cwiseAbs().maxCoeff());
  }
}

}  // namespace
}  // namespace vgyro
