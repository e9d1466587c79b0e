// Internal helpers shared by the paper and joint fits (not installed).
#ifndef VGYRO_CALIB_SRC_FIT_INTERNAL_H_
#define VGYRO_CALIB_SRC_FIT_INTERNAL_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan_types.h"
#include "vgyro/core/status.h"

namespace vgyro::calib_internal {

// K x K matrices of the three kernels over the scales m (symmetric).
struct KernelMatrices {
  Eigen::MatrixXd c_r, c_q, c_x;
};

// True when every m is a power of two.
bool IsOctaveGrid(const std::vector<std::int64_t>& m);

// paper_closed_form: MATH.md §3's closed forms (PaperOctaveKernel); else EstimatorKernel of `estimator`.
KernelMatrices MakeKernelMatrices(AllanEstimator estimator, std::int64_t num_samples,
                                  const std::vector<std::int64_t>& m, bool paper_closed_form);

// The same for a set: the pooled kernels of vgyro/allan/segmented_allan.h when the set pools segments
// (set.segment_lengths non-empty; the paper's closed forms do not apply to segments and are not used then).
KernelMatrices MakeKernelMatrices(const AllanCovarianceSet& set, bool paper_closed_form);

}  // namespace vgyro::calib_internal

#include "vgyro/calib/adequacy.h"

namespace vgyro::calib_internal {

// AssessAdequacy with the set's kernel matrices given (MakeKernelMatrices(set, false)), for callers that test
// several sets of the same estimator, N and scales (AssessAdequacyPerGyro).
StatusOr<AdequacyResult> AssessAdequacyWithKernels(const AllanCovarianceSet& set, const KernelMatrices& km,
                                                   const Eigen::MatrixXd& r_d, const Eigen::MatrixXd& mean_q_d,
                                                   const std::vector<ExtraNoiseTerms>& terms, int num_parameters,
                                                   const AdequacyOptions& options);

// AssessAdequacyPerGyro with the set's kernel matrices given (MakeKernelMatrices(set, false); null: computed
// here), so that a caller can compute them while it does other work (CalibrateRecordWhittle).
StatusOr<AdequacyResult> AssessAdequacyPerGyroWithKernels(const AllanCovarianceSet& set, const KernelMatrices* kernels,
                                                          const Eigen::MatrixXd& r_d, const Eigen::MatrixXd& q_d,
                                                          int params_per_gyro, const AdequacyOptions& options);

// Structural checks of a set: sizes, finite, at least min_scales scales, symmetric matrices.
Status CheckSet(const AllanCovarianceSet& set, size_t min_scales);

// Degenerate data: a constant gyro (zero Allan variance at every scale) or two perfectly
// correlated gyros (|correlation| > 1 - 1e-6 at every scale: a duplicated channel).
// kFailedPrecondition naming them.
Status CheckDegenerate(const AllanCovarianceSet& set);

// Generalized least squares x = (H' C^-1 H)^-1 H' C^-1 y with covariance (H' C^-1 H)^-1 (LLT of C,
// LDLT if C is only semidefinite). C is rescaled internally (GLS is invariant to its scale).
struct GlsResult {
  Eigen::VectorXd x;
  Eigen::MatrixXd cov;
};
StatusOr<GlsResult> Gls(const Eigen::MatrixXd& H, const Eigen::MatrixXd& C, const Eigen::VectorXd& y);

}  // namespace vgyro::calib_internal

#endif  // VGYRO_CALIB_SRC_FIT_INTERNAL_H_
