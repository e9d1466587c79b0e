// vgyro/models/random_walk_sampling.h: how the random walk of the array model reaches the samples.
// Shared by the simulator (models/) and the exact Allan estimator covariances (allan/), which must
// not need the simulator to say which convention they assume.
//   kIntervalAverage  each sample carries the mean of the continuous random walk over its interval,
//                     so E[AC(tau)] = R/tau + Q tau/3 exactly (the simulator's default).
//   kPoint            b_k sampled at the epoch: the plain discrete model of MATH.md §1
//                     (adds Q T^2/(6 tau) to the Allan variance).
#ifndef VGYRO_MODELS_RANDOM_WALK_SAMPLING_H_
#define VGYRO_MODELS_RANDOM_WALK_SAMPLING_H_

namespace vgyro {

enum class RandomWalkSampling { kIntervalAverage, kPoint };

}  // namespace vgyro

#endif  // VGYRO_MODELS_RANDOM_WALK_SAMPLING_H_
