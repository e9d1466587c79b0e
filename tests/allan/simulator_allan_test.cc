// The Allan covariance of simulated data follows R_d/m + Q_d m/3 (interval-averaged samples; + Q_d/(6m)
// for point samples): calib's non-overlapping estimator on the simulator's output, every octave scale and
// entry within 4.5 standard errors (derivation in tests/simulator_allan_check.h).
#include <gtest/gtest.h>

#include "simulator_allan_check.h"
#include "vgyro/allan/allan.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

void CheckAllan(const ArrayNoiseModel& model, RandomWalkSampling sampling, std::uint64_t seed, int log2n) {
  SimulatorOptions opt;
  opt.seed = seed;
  opt.sampling = sampling;
  auto sim = ArraySimulator::Create(model, opt);
  ASSERT_TRUE(sim.ok());
  const int g = model.num_gyros();
  Eigen::MatrixXd y(g, Eigen::Index{1} << log2n);
  sim->Generate(y);
  auto scales = MakeScales("octave", y.cols(), AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(scales.ok()) << scales.status().ToString();
  auto set = ComputeAllanCovariance(y, model.sample_period_s(), InputKind::kRate, AllanEstimator::kNonOverlapping,
                                    *scales);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  vgyro::testing::ExpectAllanFollowsModel(*set, model, sampling);
}

TEST(SimulatorAllan, ReferenceArrayFollowsRoverTauPlusQtauOver3) {
  // MATH.md §8, T = 1 s, N = 2^20: white noise dominates up to tau0 = sqrt(3 R/Q) ~ 6000 s, the random
  // walk beyond, so both terms are checked (scales 2 .. 2^17).
  CheckAllan(ReferenceSixGyroModel(), RandomWalkSampling::kIntervalAverage, 2024, 20);
}

TEST(SimulatorAllan, BalancedModelBothSamplingModes) {
  // R and Q of similar weight at mid scales (tau0 = sqrt(3 R/Q) ~ 1.7 s at T = 0.01 s, m ~ 170),
  // correlated in both, so every scale tests the sum and the cross terms.
  Eigen::MatrixXd r(3, 3), q(3, 3);
  r << 4, 1, -1, 1, 3, 0.5, -1, 0.5, 2;
  q << 2, -0.5, 0.8, -0.5, 1, 0.2, 0.8, 0.2, 3;
  auto model = ArrayNoiseModel::Create(0.01, r * 1e-6, q * 1e-6);
  ASSERT_TRUE(model.ok());
  CheckAllan(*model, RandomWalkSampling::kIntervalAverage, 11, 19);
  CheckAllan(*model, RandomWalkSampling::kPoint, 12, 19);
}

}  // namespace
}  // namespace vgyro
