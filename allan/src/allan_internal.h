// allan/src/allan_internal.h (internal, not installed): input checks shared by the batch estimators
// (allan_estimators.cc) and the octave accumulator (octave_accumulator.cc); defined in allan_scales.cc.
#ifndef VGYRO_ALLAN_SRC_ALLAN_INTERNAL_H_
#define VGYRO_ALLAN_SRC_ALLAN_INTERNAL_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan_types.h"
#include "vgyro/core/status.h"

namespace vgyro {
namespace allan_internal {

// Decimal text of v (for messages).
std::string Num(std::int64_t v);

// OK when every sample of x is finite; else kInvalidArgument naming the first bad epoch (epoch_offset + its
// column) and gyro (by name when names has it, else by row index).
Status CheckFinite(const Eigen::Ref<const Eigen::MatrixXd>& x, std::int64_t epoch_offset,
                   const std::vector<std::string>* names);

// Each m >= 1 with N >= 2m (kInvalidArgument / kOutOfRange naming the need), m non-empty.
Status CheckScales(const std::vector<std::int64_t>& m, std::int64_t n);

// ComputeAllanCovariance(Map(buffer + g, g, n), sample_period_s, kRate, kOverlapping, m, full_matrix) with the
// g x (n + 1) centred cumulative sum written over `buffer` (its first column free, the samples after it) instead
// of into a new array: the same numbers, the samples destroyed. Defined in allan_estimators.cc.
StatusOr<AllanCovarianceSet> OverlappingRateInBuffer(double* buffer, int g, std::int64_t n, double sample_period_s,
                                                     const std::vector<std::int64_t>& m, bool full_matrix);

bool IsPowerOfTwo(std::int64_t m);
// floor(log2 m) for m >= 1.
int Log2(std::int64_t m);

}  // namespace allan_internal
}  // namespace vgyro

#endif  // VGYRO_ALLAN_SRC_ALLAN_INTERNAL_H_
