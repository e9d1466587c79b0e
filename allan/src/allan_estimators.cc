// The batch Allan variance / covariance estimators (allan.h, MATH.md §2): non-overlapping at any scale
// (octave scales through the octave accumulator, octave_accumulator.cc) and fully overlapping from
// cumulative sums. The hot loops are in allan_simd_*.cc; scale grids and input checks in allan_scales.cc.
#include <algorithm>
#include <cstring>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "allan_internal.h"
#include "allan_simd.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/core/huge_pages.h"

namespace vgyro {
namespace {

using allan_internal::CheckFinite;
using allan_internal::CheckScales;
using allan_internal::IsPowerOfTwo;
using allan_simd::PadRows;

// Columns per block: bounds scratch memory and keeps a block of every stream in cache.
constexpr Eigen::Index kBlock = 4096;
// Fully overlapping, one gyro: epochs per block. Large blocks let the windows of neighbouring scales
// (s[k0 + m ..], s[k0 + 2m ..]) overlap in cache, so log-spaced grids do not stream the record
// three times per scale from memory.
constexpr Eigen::Index kOverlapBlock1 = 65536;
// Several gyros, fully overlapping: epochs per block, all scales in each block (the windows
// s[k0 + m ..], s[k0 + 2m ..] of neighbouring scales coincide, e.g. 2 m_j = m_{j+1} on octaves).
constexpr Eigen::Index kOverlapBlockG = 512;

// Accumulator of sum d d' over blocks: PadRows(g) x PadRows(g) (lower g x g triangle valid) for the
// full matrix, g x 1 (the diagonal) otherwise.
Eigen::MatrixXd MakeAcc(int g, bool full) {
  return full ? Eigen::MatrixXd::Zero(PadRows(g), PadRows(g)) : Eigen::MatrixXd::Zero(g, 1);
}

// Folds the g x b block d (contiguous, readable PadRows(g) - g doubles past its end) into acc.
void Accumulate(Eigen::MatrixXd* acc, const double* d, int g, std::int64_t b, bool full) {
  if (full) {
    allan_simd::SyrkLower(d, g, g, b, acc->data(), acc->rows());
  } else {
    allan_simd::SumSquaresRows(d, g, g, b, acc->data());
  }
}

// The g x g symmetric matrix of an accumulator (diagonal matrix when !full).
Eigen::MatrixXd Symmetric(const Eigen::MatrixXd& acc, int g, bool full) {
  if (!full) return Eigen::MatrixXd(acc.col(0).head(g).asDiagonal());
  return Eigen::MatrixXd(acc.topLeftCorner(g, g).selfadjointView<Eigen::Lower>());
}

// Non-overlapping estimate at one (not necessarily octave) scale, rate input: cluster sums computed
// directly, differences in blocks. Returns the accumulator of sum D D' in cluster-sum units.
Eigen::MatrixXd NonOverlappingDirectRate(const Eigen::Ref<const Eigen::MatrixXd>& y, std::int64_t m, bool full) {
  const int g = static_cast<int>(y.rows());
  const std::int64_t clusters = y.cols() / m;
  Eigen::MatrixXd acc = MakeAcc(g, full);
  Eigen::MatrixXd sums(g, kBlock + 1);
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(g, kBlock + 3);  // + slack for the kernel
  Eigen::VectorXd prev = y.leftCols(m).rowwise().sum();
  std::int64_t c = 1;
  while (c < clusters) {
    const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(kBlock, clusters - c));
    sums.col(0) = prev;
    for (Eigen::Index q = 0; q < b; ++q) sums.col(q + 1) = y.middleCols((c + q) * m, m).rowwise().sum();
    d.leftCols(b) = sums.middleCols(1, b) - sums.leftCols(b);
    Accumulate(&acc, d.data(), g, b, full);
    prev = sums.col(b);
    c += b;
  }
  return acc;
}

// Non-overlapping estimate from the angle: cluster sum of rates times T = theta((c+1)m) - theta(cm).
// Returns the accumulator of sum D D' in angle units (divide by (m T)^2).
Eigen::MatrixXd NonOverlappingDirectAngle(const Eigen::Ref<const Eigen::MatrixXd>& theta, std::int64_t m, bool full) {
  const int g = static_cast<int>(theta.rows());
  const std::int64_t n_rate = theta.cols() - 1;
  const std::int64_t clusters = n_rate / m;
  Eigen::MatrixXd acc = MakeAcc(g, full);
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(g, kBlock + 3);
  std::int64_t c = 0;  // difference index: D_c uses theta at c m, (c+1) m, (c+2) m
  while (c < clusters - 1) {
    const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(kBlock, clusters - 1 - c));
    for (Eigen::Index q = 0; q < b; ++q) {
      const std::int64_t k = (c + q) * m;
      d.col(q) = theta.col(k + 2 * m) - 2.0 * theta.col(k + m) + theta.col(k);
    }
    Accumulate(&acc, d.data(), g, b, full);
    c += b;
  }
  return acc;
}

constexpr std::int64_t kPageDoubles = 4096 / sizeof(double);

// A slot in buf (which has kPageDoubles of room) whose address modulo 4 KiB lies just below all three
// streams x0, x1, x2 when they fit in half a page's arc, so that stores to the slot never alias the
// loads that follow them (the store buffer spans well under 2 KiB).
double* AliasFreeSlot(double* buf, const double* x0, const double* x1, const double* x2) {
  auto phase = [](const void* p) { return static_cast<std::int64_t>(reinterpret_cast<std::uintptr_t>(p) & 4095); };
  std::int64_t ph[3] = {phase(x0), phase(x1), phase(x2)};
  std::sort(ph, ph + 3);
  // Largest gap between cyclically consecutive phases: the slot goes just after it (below the others).
  std::int64_t start = ph[0], gap = ph[0] + 4096 - ph[2];
  for (int i = 1; i < 3; ++i) {
    if (ph[i] - ph[i - 1] > gap) {
      gap = ph[i] - ph[i - 1];
      start = ph[i];
    }
  }
  const std::int64_t want = (start - 256) & 4095;  // 256 bytes below the lowest stream
  const std::int64_t shift = ((want - phase(buf)) & 4095) & ~std::int64_t{7};
  return buf + shift / static_cast<std::int64_t>(sizeof(double));
}

// Fully overlapping: s is a g x (N+1) "cumulative sum" (angle, any scale), d_k = s_{k+2m} - 2 s_{k+m} + s_k.
// Returns one accumulator (MakeAcc) per scale. All scales are processed block by block so that a block of
// each stream is reused from cache by every scale that reads it.
std::vector<Eigen::MatrixXd> OverlappingFromCumsum(const Eigen::Ref<const Eigen::MatrixXd>& s,
                                                   const std::vector<std::int64_t>& m, bool full) {
  const int g = static_cast<int>(s.rows());
  const std::int64_t n = s.cols() - 1;
  std::vector<Eigen::MatrixXd> acc(m.size(), MakeAcc(g, full));
  std::int64_t kmax = 0;
  for (std::int64_t mm : m) kmax = std::max(kmax, n - 2 * mm + 1);
  if (g == 1 && s.outerStride() != 1) {
    const Eigen::MatrixXd contiguous = s;  // a row of a larger matrix: make the sequence contiguous
    return OverlappingFromCumsum(contiguous, m, full);
  }
  if (g == 1) {
    // Row vector: contiguous (s.data() is the angle sequence).
    std::vector<double> part(m.size(), 0.0);
    for (std::int64_t k0 = 0; k0 < kmax; k0 += kOverlapBlock1) {
      for (size_t si = 0; si < m.size(); ++si) {
        const std::int64_t terms = n - 2 * m[si] + 1;
        if (k0 >= terms) continue;
        const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(kOverlapBlock1, terms - k0));
        const std::int64_t mm = m[si];
        part[si] += allan_simd::SecondDiffSumSq(s.data(), mm, k0, b);
      }
    }
    for (size_t si = 0; si < m.size(); ++si) acc[si](0, 0) = part[si];
    return acc;
  }
  // Several gyros: per block of epochs, every scale's differences (g x b, in L1) folded in by the
  // rank-update kernel.
  // The differences are stored and reloaded at once; a store followed by loads whose addresses agree
  // with it modulo 4 KiB stalls (false store-to-load forwarding), which costs up to 2x here. The buffer
  // has 4 KiB of room and each block's differences go to the offset that keeps them clear of the three
  // windows (AliasFreeSlot).
  std::vector<double> dv(static_cast<size_t>(g) * static_cast<size_t>(kOverlapBlockG) + 4 + kPageDoubles, 0.0);
  for (std::int64_t k0 = 0; k0 < kmax; k0 += kOverlapBlockG) {
    for (size_t si = 0; si < m.size(); ++si) {
      const std::int64_t terms = n - 2 * m[si] + 1;
      if (k0 >= terms) continue;
      const std::int64_t b = std::min<std::int64_t>(kOverlapBlockG, terms - k0);
      const double* w = s.data() + k0 * s.outerStride();
      double* d = AliasFreeSlot(dv.data(), w, w + m[si] * s.outerStride(), w + 2 * m[si] * s.outerStride());
      allan_simd::SecondDiffBlock(s.data(), s.outerStride(), g, m[si], k0, b, d);
      Accumulate(&acc[si], d, g, b, full);
    }
  }
  return acc;
}


// The centred cumulative sum of the g x n rate samples at `in` (column stride ld) into out (g x (n+1),
// contiguous). In place: out + g may be `in` (ld == g), each sample being read before its slot is written.
void CenteredCumsumInto(const double* in, std::int64_t ld, int g, std::int64_t n, double* out) {
  std::vector<double> mu(static_cast<size_t>(g), 0.0);
  if (g == 1) {
    double part[4] = {0.0, 0.0, 0.0, 0.0};
    std::int64_t k = 0;
    for (; k + 4 <= n; k += 4) {
      for (int u = 0; u < 4; ++u) part[u] += in[(k + u) * ld];
    }
    for (; k < n; ++k) part[0] += in[k * ld];
    mu[0] = (part[0] + part[1]) + (part[2] + part[3]);
  } else {
    allan_simd::ColumnSums(in, ld, g, n, mu.data());
  }
  for (double& v : mu) v /= static_cast<double>(n);
  if (g == 1) {
    // One sequence: Kahan's recurrence is a chain of four dependent additions per sample. Split the
    // record into kSeg segments run side by side: pass 1 sums each segment, the running compensated
    // total of the segments before it is each segment's starting state, pass 2 writes the sums.
    constexpr int kSeg = 4;
    const std::int64_t len = (n + kSeg - 1) / kSeg;
    double su[kSeg] = {}, co[kSeg] = {};
    const double m0 = mu[0];
    for (std::int64_t t = 0; t < len; ++t) {
      for (int p = 0; p < kSeg; ++p) {
        const std::int64_t k = p * len + t;
        if (k < n) allan_simd::KahanStep(in[k * ld] - m0, &su[p], &co[p]);
      }
    }
    double start_su[kSeg], start_co[kSeg];
    double run_su = 0.0, run_co = 0.0;
    for (int p = 0; p < kSeg; ++p) {
      start_su[p] = run_su;
      start_co[p] = run_co;
      allan_simd::KahanStep(su[p], &run_su, &run_co);   // segment total su - co
      allan_simd::KahanStep(-co[p], &run_su, &run_co);
    }
    for (int p = 0; p < kSeg; ++p) {
      su[p] = start_su[p];
      co[p] = start_co[p];
    }
    for (std::int64_t t = 0; t < len; ++t) {
      for (int p = 0; p < kSeg; ++p) {
        const std::int64_t k = p * len + t;
        if (k < n) {
          allan_simd::KahanStep(in[k * ld] - m0, &su[p], &co[p]);
          out[k + 1] = su[p];
        }
      }
    }
    out[0] = 0.0;
    return;
  }
  // Several gyros: g independent recurrences per epoch, column by column (rowwise() on a column-major
  // matrix would stride through memory g times).
  allan_simd::CenteredKahanCumsum(in, ld, g, n, mu.data(), out + g);
  std::fill(out, out + g, 0.0);
}

Eigen::MatrixXd CenteredCumsum(const Eigen::Ref<const Eigen::MatrixXd>& y) {
  Eigen::MatrixXd s(y.rows(), y.cols() + 1);
  AdviseHugePages(s.data(), static_cast<std::size_t>(s.size()) * sizeof(double));
  CenteredCumsumInto(y.data(), y.outerStride(), static_cast<int>(y.rows()), y.cols(), s.data());
  return s;
}

// The record's own storage turned into its centred cumulative sum (g x (N+1)), without a second copy: the
// buffer grows by one column (realloc), the samples move up by one column (memmove) and the sum is
// written over them.
void CenteredCumsumInPlace(Eigen::MatrixXd* y) {
  const Eigen::Index g = y->rows(), n = y->cols();
  y->conservativeResize(g, n + 1);
  double* p = y->data();
  std::memmove(p + g, p, static_cast<std::size_t>(g * n) * sizeof(double));
  CenteredCumsumInto(p + g, g, static_cast<int>(g), n, p);
}

}  // namespace

namespace {

// consume (optional): the matrix `samples` refers to, which the caller no longer needs; the overlapping
// estimator on rate input then writes the cumulative sum over it instead of into a second array.
// cumsum_at (optional, rate input, overlapping estimator): g x (n + 1) writable doubles whose last n columns are
// `samples` itself (samples.data() == cumsum_at + g, contiguous columns); the cumulative sum is written there.
StatusOr<AllanCovarianceSet> ComputeAllanCovarianceImpl(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                                        double sample_period_s, InputKind kind,
                                                        AllanEstimator estimator,
                                                        const std::vector<std::int64_t>& m_in, bool full_matrix,
                                                        Eigen::MatrixXd* consume, double* cumsum_at = nullptr) {
  if (!(sample_period_s > 0.0) || !std::isfinite(sample_period_s)) {
    return InvalidArgumentError("sample period must be finite and > 0, got " + std::to_string(sample_period_s) + " s");
  }
  const int g = static_cast<int>(samples.rows());
  if (g == 0) return InvalidArgumentError("record has no gyros");
  const std::int64_t n_in = samples.cols();
  const std::int64_t n = kind == InputKind::kAngle ? std::max<std::int64_t>(0, n_in - 1) : n_in;
  std::vector<std::int64_t> m = m_in;
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  VGYRO_RETURN_IF_ERROR(CheckScales(m, n));
  // Octave scales of the non-overlapping estimator go through the octave accumulator, whose Push checks
  // every sample (same message) while feeding the pyramid: one pass over the record instead of two.
  const bool pyramid_checks =
      estimator == AllanEstimator::kNonOverlapping && std::any_of(m.begin(), m.end(), IsPowerOfTwo);
  if (!pyramid_checks) VGYRO_RETURN_IF_ERROR(CheckFinite(samples, 0, nullptr));

  AllanCovarianceSet set;
  set.estimator = estimator;
  set.sample_period_s = sample_period_s;
  set.num_samples = n;
  set.gyro_names = DefaultGyroNames(g);
  set.m = m;
  set.diagonal_only = !full_matrix;
  const double T = sample_period_s;

  if (estimator == AllanEstimator::kNonOverlapping) {
    for (std::int64_t mm : m) set.count.push_back(AllanTermCount(estimator, n, mm));
    set.ac.resize(m.size());
    // Octave scales from one pyramid pass (the streaming accumulator, so that both give identical
    // numbers); the others directly.
    std::vector<std::int64_t> octave;
    for (std::int64_t mm : m) {
      if (IsPowerOfTwo(mm)) octave.push_back(mm);
    }
    AllanCovarianceSet pyramid;
    if (!octave.empty()) {
      NonOverlappingOctaveAccumulator acc(g, T, kind, octave.front() == 1);
      VGYRO_RETURN_IF_ERROR(acc.Push(samples));
      VGYRO_ASSIGN_OR_RETURN(pyramid, acc.Finish(octave));
    }
    size_t oi = 0;
    for (size_t s = 0; s < m.size(); ++s) {
      if (IsPowerOfTwo(m[s])) {
        set.ac[s] = full_matrix ? pyramid.ac[oi] : Eigen::MatrixXd(pyramid.ac[oi].diagonal().asDiagonal());
        ++oi;
        continue;
      }
      const double mm = static_cast<double>(m[s]);
      if (kind == InputKind::kAngle) {
        const double scale = 1.0 / (mm * T);
        set.ac[s] = Symmetric(NonOverlappingDirectAngle(samples, m[s], full_matrix), g, full_matrix) *
                    (scale * scale / (2.0 * static_cast<double>(set.count[s])));
      } else {
        set.ac[s] = Symmetric(NonOverlappingDirectRate(samples, m[s], full_matrix), g, full_matrix) /
                    (mm * mm * 2.0 * static_cast<double>(set.count[s]));
      }
    }
    return set;
  }

  // Fully overlapping.
  for (std::int64_t mm : m) set.count.push_back(AllanTermCount(estimator, n, mm));
  std::vector<Eigen::MatrixXd> sums;
  double unit = 1.0;  // d (in s units) * unit = m * (cluster-mean difference)
  if (kind == InputKind::kAngle) {
    sums = OverlappingFromCumsum(samples, m, full_matrix);
    unit = 1.0 / T;
  } else if (consume != nullptr) {
    CenteredCumsumInPlace(consume);  // `samples` (its old storage) is not used after this
    sums = OverlappingFromCumsum(*consume, m, full_matrix);
  } else if (cumsum_at != nullptr) {
    // The same kernel as CenteredCumsumInPlace: each sum is written over the sample it has just read.
    CenteredCumsumInto(samples.data(), g, g, n, cumsum_at);
    sums = OverlappingFromCumsum(Eigen::Map<const Eigen::MatrixXd>(cumsum_at, g, n + 1), m, full_matrix);
  } else {
    const Eigen::MatrixXd s = CenteredCumsum(samples);
    sums = OverlappingFromCumsum(s, m, full_matrix);
  }
  set.ac.resize(m.size());
  for (size_t si = 0; si < m.size(); ++si) {
    const double f = unit / static_cast<double>(m[si]);
    set.ac[si] = Symmetric(sums[si], g, full_matrix) * (f * f / (2.0 * static_cast<double>(set.count[si])));
  }
  return set;
}

}  // namespace

StatusOr<AllanCovarianceSet> ComputeAllanCovariance(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                                    double sample_period_s, InputKind kind,
                                                    AllanEstimator estimator, const std::vector<std::int64_t>& m_in,
                                                    bool full_matrix) {
  return ComputeAllanCovarianceImpl(samples, sample_period_s, kind, estimator, m_in, full_matrix, nullptr);
}

namespace allan_internal {

StatusOr<AllanCovarianceSet> OverlappingRateInBuffer(double* buffer, int g, std::int64_t n, double sample_period_s,
                                                     const std::vector<std::int64_t>& m, bool full_matrix) {
  const Eigen::Map<const Eigen::MatrixXd> samples(buffer + g, g, n);
  return ComputeAllanCovarianceImpl(samples, sample_period_s, InputKind::kRate, AllanEstimator::kOverlapping, m,
                                    full_matrix, nullptr, buffer);
}

}  // namespace allan_internal

StatusOr<AllanCovarianceSet> ComputeAllanCovarianceConsuming(GyroRecord* record, AllanEstimator estimator,
                                                             const std::vector<std::int64_t>& m, bool full_matrix) {
  StatusOr<AllanCovarianceSet> out = InvalidArgumentError("no record");
  if (record != nullptr) {
    Status finite = OkStatus();
    if (static_cast<Eigen::Index>(record->gyro_names.size()) == record->samples.rows()) {
      finite = CheckFinite(record->samples, 0, &record->gyro_names);
    }
    if (!finite.ok()) {
      out = finite;
    } else {
      out = ComputeAllanCovarianceImpl(record->samples, record->sample_period_s, record->kind, estimator, m,
                                       full_matrix, &record->samples);
      if (out.ok() && static_cast<int>(record->gyro_names.size()) == out->num_gyros()) {
        out->gyro_names = record->gyro_names;
      }
    }
    record->samples = Eigen::MatrixXd();  // released on every path
    record->time_s = Eigen::VectorXd();
  }
  return out;
}

StatusOr<AllanCovarianceSet> ComputeAllanCovariance(const GyroRecord& record, AllanEstimator estimator,
                                                    const std::vector<std::int64_t>& m, bool full_matrix) {
  if (static_cast<Eigen::Index>(record.gyro_names.size()) == record.samples.rows()) {
    VGYRO_RETURN_IF_ERROR(CheckFinite(record.samples, 0, &record.gyro_names));
  }
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, ComputeAllanCovariance(record.samples, record.sample_period_s,
                                                                        record.kind, estimator, m, full_matrix));
  if (static_cast<int>(record.gyro_names.size()) == set.num_gyros()) set.gyro_names = record.gyro_names;
  return set;
}

}  // namespace vgyro
