// vgyro/allan/white_random_walk_fit.h: the per-signal white + random-walk GLS fit of the Allan layer
// (used by `vgyro compare` / `validate` and by the fuser tests' output_fit.h).
#include <cmath>
#include <cstdint>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/white_random_walk_fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// Two independent gyros at T = 0.5 s: per-sample R_d = (1, 0.5), Q_d = (1e-4, 1e-3).
constexpr double kT = 0.5;
const double kRd[2] = {1.0, 0.5};
const double kQd[2] = {1e-4, 1e-3};

Eigen::MatrixXd Simulate(std::int64_t n, std::uint64_t seed) {
  const Eigen::MatrixXd R = Eigen::Vector2d(kRd[0], kRd[1]).asDiagonal();
  const Eigen::MatrixXd Q = Eigen::Vector2d(kQd[0], kQd[1]).asDiagonal();
  auto model = ArrayNoiseModel::FromPerSample(kT, R, Q);
  EXPECT_TRUE(model.ok());
  SimulatorOptions opt;
  opt.seed = seed;
  auto sim = ArraySimulator::Create(*model, opt);
  EXPECT_TRUE(sim.ok());
  Eigen::MatrixXd y(2, n);
  sim->Generate(y);
  return y;
}

struct Fixture {
  AllanCovarianceSet set;
  AllanKernelTable table;
};

Fixture Make(std::int64_t n, std::uint64_t seed) {
  Fixture f;
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  EXPECT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(Simulate(n, seed), kT, InputKind::kRate, AllanEstimator::kOverlapping, *m, false);
  EXPECT_TRUE(set.ok()) << set.status().ToString();
  f.set = *set;
  f.table = ComputeKernelTable(AllanEstimator::kOverlapping, n, f.set.m);
  return f;
}

// Each gyro's R and Q within 4 GLS standard errors of the truth (PSD R = R_d T, Q = Q_d / T). The GLS SE
// is exact for white noise plus a random walk (the covariance is the estimator's exact one), so a
// Gaussian estimate is outside 4 SE with probability 6e-5 per check; one fixed seed.
TEST(WhiteRandomWalkFit, RecoversTheSimulatedNoiseWithinItsStandardErrors) {
  const Fixture f = Make(std::int64_t{1} << 17, 11);
  for (int g = 0; g < 2; ++g) {
    WhiteRandomWalkFitOptions o;
    o.gyro = g;
    auto fit = FitWhiteAndRandomWalk(f.set, f.table, o);
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    const double r = kRd[g] * kT, q = kQd[g] / kT;
    EXPECT_GT(fit->r_stderr_rad2_per_s, 0.0);
    EXPECT_GT(fit->q_stderr_rad2_per_s3, 0.0);
    EXPECT_NEAR(fit->r_rad2_per_s, r, 4 * fit->r_stderr_rad2_per_s) << g;
    EXPECT_NEAR(fit->q_rad2_per_s3, q, 4 * fit->q_stderr_rad2_per_s3) << g;
    EXPECT_TRUE(fit->r_identified);
    EXPECT_TRUE(fit->q_identified);
    EXPECT_LT(fit->iterations, o.max_iterations);  // converged
  }
}

// gyro and first_scale select the same numbers as a 1-gyro set of those scales with its own kernel table:
// the kernels depend only on (N, m1, m2), so the fits are equal to rounding.
TEST(WhiteRandomWalkFit, GyroAndFirstScaleSelectASubset) {
  const Fixture f = Make(std::int64_t{1} << 15, 12);
  const size_t k0 = 3;
  AllanCovarianceSet sub = f.set;
  sub.gyro_names = {"g1"};
  sub.m.assign(f.set.m.begin() + k0, f.set.m.end());
  sub.ac.clear();
  for (size_t k = k0; k < f.set.num_scales(); ++k) sub.ac.push_back(f.set.ac[k].block(1, 1, 1, 1));
  sub.count.assign(f.set.count.begin() + k0, f.set.count.end());
  const AllanKernelTable sub_table = ComputeKernelTable(AllanEstimator::kOverlapping, sub.num_samples, sub.m);
  auto a = FitWhiteAndRandomWalk(sub, sub_table);
  WhiteRandomWalkFitOptions o;
  o.gyro = 1;
  o.first_scale = k0;
  auto b = FitWhiteAndRandomWalk(f.set, f.table, o);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_DOUBLE_EQ(a->r_rad2_per_s, b->r_rad2_per_s);
  EXPECT_DOUBLE_EQ(a->q_rad2_per_s3, b->q_rad2_per_s3);
  EXPECT_DOUBLE_EQ(a->r_stderr_rad2_per_s, b->r_stderr_rad2_per_s);
  EXPECT_DOUBLE_EQ(a->q_stderr_rad2_per_s3, b->q_stderr_rad2_per_s3);
}

// Only the long scales, where the white noise is far below the random walk: the R estimate is not
// resolved (it may come out <= 0). The fit must stay finite (it used to divide by R = 1e-300: inf and
// NaN standard errors) and Q stay within 4 SE of the truth; R is reported >= 0.
TEST(WhiteRandomWalkFit, LongScalesOnlyGiveFiniteStandardErrors) {
  const Fixture f = Make(std::int64_t{1} << 17, 13);
  WhiteRandomWalkFitOptions o;
  o.gyro = 1;
  // Scales where the white part R_d/m is below 1 % of the random-walk part Q_d m/3: m > sqrt(300 R_d/Q_d).
  while (o.first_scale < f.set.num_scales() &&
         static_cast<double>(f.set.m[o.first_scale]) < std::sqrt(300.0 * kRd[1] / kQd[1])) {
    ++o.first_scale;
  }
  ASSERT_GE(f.set.num_scales() - o.first_scale, 3u);
  auto fit = FitWhiteAndRandomWalk(f.set, f.table, o);
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_TRUE(std::isfinite(fit->r_stderr_rad2_per_s));
  EXPECT_TRUE(std::isfinite(fit->q_stderr_rad2_per_s3));
  EXPECT_GE(fit->r_rad2_per_s, 0.0);
  EXPECT_FALSE(fit->r_identified);
  EXPECT_NEAR(fit->q_rad2_per_s3, kQd[1] / kT, 4 * fit->q_stderr_rad2_per_s3);
}

// White noise only on a short record: no random walk is identified and the bound is positive and finite.
TEST(WhiteRandomWalkFit, WhiteNoiseOnlyGivesAnUpperBound) {
  const std::int64_t n = 4096;
  auto model = ArrayNoiseModel::FromPerSample(1.0, Eigen::MatrixXd::Identity(1, 1), Eigen::MatrixXd::Zero(1, 1));
  ASSERT_TRUE(model.ok());
  SimulatorOptions opt;
  opt.seed = 14;
  auto sim = ArraySimulator::Create(*model, opt);
  ASSERT_TRUE(sim.ok());
  Eigen::MatrixXd y(1, n);
  sim->Generate(y);
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, *m, false);
  ASSERT_TRUE(set.ok());
  auto fit = FitWhiteAndRandomWalk(*set, ComputeKernelTable(AllanEstimator::kOverlapping, n, set->m));
  ASSERT_TRUE(fit.ok()) << fit.status().ToString();
  EXPECT_FALSE(fit->q_identified);
  EXPECT_GT(fit->q_upper_bound_rad2_per_s3, 0.0);
  EXPECT_TRUE(std::isfinite(fit->q_upper_bound_rad2_per_s3));
  EXPECT_NEAR(fit->r_rad2_per_s, 1.0, 4 * fit->r_stderr_rad2_per_s);
}

TEST(WhiteRandomWalkFit, RefusesBadArguments) {
  const Fixture f = Make(1024, 15);
  WhiteRandomWalkFitOptions o;
  o.gyro = 2;
  EXPECT_EQ(FitWhiteAndRandomWalk(f.set, f.table, o).status().code(), StatusCode::kInvalidArgument);
  o.gyro = -1;
  EXPECT_EQ(FitWhiteAndRandomWalk(f.set, f.table, o).status().code(), StatusCode::kInvalidArgument);
  o.gyro = 0;
  o.first_scale = f.set.num_scales() - 1;  // one scale left
  EXPECT_EQ(FitWhiteAndRandomWalk(f.set, f.table, o).status().code(), StatusCode::kInvalidArgument);
  o.first_scale = f.set.num_scales() + 5;
  EXPECT_EQ(FitWhiteAndRandomWalk(f.set, f.table, o).status().code(), StatusCode::kInvalidArgument);
  o.first_scale = 0;
  const AllanKernelTable other = ComputeKernelTable(AllanEstimator::kOverlapping, 2048, f.set.m);
  EXPECT_EQ(FitWhiteAndRandomWalk(f.set, other, o).status().code(), StatusCode::kInvalidArgument);
  o.max_iterations = 0;
  EXPECT_EQ(FitWhiteAndRandomWalk(f.set, f.table, o).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace vgyro
