// Allan variance / covariance estimators (MATH.md §2). Kernels and bounds are in allan_kernels.cc.
#include "vgyro/calib/allan.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <vector>

namespace vgyro {
namespace {

// Columns per block: bounds scratch memory and keeps a block of every stream in cache.
constexpr Eigen::Index kBlock = 4096;
// Fully overlapping, one gyro: epochs per block. Large blocks let the windows of neighbouring scales
// (s[k0 + m ..], s[k0 + 2m ..]) overlap in cache, so log-spaced grids do not stream the record
// three times per scale from memory.
#ifndef VGYRO_OVERLAP_BLOCK_1
#define VGYRO_OVERLAP_BLOCK_1 65536
#endif
constexpr Eigen::Index kOverlapBlock1 = VGYRO_OVERLAP_BLOCK_1;
// Differences per rank update in the octave accumulator (per level memory g x kAccBlock).
constexpr Eigen::Index kAccBlock = 256;

std::string Num(std::int64_t v) { return std::to_string(v); }

Status CheckFinite(const Eigen::Ref<const Eigen::MatrixXd>& x, std::int64_t epoch_offset,
                   const std::vector<std::string>* names) {
  if (x.allFinite()) return OkStatus();
  for (Eigen::Index k = 0; k < x.cols(); ++k) {
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      if (!std::isfinite(x(i, k))) {
        std::string gyro = (names != nullptr && static_cast<size_t>(i) < names->size())
                               ? "'" + (*names)[static_cast<size_t>(i)] + "'"
                               : std::to_string(i);
        return InvalidArgumentError("non-finite sample at epoch " + Num(epoch_offset + k) + ", gyro " + gyro);
      }
    }
  }
  return OkStatus();
}

Status CheckScales(const std::vector<std::int64_t>& m, std::int64_t n) {
  if (m.empty()) return InvalidArgumentError("no cluster sizes requested");
  for (std::int64_t mm : m) {
    if (mm < 1) return InvalidArgumentError("cluster size must be >= 1, got " + Num(mm));
    if (n < 2 * mm) {
      return OutOfRangeError("cluster size m = " + Num(mm) + " needs at least 2 clusters, i.e. " + Num(2 * mm) +
                             " rate samples; the record has " + Num(n));
    }
  }
  return OkStatus();
}

bool IsPowerOfTwo(std::int64_t m) { return m > 0 && (m & (m - 1)) == 0; }
int Log2(std::int64_t m) {
  int j = 0;
  while ((std::int64_t{1} << (j + 1)) <= m) ++j;
  return j;
}

void Accumulate(Eigen::MatrixXd* acc, const Eigen::Ref<const Eigen::MatrixXd>& d, bool full) {
  if (full && d.rows() <= 8) {
    // Few gyros: a plain product (long inner dimension) beats the symmetric rank update.
    acc->noalias() += d * d.transpose();
  } else if (full) {
    acc->selfadjointView<Eigen::Lower>().rankUpdate(d);
  } else {
    acc->diagonal() += d.rowwise().squaredNorm();
  }
}

Eigen::MatrixXd Symmetric(const Eigen::MatrixXd& lower, bool full) {
  if (!full) return Eigen::MatrixXd(lower.diagonal().asDiagonal());
  return Eigen::MatrixXd(lower.selfadjointView<Eigen::Lower>());
}

// Non-overlapping estimate at one (not necessarily octave) scale, rate input: cluster sums computed
// directly, differences in blocks. Returns sum of D D' in cluster-sum units (lower triangle).
Eigen::MatrixXd NonOverlappingDirectRate(const Eigen::Ref<const Eigen::MatrixXd>& y, std::int64_t m, bool full) {
  const Eigen::Index g = y.rows();
  const std::int64_t clusters = y.cols() / m;
  Eigen::MatrixXd acc = Eigen::MatrixXd::Zero(g, g);
  Eigen::MatrixXd sums(g, kBlock + 1);
  Eigen::MatrixXd d(g, kBlock);
  Eigen::VectorXd prev = y.leftCols(m).rowwise().sum();
  std::int64_t c = 1;
  while (c < clusters) {
    const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(kBlock, clusters - c));
    sums.col(0) = prev;
    for (Eigen::Index q = 0; q < b; ++q) sums.col(q + 1) = y.middleCols((c + q) * m, m).rowwise().sum();
    d.leftCols(b) = sums.middleCols(1, b) - sums.leftCols(b);
    Accumulate(&acc, d.leftCols(b), full);
    prev = sums.col(b);
    c += b;
  }
  return acc;
}

// Non-overlapping estimate from the angle: cluster sum of rates times T = theta((c+1)m) - theta(cm).
// Returns sum of D D' in angle units (divide by (m T)^2).
Eigen::MatrixXd NonOverlappingDirectAngle(const Eigen::Ref<const Eigen::MatrixXd>& theta, std::int64_t m, bool full) {
  const Eigen::Index g = theta.rows();
  const std::int64_t n_rate = theta.cols() - 1;
  const std::int64_t clusters = n_rate / m;
  Eigen::MatrixXd acc = Eigen::MatrixXd::Zero(g, g);
  Eigen::MatrixXd d(g, kBlock);
  std::int64_t c = 0;  // difference index: D_c uses theta at c m, (c+1) m, (c+2) m
  while (c < clusters - 1) {
    const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(kBlock, clusters - 1 - c));
    for (Eigen::Index q = 0; q < b; ++q) {
      const std::int64_t k = (c + q) * m;
      d.col(q) = theta.col(k + 2 * m) - 2.0 * theta.col(k + m) + theta.col(k);
    }
    Accumulate(&acc, d.leftCols(b), full);
    c += b;
  }
  return acc;
}

// sum_{k=k0}^{k0+b-1} (s[k+2m] - 2 s[k+m] + s[k])^2 for one gyro. The generic version keeps four
// independent partial sums; on x86-64 with AVX2 + FMA (checked at run time) the same loop runs on
// 4-wide vectors with four vector accumulators.
double SecondDiffSumSqGeneric(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b) {
  double acc[4] = {0.0, 0.0, 0.0, 0.0};
  std::int64_t k = k0;
  const std::int64_t end = k0 + b;
  for (; k + 4 <= end; k += 4) {
    for (int u = 0; u < 4; ++u) {
      const double d = s[k + u + 2 * m] - 2.0 * s[k + u + m] + s[k + u];
      acc[u] += d * d;
    }
  }
  for (; k < end; ++k) {
    const double d = s[k + 2 * m] - 2.0 * s[k + m] + s[k];
    acc[0] += d * d;
  }
  return (acc[0] + acc[1]) + (acc[2] + acc[3]);
}

#if defined(__x86_64__) && defined(__GNUC__)
typedef double V4d __attribute__((vector_size(32)));
__attribute__((target("avx2,fma"))) double SecondDiffSumSqAvx2(const double* s, std::int64_t m, std::int64_t k0,
                                                                 std::int64_t b) {
  V4d acc[4] = {};
  const V4d two = {2.0, 2.0, 2.0, 2.0};
  std::int64_t k = k0;
  const std::int64_t end = k0 + b;
  for (; k + 16 <= end; k += 16) {
    for (int u = 0; u < 4; ++u) {
      const double* p = s + k + 4 * u;
      V4d a, b2, c;
      std::memcpy(&a, p + 2 * m, sizeof a);
      std::memcpy(&b2, p + m, sizeof b2);
      std::memcpy(&c, p, sizeof c);
      const V4d d = a - two * b2 + c;
      acc[u] += d * d;
    }
  }
  const V4d t = (acc[0] + acc[1]) + (acc[2] + acc[3]);
  double total = (t[0] + t[1]) + (t[2] + t[3]);
  if (k < end) total += SecondDiffSumSqGeneric(s, m, k, end - k);
  return total;
}
bool HasAvx2() {
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
}
#endif

double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b) {
#if defined(__x86_64__) && defined(__GNUC__)
  if (HasAvx2()) return SecondDiffSumSqAvx2(s, m, k0, b);
#endif
  return SecondDiffSumSqGeneric(s, m, k0, b);
}

// Fully overlapping: s is a g x (N+1) "cumulative sum" (angle, any scale), d_k = s_{k+2m} - 2 s_{k+m} + s_k.
// All scales are processed block by block so that a block of each stream is reused from cache.
std::vector<Eigen::MatrixXd> OverlappingFromCumsum(const Eigen::Ref<const Eigen::MatrixXd>& s,
                                                   const std::vector<std::int64_t>& m, bool full) {
  const Eigen::Index g = s.rows();
  const std::int64_t n = s.cols() - 1;
  std::vector<Eigen::MatrixXd> acc(m.size(), Eigen::MatrixXd::Zero(g, g));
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
        part[si] += SecondDiffSumSq(s.data(), mm, k0, b);
      }
    }
    for (size_t si = 0; si < m.size(); ++si) acc[si](0, 0) = part[si];
    return acc;
  }
  // Several gyros: one scale at a time, so that the three windows stream sequentially through
  // memory (prefetch-friendly) and each block of differences is folded in with one product.
  Eigen::MatrixXd d(g, kBlock);
  for (size_t si = 0; si < m.size(); ++si) {
    const std::int64_t terms = n - 2 * m[si] + 1;
    const std::int64_t mm = m[si];
    for (std::int64_t k0 = 0; k0 < terms; k0 += kBlock) {
      const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(kBlock, terms - k0));
      d.leftCols(b) = s.middleCols(k0 + 2 * mm, b) - 2.0 * s.middleCols(k0 + mm, b) + s.middleCols(k0, b);
      Accumulate(&acc[si], d.leftCols(b), full);
    }
  }
  return acc;
}

std::vector<std::string> DefaultNames(int g) {
  std::vector<std::string> names;
  for (int i = 0; i < g; ++i) names.push_back("g" + std::to_string(i));
  return names;
}

}  // namespace

StatusOr<AllanEstimator> ParseAllanEstimator(const std::string& text) {
  if (text == "overlapping") return AllanEstimator::kOverlapping;
  if (text == "nonoverlapping" || text == "non-overlapping") return AllanEstimator::kNonOverlapping;
  return InvalidArgumentError("unknown Allan estimator '" + text + "' (expected overlapping or nonoverlapping)");
}

const char* AllanEstimatorName(AllanEstimator estimator) {
  return estimator == AllanEstimator::kOverlapping ? "overlapping" : "nonoverlapping";
}

std::int64_t AllanTermCount(AllanEstimator estimator, std::int64_t num_samples, std::int64_t m) {
  if (m < 1) return 0;
  if (estimator == AllanEstimator::kNonOverlapping) return num_samples / m - 1;
  return num_samples - 2 * m + 1;
}

StatusOr<std::vector<std::int64_t>> MakeScales(const std::string& spec, std::int64_t num_samples,
                                                AllanEstimator estimator) {
  const bool no = estimator == AllanEstimator::kNonOverlapping;
  const std::int64_t n = num_samples;
  // Largest m of a grid spec.
  const std::int64_t grid_max = no ? n / 8 : (n - 1) / 2;
  std::vector<std::int64_t> m;
  auto too_short = [&](std::int64_t need) {
    return OutOfRangeError("no Allan scale fits for '" + spec + "': the " + std::string(AllanEstimatorName(estimator)) +
                           " estimator needs at least " + Num(need) + " rate samples; the record has " + Num(n));
  };
  if (spec == "octave") {
    if (no) {
      int j_max = 0;
      while ((std::int64_t{1} << (j_max + 1)) <= n) ++j_max;  // floor(log2 N)
      for (int j = 1; j <= j_max - 3; ++j) m.push_back(std::int64_t{1} << j);
      if (m.empty()) return too_short(16);
    } else {
      for (std::int64_t v = 2; v <= grid_max; v *= 2) m.push_back(v);
      if (m.empty()) return too_short(5);
    }
    return m;
  }
  if (spec == "decade" || spec == "all") {
    if (spec == "decade") {
      for (std::int64_t v = 1; v <= grid_max; v *= 10) m.push_back(v);
    } else {
      for (std::int64_t v = 1; v <= grid_max; ++v) m.push_back(v);
    }
    if (m.empty()) return too_short(no ? 8 : 3);
    return m;
  }
  const std::string per = "/decade";
  if (spec.size() > per.size() && spec.compare(spec.size() - per.size(), per.size(), per) == 0) {
    const std::string k_text = spec.substr(0, spec.size() - per.size());
    char* end = nullptr;
    const long k = std::strtol(k_text.c_str(), &end, 10);
    if (end == k_text.c_str() || *end != '\0' || k < 1 || k > 1000) {
      return InvalidArgumentError("bad scale spec '" + spec + "': expected K/decade with 1 <= K <= 1000");
    }
    for (long i = 0;; ++i) {
      const auto v = static_cast<std::int64_t>(std::llround(std::pow(10.0, static_cast<double>(i) / k)));
      if (v > grid_max) break;
      if (m.empty() || v != m.back()) m.push_back(v);
    }
    if (m.empty()) return too_short(no ? 8 : 3);
    return m;
  }
  // Explicit list.
  std::stringstream ss(spec);
  std::string item;
  while (std::getline(ss, item, ',')) {
    size_t a = 0, b = item.size();
    while (a < b && std::isspace(static_cast<unsigned char>(item[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(item[b - 1]))) --b;
    const std::string t = item.substr(a, b - a);
    char* end = nullptr;
    const long long v = std::strtoll(t.c_str(), &end, 10);
    if (t.empty() || end == t.c_str() || *end != '\0' || v < 1) {
      return InvalidArgumentError("bad scale spec '" + spec +
                                  "': expected octave, decade, all, K/decade or a list of cluster sizes m >= 1");
    }
    m.push_back(v);
  }
  if (m.empty()) return InvalidArgumentError("empty scale spec");
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  VGYRO_RETURN_IF_ERROR(CheckScales(m, n));
  return m;
}

StatusOr<AllanCovarianceSet> ComputeAllanCovariance(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                                    double sample_period_s, InputKind kind,
                                                    AllanEstimator estimator, const std::vector<std::int64_t>& m_in,
                                                    bool full_matrix) {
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
  VGYRO_RETURN_IF_ERROR(CheckFinite(samples, 0, nullptr));

  AllanCovarianceSet set;
  set.estimator = estimator;
  set.sample_period_s = sample_period_s;
  set.num_samples = n;
  set.gyro_names = DefaultNames(g);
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
        set.ac[s] = Symmetric(NonOverlappingDirectAngle(samples, m[s], full_matrix), full_matrix) *
                    (scale * scale / (2.0 * static_cast<double>(set.count[s])));
      } else {
        set.ac[s] = Symmetric(NonOverlappingDirectRate(samples, m[s], full_matrix), full_matrix) /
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
  } else {
    // Cumulative sum of the mean-removed rate (the estimate is invariant to a constant offset; removing
    // it keeps the sums small), compensated summation so the sums stay accurate over long records.
    // Column by column: rowwise() on a column-major matrix would stride through memory g times.
    Eigen::VectorXd mean = Eigen::VectorXd::Zero(g);
    for (std::int64_t k = 0; k < n; ++k) mean += samples.col(k);
    mean /= static_cast<double>(n);
    Eigen::MatrixXd s(g, n + 1);
    s.col(0).setZero();
    std::vector<double> sum(static_cast<size_t>(g), 0.0), comp(static_cast<size_t>(g), 0.0);
    const double* mu = mean.data();
    for (std::int64_t k = 0; k < n; ++k) {
      const double* in = &samples.coeffRef(0, k);
      double* out = s.data() + (k + 1) * g;
      double* su = sum.data();
      double* co = comp.data();
      for (int i = 0; i < g; ++i) {
        const double x = in[i] - mu[i] - co[i];
        const double t = su[i] + x;
        co[i] = (t - su[i]) - x;
        su[i] = t;
        out[i] = t;
      }
    }
    sums = OverlappingFromCumsum(s, m, full_matrix);
  }
  set.ac.resize(m.size());
  for (size_t si = 0; si < m.size(); ++si) {
    const double f = unit / static_cast<double>(m[si]);
    set.ac[si] = Symmetric(sums[si], full_matrix) * (f * f / (2.0 * static_cast<double>(set.count[si])));
  }
  return set;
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

// ---------------------------------------------------------------------------------------------
// Octave pyramid.

NonOverlappingOctaveAccumulator::NonOverlappingOctaveAccumulator(int num_gyros, double sample_period_s,
                                                                 InputKind kind, bool include_m1)
    : g_(num_gyros), T_(sample_period_s), kind_(kind), first_level_(include_m1 ? 0 : 1) {
  levels_.reserve(64);
}

Status NonOverlappingOctaveAccumulator::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
  if (chunk.rows() != g_) {
    return InvalidArgumentError("chunk has " + std::to_string(chunk.rows()) + " rows, expected " +
                                std::to_string(g_) + " gyros");
  }
  if (!(T_ > 0.0) || !std::isfinite(T_)) {
    return InvalidArgumentError("sample period must be finite and > 0, got " + std::to_string(T_) + " s");
  }
  VGYRO_RETURN_IF_ERROR(CheckFinite(chunk, n_in_, nullptr));
  const Eigen::Index n = chunk.cols();
  if (n == 0) return OkStatus();
  if (kind_ == InputKind::kRate) {
    for (Eigen::Index k0 = 0; k0 < n; k0 += kBlock) {
      const Eigen::Index b = std::min<Eigen::Index>(kBlock, n - k0);
      Feed(0, chunk.middleCols(k0, b));
    }
    n_rate_ += n;
  } else {
    Eigen::Index start = 0;
    if (n_in_ == 0) {
      last_angle_ = chunk.col(0);
      start = 1;
    }
    Eigen::MatrixXd rate(g_, std::min<Eigen::Index>(kBlock, n));
    for (Eigen::Index k0 = start; k0 < n; k0 += kBlock) {
      const Eigen::Index b = std::min<Eigen::Index>(kBlock, n - k0);
      rate.col(0) = (chunk.col(k0) - last_angle_) / T_;
      if (b > 1) rate.middleCols(1, b - 1) = (chunk.middleCols(k0 + 1, b - 1) - chunk.middleCols(k0, b - 1)) / T_;
      last_angle_ = chunk.col(k0 + b - 1);
      Feed(0, rate.leftCols(b));
      n_rate_ += b;
    }
  }
  n_in_ += n;
  return OkStatus();
}

void NonOverlappingOctaveAccumulator::Feed(size_t level, const Eigen::Ref<const Eigen::MatrixXd>& x) {
  if (levels_.size() <= level) {
    Level fresh;
    fresh.pending = Eigen::VectorXd::Zero(g_);
    fresh.prev = Eigen::VectorXd::Zero(g_);
    fresh.sum_dd = Eigen::MatrixXd::Zero(g_, g_);
    levels_.push_back(std::move(fresh));
  }
  const Eigen::Index n = x.cols();
  Eigen::Index np = 0;
  {
    Level& L = levels_[level];
    if (static_cast<int>(level) >= first_level_) {
      if (L.dbuf.cols() != kAccBlock) L.dbuf.resize(g_, kAccBlock);
      auto push = [&](const auto& diff) {
        L.dbuf.col(L.nbuf++) = diff;
        if (L.nbuf == kAccBlock) {
          L.sum_dd.selfadjointView<Eigen::Lower>().rankUpdate(L.dbuf);
          L.nbuf = 0;
        }
      };
      if (L.has_prev) push(x.col(0) - L.prev);
      for (Eigen::Index k = 1; k < n; ++k) push(x.col(k) - x.col(k - 1));
    }
    L.prev = x.col(n - 1);
    L.has_prev = true;
    L.clusters += n;
    if (L.next.cols() < (n + 1) / 2) L.next.resize(g_, (n + 1) / 2);
    Eigen::Index i = 0;
    if (L.has_pending) {
      L.next.col(np++) = L.pending + x.col(0);
      i = 1;
      L.has_pending = false;
    }
    for (; i + 1 < n; i += 2) L.next.col(np++) = x.col(i) + x.col(i + 1);
    if (i < n) {
      L.pending = x.col(i);
      L.has_pending = true;
    }
    if (np == 0) return;
  }
  // levels_ has capacity 64 reserved, so the reference to this level's buffer stays valid.
  Feed(level + 1, levels_[level].next.leftCols(np));
}

StatusOr<AllanCovarianceSet> NonOverlappingOctaveAccumulator::Finish(const std::vector<std::int64_t>& m_in) const {
  std::vector<std::int64_t> m = m_in;
  if (m.empty()) {
    VGYRO_ASSIGN_OR_RETURN(m, MakeScales("octave", n_rate_, AllanEstimator::kNonOverlapping));
  }
  std::sort(m.begin(), m.end());
  m.erase(std::unique(m.begin(), m.end()), m.end());
  VGYRO_RETURN_IF_ERROR(CheckScales(m, n_rate_));
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kNonOverlapping;
  set.sample_period_s = T_;
  set.num_samples = n_rate_;
  set.gyro_names = DefaultNames(g_);
  set.m = m;
  for (std::int64_t mm : m) {
    if (!IsPowerOfTwo(mm)) {
      return InvalidArgumentError("the octave accumulator has only cluster sizes m = 2^j; m = " + Num(mm) +
                                  " is not one");
    }
    const int j = Log2(mm);
    if (j < first_level_) {
      return FailedPreconditionError("the accumulator was built without the m = 1 sums");
    }
    const Level& L = levels_[static_cast<size_t>(j)];
    VGYRO_DCHECK(L.clusters == n_rate_ / mm);
    const double md = static_cast<double>(mm);
    set.count.push_back(L.clusters - 1);
    Eigen::MatrixXd sum_dd = L.sum_dd;
    if (L.nbuf > 0) sum_dd.selfadjointView<Eigen::Lower>().rankUpdate(L.dbuf.leftCols(L.nbuf));
    set.ac.push_back(Eigen::MatrixXd(sum_dd.selfadjointView<Eigen::Lower>()) /
                     (md * md * 2.0 * static_cast<double>(L.clusters - 1)));
  }
  return set;
}

}  // namespace vgyro
