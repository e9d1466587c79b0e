// vgyro/allan/allan.h: Allan variance / Allan covariance estimators, their exact covariances, and
// confidence bounds (MATH.md §2-3, docs/allan_covariance.md).
//
// Estimators (per gyro pair i, j; cluster size m samples, tau = m T; rate samples y_0..y_{N-1}):
//   second difference   d_k(m) = ybar(k+m .. k+2m-1) - ybar(k .. k+m-1)   (cluster means, rad/s)
//   non-overlapping     AC_ij(m) = 1/(2(M-1)) sum_{c=0}^{M-2} d_{cm,i} d_{cm,j},  M = floor(N/m)  (all M clusters)
//   fully overlapping   AC_ij(m) = 1/(2(N-2m+1)) sum_{k=0}^{N-2m} d_{k,i} d_{k,j}
// Units: (rad/s)^2 for rate input in rad/s (whatever unit the samples are in, squared). Signs kept.
// Mean (interval-averaged samples): E[AC(m)] = R_d/m + Q_d m/3 (per-sample R_d = R/T, Q_d = Q T).
//
// Estimator covariance (Gaussian data, Isserlis):
//   Cov(AC_ij(m1), AC_kl(m2)) = c_r/2 (R_ik R_jl + R_il R_jk) + c_q/2 (Q_ik Q_jl + Q_il Q_jk)
//                             + c_x/4 (R_ik Q_jl + Q_ik R_jl + R_il Q_jk + Q_il R_jk)
// with per-sample R = R_d, Q = Q_d and kernels c_r, c_q, c_x that depend only on the estimator,
// N, m1 and m2. EstimatorKernel() computes them exactly (no simulation) in O(m1 + m2) operations
// (overlapping) or O((m1 + m2)/gcd(m1, m2)) (non-overlapping).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(auto m, vgyro::MakeScales("octave", N, vgyro::AllanEstimator::kNonOverlapping));
//   VGYRO_ASSIGN_OR_RETURN(auto set, vgyro::ComputeAllanCovariance(rec.samples, rec.sample_period_s,
//                                          vgyro::InputKind::kRate, vgyro::AllanEstimator::kNonOverlapping, m));
//   double adev0 = std::sqrt(set.ac[0](0, 0));            // rad/s at tau = set.tau_s(0)
//   auto table = vgyro::ComputeKernelTable(set.estimator, set.num_samples, set.m);
//   Eigen::MatrixXd W = vgyro::AllanEstimateCovariance(table, R_d, Q_d, vgyro::AllanEntries(g, m.size()));
#ifndef VGYRO_ALLAN_ALLAN_H_
#define VGYRO_ALLAN_ALLAN_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan_types.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"
#include "vgyro/models/random_walk_sampling.h"

namespace vgyro {

// ---------------------------------------------------------------------------------------------
// Scale grids.

// Number of terms in the estimate: M - 1 (non-overlapping, M = floor(N/m)) or N - 2m + 1 (overlapping).
// 0 or negative when the record is too short (N < 2m).
std::int64_t AllanTermCount(AllanEstimator estimator, std::int64_t num_samples, std::int64_t m);

// Cluster sizes from a spec, for N rate samples:
//   "octave"      m = 2^j, j = 1..J. Non-overlapping: J = floor(log2 N) - 3 (paper default, >= 8 clusters);
//                 overlapping: every 2^j <= (N-1)/2.
//   "decade"      m = 10^k (1, 10, 100, ...)
//   "all"         every m = 1, 2, 3, ...
//   "K/decade"    K log-spaced scales per decade, m = round(10^(i/K)), duplicates removed (e.g. "10/decade")
//   "m1,m2,..."   explicit list (sorted, duplicates removed); each needs N >= 2m.
// Grid specs stop at m <= N/8 (non-overlapping, >= 8 clusters) or m <= (N-1)/2 (overlapping).
// kOutOfRange when no scale fits (message says how many samples are needed and how many there are),
// kInvalidArgument for a malformed spec.
StatusOr<std::vector<std::int64_t>> MakeScales(const std::string& spec, std::int64_t num_samples,
                                                AllanEstimator estimator);

// ---------------------------------------------------------------------------------------------
// Batch estimators.

// samples: g x N_in, column-major (one epoch per column). Rate input (rad/s): N = N_in rate samples.
// Angle input (rad): the rate is diff/T, N = N_in - 1 (the overlapping estimator works on the angle directly).
// m: cluster sizes (increasing after sorting; each needs N >= 2m, else kOutOfRange naming the need).
// full_matrix = false computes only the diagonal (Allan variances); off-diagonal entries are then 0
// and set.diagonal_only is true.
// Non-finite samples: kInvalidArgument naming the epoch and gyro.
// Cost: non-overlapping O(N g^2) for all octave scales together (pyramid) plus O(N g^2 / m) per other scale;
// overlapping O(N g^2) per scale from cumulative sums (O(N g) per scale for the diagonal only).
StatusOr<AllanCovarianceSet> ComputeAllanCovariance(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                                    double sample_period_s, InputKind kind,
                                                    AllanEstimator estimator, const std::vector<std::int64_t>& m,
                                                    bool full_matrix = true);

// The same on a record (uses its sample period, kind and gyro names).
StatusOr<AllanCovarianceSet> ComputeAllanCovariance(const GyroRecord& record, AllanEstimator estimator,
                                                    const std::vector<std::int64_t>& m, bool full_matrix = true);

// The same for a caller that no longer needs the record: the overlapping estimator on rate input writes the
// g x (N+1) cumulative sum over the record's own storage (grown by one column) instead of allocating a second
// array, so the peak memory is ~1x the record instead of ~2x. Bit-identical results. record->samples and
// record->time_s are released on return, whatever the estimator, input kind or outcome.
StatusOr<AllanCovarianceSet> ComputeAllanCovarianceConsuming(GyroRecord* record, AllanEstimator estimator,
                                                             const std::vector<std::int64_t>& m,
                                                             bool full_matrix = true);

// ---------------------------------------------------------------------------------------------
// Streaming non-overlapping estimator at octave scales m = 2^j (j >= 0), memory O(g^2 log N)
// independent of N (an octave pyramid of cluster sums). Same numbers as the batch estimator to
// rounding. Push the record chunk by chunk (g x n, any n), then Finish.
//
//   NonOverlappingOctaveAccumulator acc(g, T);
//   while (reader has data) VGYRO_RETURN_IF_ERROR(acc.Push(chunk.leftCols(n)));
//   VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, acc.Finish());   // paper octaves
class NonOverlappingOctaveAccumulator {
 public:
  // include_m1 = false skips the m = 1 sums (the paper's octaves start at m = 2), halving the cost.
  NonOverlappingOctaveAccumulator(int num_gyros, double sample_period_s, InputKind kind = InputKind::kRate,
                                  bool include_m1 = true);

  // kInvalidArgument for a wrong row count or a non-finite sample (names the epoch and gyro);
  // after an error the accumulator keeps its previous state.
  Status Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk);

  std::int64_t num_samples() const;  // rate samples so far (N)

  // m empty: the paper's octaves (MakeScales("octave", N, kNonOverlapping)); otherwise each m must
  // be a power of two (including 1) with N >= 2m.
  StatusOr<AllanCovarianceSet> Finish(const std::vector<std::int64_t>& m = {}) const;

  // Copies are independent accumulators; a moved-from accumulator may only be destroyed or assigned to.
  ~NonOverlappingOctaveAccumulator();
  NonOverlappingOctaveAccumulator(const NonOverlappingOctaveAccumulator& other);
  NonOverlappingOctaveAccumulator& operator=(const NonOverlappingOctaveAccumulator& other);
  NonOverlappingOctaveAccumulator(NonOverlappingOctaveAccumulator&& other) noexcept;
  NonOverlappingOctaveAccumulator& operator=(NonOverlappingOctaveAccumulator&& other) noexcept;

 private:
  struct Impl;  // the octave pyramid's state (allan/src/octave_accumulator.cc)
  std::unique_ptr<Impl> impl_;
};

// ---------------------------------------------------------------------------------------------
// Exact estimator covariances.

// Kernels for Cov(AC(m1), AC(m2)) (structure in the header comment), per-sample units, N rate samples.
// sampling says how the random walk reaches the samples: kIntervalAverage (each sample is the mean of
// the continuous random walk over its interval; the convention of the mean R_d/m + Q_d m/3 and the
// simulator default) or kPoint (b_k sampled; the discrete model of MATH.md §1). Exact for any N, m1, m2
// (m1, m2 need N >= 2m). Symmetric in (m1, m2).
CovarianceKernel EstimatorKernel(AllanEstimator estimator, std::int64_t num_samples, std::int64_t m1,
                                 std::int64_t m2,
                                 RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);

// The closed forms of MATH.md §3 (paper Eqs. 13, 14 and the derived cross term) for non-overlapping
// octave pairs m2 = p m1 (p >= 1), with M1 = floor(N/m1), M2 = floor(N/m2). Equal to EstimatorKernel
// (non-overlapping, kIntervalAverage sampling) when N is a multiple of m2 (checked to 1e-9 in
// tests/allan/allan_kernels_test.cc: the paper's c_Q is the kernel of the interval-averaged random walk,
// the same convention as the mean R_d/m + Q_d m/3); the paper's weights use these.
CovarianceKernel PaperOctaveKernel(std::int64_t num_samples, std::int64_t m1, std::int64_t m2);

// Cov(AC_ij(m1), AC_kl(m2)) for per-sample model matrices R_d, Q_d (g x g): one entry of the covariance
// of the estimates (AllanEstimateCovariance below builds the whole matrix from these).
double AllanEntryCovariance(const CovarianceKernel& kernel, const Eigen::MatrixXd& R_d, const Eigen::MatrixXd& Q_d,
                            int i, int j, int k, int l);
// The former name of AllanEntryCovariance (issue 15 item 5).
[[deprecated("use AllanEntryCovariance")]] inline double AllanCovarianceCovariance(
    const CovarianceKernel& kernel, const Eigen::MatrixXd& R_d, const Eigen::MatrixXd& Q_d, int i, int j, int k,
    int l) {
  return AllanEntryCovariance(kernel, R_d, Q_d, i, j, k, l);
}

// Kernels for every pair of scales of a set.
struct AllanKernelTable {
  AllanEstimator estimator = AllanEstimator::kOverlapping;
  std::int64_t num_samples = 0;
  std::vector<std::int64_t> m;
  std::vector<CovarianceKernel> kernels;  // s x s, row-major, symmetric
  const CovarianceKernel& at(size_t a, size_t b) const { return kernels[a * m.size() + b]; }
};
AllanKernelTable ComputeKernelTable(AllanEstimator estimator, std::int64_t num_samples,
                                    const std::vector<std::int64_t>& m,
                                    RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);

// One selected estimate: entry (i, j), i <= j, of AC at scale index `scale`.
struct AllanEntry {
  int scale = 0;
  int i = 0;
  int j = 0;
};
// Scale-major, then (i, j) with i <= j in row order; off_diagonal = false keeps only i == j.
std::vector<AllanEntry> AllanEntries(int num_gyros, size_t num_scales, bool off_diagonal = true);

// Full covariance matrix (entries.size() square) of the selected estimates under the model
// (R_d, Q_d): element (p, q) = Cov(AC_{e_p}, AC_{e_q}). Used for whitening in the fits.
Eigen::MatrixXd AllanEstimateCovariance(const AllanKernelTable& table, const Eigen::MatrixXd& R_d,
                                        const Eigen::MatrixXd& Q_d, const std::vector<AllanEntry>& entries);

// Model mean E[AC(m)] = R_d/m + Q_d m/3 (+ Q_d/(6m) for point sampling), per-sample units.
Eigen::MatrixXd AllanCovarianceMean(const Eigen::MatrixXd& R_d, const Eigen::MatrixXd& Q_d, std::int64_t m,
                                    RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);

// ---------------------------------------------------------------------------------------------
// Confidence bounds.

// Simple per-gyro white + random-walk fit of an Allan variance curve: least squares of
// AV(m) ~ R_d/m + Q_d m/3 with nonnegative coefficients, each point weighted by 1/AV(m)^2
// (relative residuals). Used to evaluate estimator variances when no model is given.
struct SimpleAllanFit {
  Eigen::VectorXd R_d;  // per gyro, (unit)^2 per sample
  Eigen::VectorXd Q_d;
};
SimpleAllanFit FitSimpleAllanModel(const AllanCovarianceSet& set);

// Per scale (rows) and gyro (columns).
struct AllanDeviationBounds {
  Eigen::MatrixXd adev;      // sqrt(AV) of the estimate
  Eigen::MatrixXd adev_lo;   // 68.3 % chi-square bounds with edf degrees of freedom
  Eigen::MatrixXd adev_hi;
  Eigen::MatrixXd edf;       // 2 E[AV]^2 / Var(AV) under the model
  Eigen::MatrixXd av_sigma;  // model standard deviation of the AV estimate
};
// Bounds from the estimator variance under a model (R_d, Q_d: g x g, per-sample units in the
// set's unit). The interval for AV is [AV edf / chi2_{0.8415}(edf), AV edf / chi2_{0.1585}(edf)].
StatusOr<AllanDeviationBounds> AllanConfidenceBounds(const AllanCovarianceSet& set, const Eigen::MatrixXd& R_d,
                                                     const Eigen::MatrixXd& Q_d,
                                                     RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);
// The same with the model from FitSimpleAllanModel (diagonal R_d, Q_d).
StatusOr<AllanDeviationBounds> AllanConfidenceBounds(const AllanCovarianceSet& set);

// ChiSquareQuantile(p, nu) (non-integer nu allowed), used for these bounds, is in vgyro/core/chi_square.h.

}  // namespace vgyro

#endif  // VGYRO_ALLAN_ALLAN_H_
