// Pooled Allan statistics over disjoint segments (vgyro/allan/segmented_allan.h). Built on the public batch
// estimator, octave accumulator and kernel functions of vgyro/calib/allan.h, and (the consuming variant) on the
// in-buffer overlapping estimator of allan_internal.h.
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/core/gyro_names.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <map>
#include <string>

#include "allan_internal.h"

namespace vgyro {
namespace {

bool IsPowerOfTwo(std::int64_t v) { return v >= 1 && (v & (v - 1)) == 0; }

int Log2(std::int64_t v) {
  int j = 0;
  while ((std::int64_t{1} << (j + 1)) <= v) ++j;
  return j;
}

// Distinct positive lengths with their multiplicities.
std::map<std::int64_t, std::int64_t> LengthHistogram(const std::vector<std::int64_t>& lengths) {
  std::map<std::int64_t, std::int64_t> h;
  for (std::int64_t n : lengths) {
    if (n > 0) ++h[n];
  }
  return h;
}

std::int64_t Terms(AllanEstimator estimator, std::int64_t n, std::int64_t m) {
  if (n < 2 * m) return 0;
  return std::max<std::int64_t>(0, AllanTermCount(estimator, n, m));
}

bool IsExplicitList(const std::string& spec) {
  return !spec.empty() && std::isdigit(static_cast<unsigned char>(spec[0])) && spec.find('/') == std::string::npos;
}

}  // namespace

std::vector<std::int64_t> SegmentLengths(const std::vector<SampleSegment>& segments) {
  std::vector<std::int64_t> out;
  out.reserve(segments.size());
  for (const auto& s : segments) out.push_back(s.length());
  return out;
}

std::int64_t PooledTermCount(AllanEstimator estimator, const std::vector<std::int64_t>& lengths, std::int64_t m) {
  std::int64_t c = 0;
  for (std::int64_t n : lengths) c += Terms(estimator, n, m);
  return c;
}

StatusOr<std::vector<std::int64_t>> MakeSegmentScales(const std::string& spec, const std::vector<std::int64_t>& lengths,
                                                       AllanEstimator estimator) {
  std::int64_t n_max = 0, n_total = 0;
  for (std::int64_t n : lengths) {
    n_max = std::max(n_max, n);
    n_total += std::max<std::int64_t>(n, 0);
  }
  if (n_max < 3) {
    return OutOfRangeError("no segment holds two clusters of any scale: the longest segment has " +
                           std::to_string(n_max) + " samples, at least 3 are needed");
  }
  if (IsExplicitList(spec)) {
    VGYRO_ASSIGN_OR_RETURN(std::vector<std::int64_t> m, MakeScales(spec, 2 * n_max + 1, estimator));
    for (std::int64_t v : m) {
      if (PooledTermCount(estimator, lengths, v) < 1) {
        return OutOfRangeError("scale m = " + std::to_string(v) + " needs a segment of at least " +
                               std::to_string(2 * v) + " samples; the longest has " + std::to_string(n_max));
      }
    }
    return m;
  }
  VGYRO_ASSIGN_OR_RETURN(std::vector<std::int64_t> cand, MakeScales(spec, n_max, AllanEstimator::kOverlapping));
  std::vector<std::int64_t> m;
  for (std::int64_t v : cand) {
    if (estimator == AllanEstimator::kNonOverlapping) {
      std::int64_t clusters = 0;
      for (std::int64_t n : lengths) {
        if (n >= 2 * v) clusters += n / v;
      }
      if (clusters >= 8) m.push_back(v);
    } else if (PooledTermCount(estimator, lengths, v) >= 2) {
      m.push_back(v);
    }
  }
  if (m.empty()) {
    return OutOfRangeError("the segments (" + std::to_string(lengths.size()) + ", " + std::to_string(n_total) +
                           " samples, longest " + std::to_string(n_max) + ") support no scale of '" + spec + "'");
  }
  return m;
}

namespace {

// ComputeSegmentedAllanCovariance; with consume (== &rate_record.samples, which the caller no longer needs) the
// overlapping estimator writes each segment's cumulative sum over the record's storage (below).
StatusOr<AllanCovarianceSet> SegmentedImpl(const GyroRecord& rate_record, const std::vector<SampleSegment>& segments,
                                           AllanEstimator estimator, const std::vector<std::int64_t>& m_in,
                                           bool full_matrix, Eigen::MatrixXd* consume) {
  if (rate_record.kind != InputKind::kRate) {
    return InvalidArgumentError("segmented Allan statistics need rate samples (convert angle input first)");
  }
  const std::int64_t N = rate_record.num_epochs();
  const int g = rate_record.num_gyros();
  if (segments.empty()) return InvalidArgumentError("no segments given");
  for (size_t s = 0; s < segments.size(); ++s) {
    const auto& seg = segments[s];
    if (seg.begin < 0 || seg.end > N || seg.end <= seg.begin ||
        (s > 0 && seg.begin < segments[s - 1].end)) {
      return InvalidArgumentError("segment " + std::to_string(s + 1) + " [" + std::to_string(seg.begin) + ", " +
                                  std::to_string(seg.end) + ") is empty, outside the record's " + std::to_string(N) +
                                  " epochs or overlaps the previous one");
    }
  }
  std::vector<std::int64_t> m = m_in;
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  const std::vector<std::int64_t> lengths = SegmentLengths(segments);
  for (std::int64_t v : m) {
    if (v < 1 || PooledTermCount(estimator, lengths, v) < 1) {
      return OutOfRangeError("scale m = " + std::to_string(v) + " has no terms in any segment (a segment of " +
                             std::to_string(2 * std::max<std::int64_t>(v, 1)) + " samples is needed)");
    }
  }
  const size_t K = m.size();
  std::vector<Eigen::MatrixXd> sum(K, Eigen::MatrixXd::Zero(g, g));
  std::vector<std::int64_t> count(K, 0);
  // In place (overlapping estimator): segment s's g x (n_s + 1) cumulative sum needs the column before its
  // samples, which belongs to an earlier segment (already summed, in this forward order) or to no segment. When
  // the first segment starts at epoch 0, the storage grows by one column (a realloc: mremap for large blocks)
  // and every sample moves up by one (shift = 1). The segments are summed in the same order as without consume,
  // so the pooled sums are bit-identical.
  const bool in_place = consume != nullptr && estimator == AllanEstimator::kOverlapping;
  std::int64_t shift = 0;
  if (in_place && segments.front().begin == 0) {
    consume->conservativeResize(g, N + 1);
    std::memmove(consume->data() + g, consume->data(), static_cast<std::size_t>(g) * static_cast<std::size_t>(N) * 8);
    shift = 1;
  }
  for (const auto& seg : segments) {
    std::vector<std::int64_t> ms;
    std::vector<size_t> at;
    for (size_t k = 0; k < K; ++k) {
      if (Terms(estimator, seg.length(), m[k]) >= 1) {
        ms.push_back(m[k]);
        at.push_back(k);
      }
    }
    if (ms.empty()) continue;
    auto one_or = in_place ? allan_internal::OverlappingRateInBuffer(
                                 consume->data() + (seg.begin + shift - 1) * g, g, seg.length(),
                                 rate_record.sample_period_s, ms, full_matrix)
                           : ComputeAllanCovariance(rate_record.samples.middleCols(seg.begin, seg.length()),
                                                    rate_record.sample_period_s, InputKind::kRate, estimator, ms,
                                                    full_matrix);
    if (!one_or.ok()) {
      return one_or.status().WithPrefix("segment [" + std::to_string(seg.begin) + ", " + std::to_string(seg.end) +
                                        "): ");
    }
    const AllanCovarianceSet& one = *one_or;
    for (size_t q = 0; q < ms.size(); ++q) {
      sum[at[q]] += static_cast<double>(one.count[q]) * one.ac[q];
      count[at[q]] += one.count[q];
    }
  }
  AllanCovarianceSet set;
  set.estimator = estimator;
  set.sample_period_s = rate_record.sample_period_s;
  set.num_samples = 0;
  for (std::int64_t n : lengths) set.num_samples += n;
  set.gyro_names = rate_record.gyro_names;
  set.m = m;
  set.diagonal_only = !full_matrix;
  set.segment_lengths = lengths;
  for (size_t k = 0; k < K; ++k) {
    set.ac.push_back(sum[k] / static_cast<double>(count[k]));
    set.count.push_back(count[k]);
  }
  return set;
}

}  // namespace

StatusOr<AllanCovarianceSet> ComputeSegmentedAllanCovariance(const GyroRecord& rate_record,
                                                             const std::vector<SampleSegment>& segments,
                                                             AllanEstimator estimator,
                                                             const std::vector<std::int64_t>& m,
                                                             bool full_matrix) {
  return SegmentedImpl(rate_record, segments, estimator, m, full_matrix, nullptr);
}

StatusOr<AllanCovarianceSet> ComputeSegmentedAllanCovarianceConsuming(GyroRecord* rate_record,
                                                                      const std::vector<SampleSegment>& segments,
                                                                      AllanEstimator estimator,
                                                                      const std::vector<std::int64_t>& m,
                                                                      bool full_matrix) {
  if (rate_record == nullptr) return InvalidArgumentError("no record");
  StatusOr<AllanCovarianceSet> out =
      SegmentedImpl(*rate_record, segments, estimator, m, full_matrix, &rate_record->samples);
  rate_record->samples = Eigen::MatrixXd();  // released on every path
  rate_record->time_s = Eigen::VectorXd();
  return out;
}

CovarianceKernel PooledEstimatorKernel(AllanEstimator estimator, const std::vector<std::int64_t>& lengths,
                                       std::int64_t m1, std::int64_t m2, RandomWalkSampling sampling) {
  const std::int64_t c1 = PooledTermCount(estimator, lengths, m1);
  const std::int64_t c2 = PooledTermCount(estimator, lengths, m2);
  CovarianceKernel out;
  if (c1 < 1 || c2 < 1) return out;
  for (const auto& [n, mult] : LengthHistogram(lengths)) {
    const std::int64_t t1 = Terms(estimator, n, m1), t2 = Terms(estimator, n, m2);
    if (t1 < 1 || t2 < 1) continue;
    const CovarianceKernel k = EstimatorKernel(estimator, n, std::min(m1, m2), std::max(m1, m2), sampling);
    const double w = static_cast<double>(mult) * (static_cast<double>(t1) / static_cast<double>(c1)) *
                     (static_cast<double>(t2) / static_cast<double>(c2));
    out.c_r += w * k.c_r;
    out.c_q += w * k.c_q;
    out.c_x += w * k.c_x;
  }
  return out;
}

AllanKernelTable ComputePooledKernelTable(AllanEstimator estimator, const std::vector<std::int64_t>& lengths,
                                          const std::vector<std::int64_t>& m, RandomWalkSampling sampling) {
  AllanKernelTable table;
  table.estimator = estimator;
  table.num_samples = 0;
  for (std::int64_t n : lengths) table.num_samples += std::max<std::int64_t>(n, 0);
  table.m = m;
  const size_t s = m.size();
  table.kernels.assign(s * s, CovarianceKernel{});
  for (size_t a = 0; a < s; ++a) {
    for (size_t b = a; b < s; ++b) {
      table.kernels[a * s + b] = PooledEstimatorKernel(estimator, lengths, m[a], m[b], sampling);
      table.kernels[b * s + a] = table.kernels[a * s + b];
    }
  }
  return table;
}

AllanKernelTable KernelTableForSet(const AllanCovarianceSet& set, RandomWalkSampling sampling) {
  if (set.segment_lengths.empty()) return ComputeKernelTable(set.estimator, set.num_samples, set.m, sampling);
  return ComputePooledKernelTable(set.estimator, set.segment_lengths, set.m, sampling);
}

// ---------------------------------------------------------------------------------------------
// Streaming.

SegmentedOctaveAccumulator::SegmentedOctaveAccumulator(int num_gyros, double sample_period_s, InputKind kind)
    : g_(num_gyros), T_(sample_period_s), kind_(kind) {}

Status SegmentedOctaveAccumulator::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
  if (!current_) current_ = std::make_unique<NonOverlappingOctaveAccumulator>(g_, T_, kind_, true);
  return current_->Push(chunk);
}

std::int64_t SegmentedOctaveAccumulator::num_samples() const {
  std::int64_t n = 0;
  for (std::int64_t v : lengths_) n += v;
  return n;
}

Status SegmentedOctaveAccumulator::EndSegment() {
  if (!current_) return OkStatus();
  const std::int64_t n = current_->num_samples();
  if (n >= 2) {
    std::vector<std::int64_t> m;
    for (std::int64_t v = 1; 2 * v <= n; v *= 2) m.push_back(v);
    VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet one, current_->Finish(m));
    if (sum_.size() < m.size()) {
      sum_.resize(m.size(), Eigen::MatrixXd::Zero(g_, g_));
      terms_.resize(m.size(), 0);
    }
    for (size_t j = 0; j < m.size(); ++j) {
      sum_[j] += static_cast<double>(one.count[j]) * one.ac[j];
      terms_[j] += one.count[j];
    }
    lengths_.push_back(n);
  }
  current_.reset();
  return OkStatus();
}

StatusOr<AllanCovarianceSet> SegmentedOctaveAccumulator::Finish(const std::vector<std::int64_t>& m_in) {
  VGYRO_RETURN_IF_ERROR(EndSegment());
  std::vector<std::int64_t> m = m_in;
  if (m.empty()) {
    VGYRO_ASSIGN_OR_RETURN(m, MakeSegmentScales("octave", lengths_, AllanEstimator::kNonOverlapping));
  }
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kNonOverlapping;
  set.sample_period_s = T_;
  set.num_samples = num_samples();
  set.gyro_names = DefaultGyroNames(g_);
  set.m = m;
  set.segment_lengths = lengths_;
  for (std::int64_t v : m) {
    if (!IsPowerOfTwo(v)) {
      return InvalidArgumentError("the octave accumulator has only cluster sizes m = 2^j; m = " + std::to_string(v) +
                                  " is not one");
    }
    const size_t j = static_cast<size_t>(Log2(v));
    if (j >= terms_.size() || terms_[j] < 1) {
      return OutOfRangeError("scale m = " + std::to_string(v) + " has no terms in any segment");
    }
    set.ac.push_back(sum_[j] / static_cast<double>(terms_[j]));
    set.count.push_back(terms_[j]);
  }
  return set;
}

}  // namespace vgyro
