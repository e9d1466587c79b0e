// tests/simulate_record.h: a record simulated from a model (and optional extra terms), for the tests.
#ifndef VGYRO_TESTS_SIMULATE_RECORD_H_
#define VGYRO_TESTS_SIMULATE_RECORD_H_

#include <cstdint>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/core/gyro_record.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro::testing {

inline GyroRecord SimulateRecord(const ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed,
                                 std::vector<ExtraNoiseTerms> terms = {}) {
  SimulatorOptions so;
  so.seed = seed;
  so.extra_terms = std::move(terms);
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok()) << sim.status().message();
  GyroRecord rec;
  rec.samples.resize(model.num_gyros(), n);
  rec.sample_period_s = model.sample_period_s();
  rec.gyro_names = model.gyro_names();
  if (sim.ok()) sim->Generate(rec.samples);
  return rec;
}

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_SIMULATE_RECORD_H_
