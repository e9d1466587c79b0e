// Theory on simulated data (MATH.md §2-3): means of AV/AC and the exact estimator covariances
// (cross term included) of both estimators against Monte Carlo. Fixed seeds.
//
// Design. Two gyros with full R_d and Q_d (correlated white noise and random walk), R_d ~ 1,
// Q_d ~ 4e-3 per sample, so the Allan minimum m0 = sqrt(3 R/Q) ~ 27 lies inside the tested scales
// 8..64 and the cross term c_x is a large part of the variance there. N = 2048, K = 24000 runs per
// test (disjoint seed ranges).
// Tolerances:
//  - mean of an estimate over K runs: standard error sqrt(Var/K) with Var from the exact kernel;
//    we allow 4 standard errors (two-sided probability 6e-5 per check for a correct implementation).
//  - covariance of two estimates a, b with correlation rho: the sample covariance of K nearly
//    Gaussian pairs has relative standard error rel_se = sqrt((1 + rho^2) / K) / |rho| (sqrt(2/K) for
//    a variance; the estimates are chi-square-like, whose excess kurtosis adds a little). The issue's
//    target is 5 % at every scale pair tested; we test it on every pair with |rho| >= 0.7, and K is
//    chosen so that 5 % is more than 4 standard errors there: 4 rel_se < 0.05 needs
//    K > (1 + 0.7^2) (4 / 0.05 / 0.7)^2 = 19461 (asserted per pair); K = 24000 gives 4 rel_se <= 4.5 %.
//    (With K = 12000, 5 % was only ~3 standard errors and a correct implementation missed it now and
//    then, e.g. 5.16 % on Cov(AC_11(64)) with the ziggurat stream.) Every pair with |rho| >= 0.2 (all
//    scale pairs) is also checked against 4 of its standard errors.
#include <cmath>
#include <cstdint>
#include <iostream>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr std::int64_t kN = 2048;
constexpr int kRuns = 24000;
const std::vector<std::int64_t> kScales = {8, 16, 32, 64};

struct Entry {
  int scale, i, j;
};
const std::vector<Entry> kEntries = [] {
  std::vector<Entry> e;
  for (int s = 0; s < 4; ++s) {
    e.push_back({s, 0, 0});
    e.push_back({s, 0, 1});
    e.push_back({s, 1, 1});
  }
  return e;
}();

struct MonteCarlo {
  Eigen::MatrixXd R_d, Q_d;
  Eigen::VectorXd mean;  // over runs, per entry
  Eigen::MatrixXd cov;   // sample covariance of the entries
};

MonteCarlo Run(AllanEstimator est, RandomWalkSampling sampling, std::uint64_t seed) {
  MonteCarlo mc;
  mc.R_d.resize(2, 2);
  mc.R_d << 1.0, 0.4, 0.4, 0.7;
  mc.Q_d.resize(2, 2);
  mc.Q_d << 4.0e-3, -2.0e-3, -2.0e-3, 6.0e-3;
  auto model = ArrayNoiseModel::FromPerSample(1.0, mc.R_d, mc.Q_d);
  EXPECT_TRUE(model.ok());
  const Eigen::Index ne = static_cast<Eigen::Index>(kEntries.size());
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(ne);
  Eigen::MatrixXd sum2 = Eigen::MatrixXd::Zero(ne, ne);
  Eigen::MatrixXd y(2, kN);
  Eigen::VectorXd x(ne);
  for (int r = 0; r < kRuns; ++r) {
    SimulatorOptions opt;
    opt.seed = seed + static_cast<std::uint64_t>(r);
    opt.sampling = sampling;
    auto sim = ArraySimulator::Create(*model, opt);
    EXPECT_TRUE(sim.ok());
    sim->Generate(y);
    auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, est, kScales);
    EXPECT_TRUE(set.ok());
    for (Eigen::Index p = 0; p < ne; ++p) {
      const Entry& e = kEntries[static_cast<size_t>(p)];
      x(p) = set->ac[static_cast<size_t>(e.scale)](e.i, e.j);
    }
    sum += x;
    sum2 += x * x.transpose();
  }
  mc.mean = sum / kRuns;
  mc.cov = (sum2 - kRuns * mc.mean * mc.mean.transpose()) / (kRuns - 1);
  return mc;
}

void Check(AllanEstimator est, RandomWalkSampling sampling, std::uint64_t seed) {
  const MonteCarlo mc = Run(est, sampling, seed);
  const AllanKernelTable table = ComputeKernelTable(est, kN, kScales, sampling);
  const Eigen::Index ne = static_cast<Eigen::Index>(kEntries.size());
  Eigen::MatrixXd theory(ne, ne), no_cross(ne, ne);
  for (Eigen::Index p = 0; p < ne; ++p) {
    for (Eigen::Index q = 0; q < ne; ++q) {
      const Entry& a = kEntries[static_cast<size_t>(p)];
      const Entry& b = kEntries[static_cast<size_t>(q)];
      CovarianceKernel k = table.at(static_cast<size_t>(a.scale), static_cast<size_t>(b.scale));
      theory(p, q) = AllanEntryCovariance(k, mc.R_d, mc.Q_d, a.i, a.j, b.i, b.j);
      k.c_x = 0.0;
      no_cross(p, q) = AllanEntryCovariance(k, mc.R_d, mc.Q_d, a.i, a.j, b.i, b.j);
    }
  }
  // Means: R_d/m + Q_d m/3 (+ Q_d/(6m) for point sampling), within 4 standard errors.
  for (Eigen::Index p = 0; p < ne; ++p) {
    const Entry& e = kEntries[static_cast<size_t>(p)];
    const double want = AllanCovarianceMean(mc.R_d, mc.Q_d, kScales[static_cast<size_t>(e.scale)], sampling)(e.i, e.j);
    const double se = std::sqrt(theory(p, p) / kRuns);
    EXPECT_NEAR(mc.mean(p), want, 4.0 * se) << "mean, m = " << kScales[static_cast<size_t>(e.scale)] << " (" << e.i
                                            << "," << e.j << ")";
  }
  // Covariances: every pair of entries with |rho| >= 0.7 (variances included), within 5 %.
  int tested = 0, cross_matters = 0, cross_scale = 0, resolved = 0;
  double worst = 0.0;
  for (Eigen::Index p = 0; p < ne; ++p) {
    for (Eigen::Index q = p; q < ne; ++q) {
      const double rho = theory(p, q) / std::sqrt(theory(p, p) * theory(q, q));
      const double rel_se = std::sqrt((1.0 + rho * rho) / kRuns) / std::abs(rho);
      if (std::abs(rho) >= 0.2) {
        // Every pair of scales and entries with a covariance MC can resolve: within 4 standard errors.
        EXPECT_NEAR(mc.cov(p, q), theory(p, q), 4.0 * rel_se * std::abs(theory(p, q))) << "rho " << rho;
        ++resolved;
      }
      if (std::abs(rho) < 0.7) continue;
      ASSERT_LT(4.0 * rel_se, 0.05);  // the design keeps the 5 % target above 4 standard errors
      const double rel = mc.cov(p, q) / theory(p, q) - 1.0;
      const Entry& a = kEntries[static_cast<size_t>(p)];
      const Entry& b = kEntries[static_cast<size_t>(q)];
      EXPECT_LT(std::abs(rel), 0.05) << "Cov(AC_" << a.i << a.j << "(m=" << kScales[static_cast<size_t>(a.scale)]
                                     << "), AC_" << b.i << b.j << "(m=" << kScales[static_cast<size_t>(b.scale)]
                                     << ")): MC " << mc.cov(p, q) << " theory " << theory(p, q) << ", "
                                     << std::abs(rel) / rel_se << " standard errors";
      worst = std::max(worst, std::abs(rel));
      ++tested;
      if (a.scale != b.scale) ++cross_scale;
      if (std::abs(mc.cov(p, q) / no_cross(p, q) - 1.0) > 0.10) ++cross_matters;
    }
  }
  std::cout << AllanEstimatorName(est) << (sampling == RandomWalkSampling::kPoint ? " point" : " interval-average")
            << ": " << tested << " covariance pairs (" << cross_scale << " across scales) within " << 100.0 * worst << " % of MC; without the cross term "
            << cross_matters << " of them would be off by > 10 %; " << resolved
            << " pairs with |rho| >= 0.2 within 4 standard errors\n";
  EXPECT_GE(tested, 12);
  EXPECT_GE(cross_scale, 1);
  EXPECT_GE(resolved, 30);
  // The cross term is needed: dropping it misses the Monte-Carlo value by > 10 % on many pairs.
  EXPECT_GE(cross_matters, tested / 3);
}

TEST(AllanTheory, NonOverlappingMeansAndCovariancesMatchMonteCarlo) {
  Check(AllanEstimator::kNonOverlapping, RandomWalkSampling::kIntervalAverage, 1000);
}

TEST(AllanTheory, OverlappingMeansAndCovariancesMatchMonteCarlo) {
  Check(AllanEstimator::kOverlapping, RandomWalkSampling::kIntervalAverage, 100000);
}

TEST(AllanTheory, NonOverlappingPointSampledRandomWalk) {
  Check(AllanEstimator::kNonOverlapping, RandomWalkSampling::kPoint, 200000);
}

}  // namespace
}  // namespace vgyro
