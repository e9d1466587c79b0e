// The lock around FFTW's planner, shared by the calib layer's FFTs (not installed).
#ifndef VGYRO_CALIB_SRC_FFTW_PLANNER_H_
#define VGYRO_CALIB_SRC_FFTW_PLANNER_H_

#include <mutex>

namespace vgyro::calib_internal {

// FFTW's planner is not thread-safe (it keeps process-wide wisdom): plans are made and destroyed under this
// lock. Executing a plan (fftw_execute, fftw_execute_dft_r2c on other arrays of the same alignment) is
// thread-safe and needs no lock.
std::mutex& FftwPlannerMutex();

}  // namespace vgyro::calib_internal

#endif  // VGYRO_CALIB_SRC_FFTW_PLANNER_H_
