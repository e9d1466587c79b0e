// vgyro/allan/segmented_allan.h: Allan statistics of a record made of disjoint segments (static poses of a
// calibration experiment, pieces between time gaps), pooled without any cluster straddling a boundary
// (docs/allan_covariance.md, "Segmented records").
//
// Per segment s (n_s rate samples) and cluster size m the estimator has c_s(m) terms
// (AllanTermCount(estimator, n_s, m); 0 when n_s < 2m) and the sum S_s(m) of the outer products of its
// second differences. The pooled estimate
//   AC(m) = sum_s S_s(m) / (2 sum_s c_s(m)) = sum_s w_s(m) AC_s(m),   w_s(m) = c_s(m) / C(m), C(m) = sum_s c_s(m)
// has the same mean R_d/m + Q_d m/3 as one contiguous record (every segment's estimate is unbiased). For
// white noise plus random walk the second differences of disjoint segments are independent (each depends
// only on the white noise and the random-walk increments inside its own window), so
//   Cov(AC(m1), AC(m2)) = sum_s w_s(m1) w_s(m2) Cov(AC_s(m1), AC_s(m2))
// and the pooled kernels are the count-weighted sums of the per-segment exact kernels
//   c_x(m1, m2) = sum_s w_s(m1) w_s(m2) c_x(estimator, n_s, m1, m2)   (x = r, q, x; terms with c_s = 0 dropped).
// Offsets between segments (turn-on bias, orientation) therefore do not enter, and neither do scales that no
// segment supports. An AllanCovarianceSet holding pooled statistics lists the segment lengths in
// `segment_lengths`; KernelTableForSet and the fits then use the pooled kernels.
//
// Example:
//   std::vector<vgyro::SampleSegment> segs = {{0, 1500}, {1800, 3200}};
//   VGYRO_ASSIGN_OR_RETURN(auto m, vgyro::MakeSegmentScales("octave", vgyro::SegmentLengths(segs), est));
//   VGYRO_ASSIGN_OR_RETURN(auto set, vgyro::ComputeSegmentedAllanCovariance(rate_record, segs, est, m));
#ifndef VGYRO_CALIB_SEGMENTED_ALLAN_H_
#define VGYRO_CALIB_SEGMENTED_ALLAN_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/allan_types.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"

namespace vgyro {

// Epochs [begin, end) of a record (0-based epoch indices).
struct SampleSegment {
  std::int64_t begin = 0;
  std::int64_t end = 0;
  std::int64_t length() const { return end - begin; }
};

std::vector<std::int64_t> SegmentLengths(const std::vector<SampleSegment>& segments);

// Terms of the pooled estimate at m: sum_s max(0, AllanTermCount(estimator, n_s, m)).
std::int64_t PooledTermCount(AllanEstimator estimator, const std::vector<std::int64_t>& lengths, std::int64_t m);

// Scales for a segmented record. Candidates from the spec as for one record of the longest segment
// (MakeScales with the overlapping estimator's limit m <= (n_max - 1)/2, so at least one segment holds two
// clusters); the non-overlapping estimator also needs >= 8 pooled clusters (sum_s floor(n_s/m) >= 8), the
// overlapping one >= 2 pooled terms. An explicit list is checked, not filtered (kOutOfRange names the scale).
StatusOr<std::vector<std::int64_t>> MakeSegmentScales(const std::string& spec, const std::vector<std::int64_t>& lengths,
                                                       AllanEstimator estimator);

// Pooled Allan covariances of a rate record (rad/s) over the segments (disjoint, increasing, inside the
// record; kInvalidArgument otherwise). Each scale m needs PooledTermCount >= 1 (kOutOfRange otherwise).
// The result has num_samples = sum n_s, count = pooled term counts, segment_lengths = n_s.
StatusOr<AllanCovarianceSet> ComputeSegmentedAllanCovariance(const GyroRecord& rate_record,
                                                             const std::vector<SampleSegment>& segments,
                                                             AllanEstimator estimator,
                                                             const std::vector<std::int64_t>& m,
                                                             bool full_matrix = true);
// The same for a caller that no longer needs the record: the overlapping estimator writes each segment's
// cumulative sum over the record's own storage (grown by one column when the first segment starts at epoch 0)
// instead of into a segment-sized array, so the peak memory is ~1x the record instead of up to ~2x (one segment
// spanning the record). Bit-identical results. rate_record->samples and ->time_s are released on return, whatever
// the estimator or outcome.
StatusOr<AllanCovarianceSet> ComputeSegmentedAllanCovarianceConsuming(GyroRecord* rate_record,
                                                                      const std::vector<SampleSegment>& segments,
                                                                      AllanEstimator estimator,
                                                                      const std::vector<std::int64_t>& m,
                                                                      bool full_matrix = true);

// Pooled kernel of Cov(AC(m1), AC(m2)) (header comment). lengths with one entry equal EstimatorKernel.
CovarianceKernel PooledEstimatorKernel(AllanEstimator estimator, const std::vector<std::int64_t>& lengths,
                                       std::int64_t m1, std::int64_t m2,
                                       RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);
AllanKernelTable ComputePooledKernelTable(AllanEstimator estimator, const std::vector<std::int64_t>& lengths,
                                          const std::vector<std::int64_t>& m,
                                          RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);
// ComputePooledKernelTable when set.segment_lengths is non-empty, else ComputeKernelTable(set's N).
AllanKernelTable KernelTableForSet(const AllanCovarianceSet& set,
                                   RandomWalkSampling sampling = RandomWalkSampling::kIntervalAverage);

// Streaming counterpart of the octave accumulator for segmented records: Push the samples of a segment,
// EndSegment at its end (a gap, a motion, a saturated sample), and so on; Finish pools the segments. Memory
// O(g^2 log n_max). Segments shorter than 2 samples are dropped (they hold no term).
class SegmentedOctaveAccumulator {
 public:
  SegmentedOctaveAccumulator(int num_gyros, double sample_period_s, InputKind kind = InputKind::kRate);
  Status Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk);
  Status EndSegment();
  // Rate samples in the finished segments.
  std::int64_t num_samples() const;
  const std::vector<std::int64_t>& segment_lengths() const { return lengths_; }
  // Ends the open segment (if any) first. m empty: MakeSegmentScales("octave", ..., kNonOverlapping);
  // otherwise powers of two, each with >= 1 pooled term.
  StatusOr<AllanCovarianceSet> Finish(const std::vector<std::int64_t>& m = {});

 private:
  int g_;
  double T_;
  InputKind kind_;
  std::unique_ptr<NonOverlappingOctaveAccumulator> current_;
  std::vector<std::int64_t> lengths_;
  // Pooled sums per octave j: sum over segments of 2 c_s AC_s (= sum of d d'), and the term counts.
  std::vector<Eigen::MatrixXd> sum_;
  std::vector<std::int64_t> terms_;
};

}  // namespace vgyro

#endif  // VGYRO_CALIB_SEGMENTED_ALLAN_H_
