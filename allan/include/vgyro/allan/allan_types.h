// vgyro/allan/allan_types.h: the data types shared by the Allan statistics and the fits.
//
// An AllanCovarianceSet holds, for each cluster size m (tau = m T), the g x g Allan covariance
// matrix estimate AC(m) in (rad/s)^2 (MATH.md §2), signs kept, and the number of terms in it.
// Estimator covariances are described by three kernels per pair of scales (MATH.md §3), in
// per-sample units:
//   Cov(AC_ij(m1), AC_kl(m2)) = c_r/2 (R_ik R_jl + R_il R_jk) + c_q/2 (Q_ik Q_jl + Q_il Q_jk)
//                             + c_x/4 (R_ik Q_jl + Q_ik R_jl + R_il Q_jk + Q_il R_jk)
// with R = R_d, Q = Q_d the per-sample matrices. The same structure holds for both estimators.
#ifndef VGYRO_ALLAN_ALLAN_TYPES_H_
#define VGYRO_ALLAN_ALLAN_TYPES_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"

namespace vgyro {

enum class AllanEstimator { kNonOverlapping, kOverlapping };

StatusOr<AllanEstimator> ParseAllanEstimator(const std::string& text);  // "overlapping" | "nonoverlapping"
const char* AllanEstimatorName(AllanEstimator estimator);

struct AllanCovarianceSet {
  AllanEstimator estimator = AllanEstimator::kOverlapping;
  double sample_period_s = 0.0;
  std::int64_t num_samples = 0;            // N rate samples used
  std::vector<std::string> gyro_names;
  std::vector<std::int64_t> m;             // cluster sizes, increasing
  std::vector<Eigen::MatrixXd> ac;         // AC(m_k), g x g, (rad/s)^2
  std::vector<std::int64_t> count;         // terms: M - 1 (non-overlapping) or N - 2m + 1 (overlapping)
  bool diagonal_only = false;              // only the Allan variances (diagonals) were computed; off-diagonals 0
  // Pooled over disjoint segments (vgyro/allan/segmented_allan.h): rate samples per segment (sum =
  // num_samples). Empty: one contiguous record of num_samples. Estimator covariances then use the pooled kernels.
  std::vector<std::int64_t> segment_lengths;

  int num_gyros() const { return ac.empty() ? 0 : static_cast<int>(ac.front().rows()); }
  size_t num_scales() const { return m.size(); }
  double tau_s(size_t k) const { return static_cast<double>(m[k]) * sample_period_s; }
};

// The scales of `set` listed in `m` (cluster sizes of set.m; others are ignored), in set's order: each
// scale's estimate depends only on the record and its own m, so this is the set computed for those scales
// alone (bit for bit for the 1-gyro overlapping estimator, whose per-scale sums are independent).
AllanCovarianceSet SubsetOfScales(const AllanCovarianceSet& set, const std::vector<std::int64_t>& m);

struct CovarianceKernel {
  double c_r = 0.0;  // white-noise kernel
  double c_q = 0.0;  // random-walk kernel
  double c_x = 0.0;  // cross kernel
};

}  // namespace vgyro

#endif  // VGYRO_ALLAN_ALLAN_TYPES_H_
