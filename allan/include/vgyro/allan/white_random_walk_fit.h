// vgyro/allan/white_random_walk_fit.h: the white-noise + random-walk fit of one signal's Allan variance,
// with the exact covariance of the estimates (MATH.md §2-3).
//
//   AV(m_k) = R_d/m_k + Q_d m_k/3      (per-sample R_d = R/T [(rad/s)^2], Q_d = Q T [(rad/s)^2])
//
// fitted by generalized least squares, C = Cov(AV_k, AV_l) at the current (R_d, Q_d) from the kernel
// table (AllanEstimateCovariance, Isserlis), iteratively reweighted until the relative change of
// (R, Q) is below `tolerance`. Start (the paper's rule): R_d = AV_0 m_0, Q_d = 3 R_d / m*^2 at the scale m*
// of the smallest AV. Standard errors sqrt(diag((H'C^-1 H)^-1)): exact for white noise plus a random walk.
// When the Q estimate is not > 0 the AV never turns up: Q = 0, R is refitted alone, q_identified = false
// and q_upper_bound = min_k 3 (AV_k + 2 sd_k) / m_k under the white-noise fit. Also q_identified = false
// when Q < 2 standard errors (the bound is then at least Q + 2 se). The R estimate is not constrained: when
// it is <= 0 (white noise below the resolution of long scales) the covariance is evaluated at R_d floored at
// 1e-6 of the start, R is reported as 0 and r_identified = false.
// This is the per-signal fit of the fused outputs (vgyro compare / validate) and of the tests; the joint
// fit of a whole array (all pairs, Ceres) is in vgyro/calib/fit.h.
//
// Example:
//   auto table = vgyro::ComputeKernelTable(set.estimator, set.num_samples, set.m);  // shared by many signals
//   VGYRO_ASSIGN_OR_RETURN(vgyro::WhiteRandomWalkFit f, vgyro::FitWhiteAndRandomWalk(set, table));
//   double arw_deg_per_sqrt_h = vgyro::PsdToArwDegPerSqrtH(f.r_rad2_per_s);
#ifndef VGYRO_ALLAN_WHITE_RANDOM_WALK_FIT_H_
#define VGYRO_ALLAN_WHITE_RANDOM_WALK_FIT_H_

#include <cstddef>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/allan_types.h"
#include "vgyro/core/status.h"

namespace vgyro {

struct WhiteRandomWalkFitOptions {
  int gyro = 0;               // the signal: this gyro's Allan variance (the diagonal of the set)
  std::size_t first_scale = 0;  // fit the scales first_scale .. num_scales - 1 only (at least 2)
  int max_iterations = 20;    // reweightings
  double tolerance = 1e-7;    // |dR|/R + |dQ|/Q between two reweightings
};

// The fitted PSDs (continuous time, SI) with their GLS standard errors.
struct WhiteRandomWalkFit {
  double r_rad2_per_s = 0.0;
  double q_rad2_per_s3 = 0.0;
  double r_stderr_rad2_per_s = 0.0;
  double q_stderr_rad2_per_s3 = 0.0;
  // false: the R estimate is <= 0 or below 2 standard errors (only the long scales fitted); R is then
  // reported as max(estimate, 0) and Q is the GLS estimate with R free.
  bool r_identified = true;
  bool q_identified = true;                // false: Q <= 0 or Q < 2 standard errors (record too short for RRW)
  double q_upper_bound_rad2_per_s3 = 0.0;  // when !q_identified
  int iterations = 0;                      // reweightings done
};

// `table`: the kernel table of the set (its estimator, N and scales; KernelTableForSet for a pooled set),
// shared so that many signals of the same length cost one kernel computation.
// kInvalidArgument when the gyro or first_scale is out of range, fewer than 2 scales are left, or the table
// is not the set's; kFailedPrecondition when the estimate covariance is singular.
StatusOr<WhiteRandomWalkFit> FitWhiteAndRandomWalk(const AllanCovarianceSet& set, const AllanKernelTable& table,
                                                   const WhiteRandomWalkFitOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_ALLAN_WHITE_RANDOM_WALK_FIT_H_
