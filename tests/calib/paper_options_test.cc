// PaperOptions::exact_weights and exact_kernels (paper.h): Algorithm 1 recomputed here step by step
// (m0 = argmin AV; S1 = {m < m0/8}; R0 by GLS of AV ~ R/m on S1 with covariance c_R; Q0 = 3 R0/m0^2;
// C = R0^2 c_R + Q0^2 c_Q [+ R0 Q0 c_X]; [R, Q] by GLS on all scales), with the kernels taken from
// PaperOctaveKernel (the default for a non-overlapping octave set) or EstimatorKernel (exact_kernels, or
// any other set), both checked against brute force in allan_kernels_test. N is not a multiple of the
// scales, so the two kernel choices differ, and the cross term c_X is not negligible at the chosen
// R/Q: each option changes the result, and each result must equal its own recomputation (1e-9).
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "vgyro/calib/allan.h"
#include "vgyro/calib/paper.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

struct Gls {
  Eigen::VectorXd x;
  Eigen::MatrixXd cov;
};

// (H'C^-1 H)^-1 H'C^-1 y with a full-pivot LU (not the library's LLT route).
Gls Solve(const Eigen::MatrixXd& H, const Eigen::MatrixXd& C, const Eigen::VectorXd& y) {
  const auto lu = C.fullPivLu();
  const Eigen::MatrixXd CiH = lu.solve(H);
  const Eigen::MatrixXd info = H.transpose() * CiH;
  Gls g;
  g.cov = info.fullPivLu().inverse();
  g.x = g.cov * (CiH.transpose() * y);
  return g;
}

Algorithm1Result ByHand(const std::vector<std::int64_t>& m, const Eigen::VectorXd& av, std::int64_t n, bool paper_kernels,
                        bool cross_term) {
  const Eigen::Index K = static_cast<Eigen::Index>(m.size());
  Eigen::MatrixXd cr(K, K), cq(K, K), cx(K, K);
  for (Eigen::Index a = 0; a < K; ++a) {
    for (Eigen::Index b = 0; b < K; ++b) {
      const std::int64_t lo = std::min(m[a], m[b]), hi = std::max(m[a], m[b]);
      const CovarianceKernel k = paper_kernels ? PaperOctaveKernel(n, lo, hi)
                                               : EstimatorKernel(AllanEstimator::kNonOverlapping, n, m[a], m[b]);
      cr(a, b) = k.c_r;
      cq(a, b) = k.c_q;
      cx(a, b) = k.c_x;
    }
  }
  Algorithm1Result out;
  Eigen::Index k0 = 0;
  av.minCoeff(&k0);
  out.m0 = m[k0];
  std::vector<Eigen::Index> s1;
  for (Eigen::Index k = 0; k < K; ++k) {
    if (8 * m[k] < out.m0) s1.push_back(k);
  }
  EXPECT_FALSE(s1.empty());
  const Eigen::Index k1 = static_cast<Eigen::Index>(s1.size());
  Eigen::MatrixXd h1(k1, 1), c1(k1, k1);
  Eigen::VectorXd y1(k1);
  for (Eigen::Index a = 0; a < k1; ++a) {
    h1(a, 0) = 1.0 / static_cast<double>(m[s1[a]]);
    y1(a) = av(s1[a]);
    for (Eigen::Index b = 0; b < k1; ++b) c1(a, b) = cr(s1[a], s1[b]);
  }
  out.r0_d = Solve(h1, c1, y1).x(0);
  out.q0_d = 3.0 * out.r0_d / static_cast<double>(out.m0 * out.m0);
  Eigen::MatrixXd C = out.r0_d * out.r0_d * cr + out.q0_d * out.q0_d * cq;
  if (cross_term) C += out.r0_d * out.q0_d * cx;
  Eigen::MatrixXd H(K, 2);
  for (Eigen::Index k = 0; k < K; ++k) {
    H(k, 0) = 1.0 / static_cast<double>(m[k]);
    H(k, 1) = static_cast<double>(m[k]) / 3.0;
  }
  const Gls g = Solve(H, C, av);
  out.r_d = g.x(0);
  out.q_d = g.x(1);
  out.r_d_stderr = std::sqrt(g.cov(0, 0));
  out.q_d_stderr = std::sqrt(g.cov(1, 1));
  return out;
}

void ExpectSame(const Algorithm1Result& got, const Algorithm1Result& want, const char* what) {
  EXPECT_EQ(got.m0, want.m0) << what;
  EXPECT_NEAR(got.r0_d, want.r0_d, 1e-9 * std::abs(want.r0_d)) << what;
  EXPECT_NEAR(got.r_d, want.r_d, 1e-9 * std::abs(want.r_d)) << what;
  EXPECT_NEAR(got.q_d, want.q_d, 1e-9 * std::abs(want.q_d)) << what;
  EXPECT_NEAR(got.r_d_stderr, want.r_d_stderr, 1e-9 * want.r_d_stderr) << what;
  EXPECT_NEAR(got.q_d_stderr, want.q_d_stderr, 1e-9 * want.q_d_stderr) << what;
}

TEST(PaperOptions, ExactWeightsAndExactKernelsEachEqualTheirRecomputation) {
  const std::int64_t n = 3 * 4096 + 5;   // not a multiple of the octave scales
  auto model = ArrayNoiseModel::FromPerSample(1.0, Eigen::MatrixXd::Constant(1, 1, 1.0),
                                              Eigen::MatrixXd::Constant(1, 1, 2e-3));
  ASSERT_TRUE(model.ok());
  SimulatorOptions so;
  so.seed = 17;
  auto sim = ArraySimulator::Create(*model, so);
  ASSERT_TRUE(sim.ok());
  Eigen::MatrixXd y(1, n);
  sim->Generate(y);
  auto m = MakeScales("octave", n, AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kNonOverlapping, *m);
  ASSERT_TRUE(set.ok());
  Eigen::VectorXd av(static_cast<Eigen::Index>(m->size()));
  for (size_t k = 0; k < m->size(); ++k) av(static_cast<Eigen::Index>(k)) = set->ac[k](0, 0);

  std::vector<Algorithm1Result> results;
  for (bool exact_kernels : {false, true}) {
    for (bool exact_weights : {false, true}) {
      PaperOptions opt;
      opt.exact_kernels = exact_kernels;
      opt.exact_weights = exact_weights;
      auto a1 = PaperAlgorithm1(*m, av, AllanEstimator::kNonOverlapping, n, opt);
      ASSERT_TRUE(a1.ok()) << a1.status().ToString();
      const std::string what = std::string("exact_kernels ") + (exact_kernels ? "on" : "off") + ", exact_weights " +
                               (exact_weights ? "on" : "off");
      ExpectSame(*a1, ByHand(*m, av, n, !exact_kernels, exact_weights), what.c_str());
      // FitPaper on the one-gyro set runs the same Algorithm 1.
      auto fp = FitPaper(*set, opt);
      ASSERT_TRUE(fp.ok());
      EXPECT_NEAR(fp->q_d(0, 0), a1->q_d, 1e-12 * std::abs(a1->q_d)) << what;
      results.push_back(*a1);
    }
  }
  // Every option changes the answer (so the checks above see four different computations).
  for (size_t a = 0; a < results.size(); ++a) {
    for (size_t b = a + 1; b < results.size(); ++b) {
      EXPECT_GT(std::abs(results[a].q_d / results[b].q_d - 1.0), 1e-7) << a << " vs " << b;
    }
  }
}

}  // namespace
}  // namespace vgyro
