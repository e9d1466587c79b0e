// The overlapping octave Allan covariances of one simulated record of the two-factor array (factor_array.h):
// shared by the factor-structure tests of the joint fit.
#ifndef VGYRO_TESTS_CALIB_FACTOR_ALLAN_SET_H_
#define VGYRO_TESTS_CALIB_FACTOR_ALLAN_SET_H_

#include <cstdint>

#include <gtest/gtest.h>

#include "factor_array.h"
#include "vgyro/calib/allan.h"
#include "vgyro/models/simulator.h"

namespace vgyro::testing {

inline AllanCovarianceSet FactorAllanSet(int g, std::int64_t n, std::uint64_t seed) {
  const ArrayNoiseModel truth = TwoFactorArray(g).Model();
  SimulatorOptions so;
  so.seed = seed;
  auto sim = ArraySimulator::Create(truth, so);
  EXPECT_TRUE(sim.ok()) << sim.status().message();
  GyroRecord rec;
  rec.samples.resize(g, n);
  rec.sample_period_s = truth.sample_period_s();
  rec.gyro_names = truth.gyro_names();
  sim->Generate(rec.samples);
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  EXPECT_TRUE(m.ok());
  auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, *m);
  EXPECT_TRUE(set.ok()) << set.status().message();
  return *set;
}

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_CALIB_FACTOR_ALLAN_SET_H_
