// The streaming non-overlapping estimator at octave scales (NonOverlappingOctaveAccumulator, allan.h): an
// octave pyramid of cluster sums, each level's differences folded into sum D D' by the rank-update kernel
// (allan_simd.h). The pyramid's state lives here (Impl), not in the public header.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "allan_internal.h"
#include "allan_simd.h"
#include "vgyro/allan/allan.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro {
namespace {

using allan_internal::CheckFinite;
using allan_internal::CheckScales;
using allan_internal::IsPowerOfTwo;
using allan_internal::Log2;
using allan_internal::Num;
using allan_simd::PadRows;

// Differences per rank update in the octave accumulator (per level memory g x kAccBlock; 128 keeps a
// 28-gyro block in L1 for the kernel's passes). The block size changes the rounding of the last panel's
// two-set sums (docs/allan_covariance.md), not the streaming == batch identity.
constexpr Eigen::Index kAccBlock = 128;
// Rate epochs per step of the octave accumulator's Push (finite check and level 0 in cache; 256 keeps
// the block, its pair sums and the prefetched next block well inside L2).
constexpr Eigen::Index kPushBlock = 256;
// Push checks chunks up to this many epochs before feeding them; longer chunks are checked block by
// block while being fed (one pass over memory), with the previous state restored on an error.
constexpr Eigen::Index kCheckFirstMax = 4096;
// Shortest run for which the octave accumulator forms level 1 straight from the samples (FeedLevels01);
// shorter ones (and the few columns that align the state) take the general path.
constexpr Eigen::Index kFuseMin = 8;

}  // namespace

struct NonOverlappingOctaveAccumulator::Impl {
  struct Level {
    Eigen::VectorXd pending;  // first cluster sum of an incomplete pair (for the next level)
    bool has_pending = false;
    Eigen::VectorXd prev;     // previous complete cluster sum (for the difference)
    bool has_prev = false;
    Eigen::MatrixXd sum_dd;   // sum of D D' in cluster-sum units, full blocks (padded to a multiple of 4
                              // rows/columns; the lower g x g triangle is valid)
    Eigen::VectorXd dbuf;     // differences not yet in sum_dd, g x block column-major plus slack (fixed-size
    Eigen::Index nbuf = 0;    // blocks: results do not depend on how the record was chunked)
    std::int64_t clusters = 0;  // complete clusters seen
    Eigen::VectorXd next;       // scratch: cluster sums handed to the next level (g x n column-major)
  };

  Impl(int num_gyros, double sample_period_s, InputKind kind, bool include_m1)
      : g_(num_gyros), T_(sample_period_s), kind_(kind), first_level_(include_m1 ? 0 : 1) {
    levels_.reserve(kMaxLevels);  // never reallocated: Feed hands a level's scratch buffer to the next level
  }
  Impl(const Impl& other)
      : g_(other.g_), T_(other.T_), kind_(other.kind_), first_level_(other.first_level_), n_rate_(other.n_rate_),
        n_in_(other.n_in_), last_angle_(other.last_angle_) {
    levels_.reserve(kMaxLevels);  // a copy keeps the reserved capacity too
    levels_.assign(other.levels_.begin(), other.levels_.end());
  }
  Impl& operator=(const Impl&) = delete;

  Status Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk);
  StatusOr<AllanCovarianceSet> Finish(const std::vector<std::int64_t>& m) const;
  // x: g x n column-major with column stride ldx (rate samples or cluster sums of this level).
  // probe (optional): set to 0 if every sample of x is finite (and no pair sum overflowed), else NaN.
  void Feed(size_t level, const double* x, Eigen::Index ldx, Eigen::Index n, double* probe = nullptr);
  void FeedLevels01(const double* x, Eigen::Index ldx, Eigen::Index n, double* probe);
  Status PushBlocks(const Eigen::Ref<const Eigen::MatrixXd>& chunk, bool check);
  // A level's full buffer of kAccBlock differences into its sum_dd (prefetching the chunk's next block).
  void FoldFullBlock(Level* L) {
    allan_simd::PrefetchCursor pf{pf_next_, pf_end_};
    allan_simd::SyrkLower(L->dbuf.data(), g_, g_, kAccBlock, L->sum_dd.data(), L->sum_dd.rows(), &pf);
    pf_next_ = pf.next;
    L->nbuf = 0;
  }

  static constexpr size_t kMaxLevels = 64;  // one per bit of the sample count
  int g_;
  double T_;
  InputKind kind_;
  int first_level_;
  std::int64_t n_rate_ = 0;
  std::int64_t n_in_ = 0;
  Eigen::VectorXd last_angle_;
  std::vector<Level> levels_;
  const char* pf_next_ = nullptr;  // the next block of the chunk being pushed (prefetch hint only)
  const char* pf_end_ = nullptr;
};

NonOverlappingOctaveAccumulator::NonOverlappingOctaveAccumulator(int num_gyros, double sample_period_s,
                                                                 InputKind kind, bool include_m1)
    : impl_(std::make_unique<Impl>(num_gyros, sample_period_s, kind, include_m1)) {}
NonOverlappingOctaveAccumulator::~NonOverlappingOctaveAccumulator() = default;
NonOverlappingOctaveAccumulator::NonOverlappingOctaveAccumulator(const NonOverlappingOctaveAccumulator& other)
    : impl_(std::make_unique<Impl>(*other.impl_)) {}
NonOverlappingOctaveAccumulator& NonOverlappingOctaveAccumulator::operator=(
    const NonOverlappingOctaveAccumulator& other) {
  if (this != &other) impl_ = std::make_unique<Impl>(*other.impl_);
  return *this;
}
NonOverlappingOctaveAccumulator::NonOverlappingOctaveAccumulator(NonOverlappingOctaveAccumulator&&) noexcept = default;
NonOverlappingOctaveAccumulator& NonOverlappingOctaveAccumulator::operator=(
    NonOverlappingOctaveAccumulator&&) noexcept = default;

Status NonOverlappingOctaveAccumulator::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
  return impl_->Push(chunk);
}
std::int64_t NonOverlappingOctaveAccumulator::num_samples() const { return impl_->n_rate_; }
StatusOr<AllanCovarianceSet> NonOverlappingOctaveAccumulator::Finish(const std::vector<std::int64_t>& m) const {
  return impl_->Finish(m);
}

Status NonOverlappingOctaveAccumulator::Impl::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
  if (chunk.rows() != g_) {
    return InvalidArgumentError("chunk has " + std::to_string(chunk.rows()) + " rows, expected " +
                                std::to_string(g_) + " gyros");
  }
  if (!(T_ > 0.0) || !std::isfinite(T_)) {
    return InvalidArgumentError("sample period must be finite and > 0, got " + std::to_string(T_) + " s");
  }
  if (chunk.cols() == 0) return OkStatus();
  if (chunk.cols() <= kCheckFirstMax) {
    // Short chunk: check it all first (it stays in cache for the pyramid).
    VGYRO_RETURN_IF_ERROR(CheckFinite(chunk, n_in_, nullptr));
    return PushBlocks(chunk, false);
  }
  // Long chunk: check each block just before it is fed; on an error restore the state (small:
  // O(g^2 log N)) so that the accumulator is unchanged, as for a short chunk.
  const std::vector<Level> saved = levels_;
  const std::int64_t saved_rate = n_rate_, saved_in = n_in_;
  const Eigen::VectorXd saved_angle = last_angle_;
  Status st = PushBlocks(chunk, true);
  if (!st.ok()) {
    levels_.assign(saved.begin(), saved.end());  // keeps the reserved capacity
    n_rate_ = saved_rate;
    n_in_ = saved_in;
    last_angle_ = saved_angle;
  }
  return st;
}

Status NonOverlappingOctaveAccumulator::Impl::PushBlocks(const Eigen::Ref<const Eigen::MatrixXd>& chunk, bool check) {
  const Eigen::Index n = chunk.cols();
  const Eigen::Index ld = chunk.outerStride();
  if (kind_ == InputKind::kRate) {
    for (Eigen::Index k0 = 0; k0 < n; k0 += kPushBlock) {
      const Eigen::Index b = std::min<Eigen::Index>(kPushBlock, n - k0);
      // While this block goes through the pyramid, the kernel prefetches the next one.
      const Eigen::Index b_next = std::min<Eigen::Index>(kPushBlock, n - k0 - b);
      pf_next_ = reinterpret_cast<const char*>(chunk.data() + (k0 + b) * ld);
      pf_end_ = b_next > 0 ? reinterpret_cast<const char*>(chunk.data() + (k0 + b + b_next - 1) * ld + g_) : pf_next_;
      // Checking: level 0 probes its outputs (every sample enters one), so the block is read once; only
      // a flagged block (a non-finite sample, or a sum that overflowed) is scanned to name the epoch, and
      // the caller restores the state on an error.
      double probe = 0.0;
      Feed(0, chunk.data() + k0 * ld, ld, b, check ? &probe : nullptr);
      if (check && !(probe == 0.0)) {
        VGYRO_RETURN_IF_ERROR(CheckFinite(chunk.middleCols(k0, b), n_in_ + k0, nullptr));
      }
      n_rate_ += b;
    }
  } else {
    Eigen::Index start = 0;
    if (n_in_ == 0) {
      if (check) VGYRO_RETURN_IF_ERROR(CheckFinite(chunk.leftCols(1), 0, nullptr));
      last_angle_ = chunk.col(0);
      start = 1;
    }
    Eigen::MatrixXd rate(g_, std::min<Eigen::Index>(kPushBlock, n));
    for (Eigen::Index k0 = start; k0 < n; k0 += kPushBlock) {
      const Eigen::Index b = std::min<Eigen::Index>(kPushBlock, n - k0);
      if (check) VGYRO_RETURN_IF_ERROR(CheckFinite(chunk.middleCols(k0, b), n_in_ + k0, nullptr));
      rate.col(0) = (chunk.col(k0) - last_angle_) / T_;
      if (b > 1) rate.middleCols(1, b - 1) = (chunk.middleCols(k0 + 1, b - 1) - chunk.middleCols(k0, b - 1)) / T_;
      last_angle_ = chunk.col(k0 + b - 1);
      Feed(0, rate.data(), g_, b);
      n_rate_ += b;
    }
  }
  pf_next_ = pf_end_ = nullptr;
  n_in_ += n;
  return OkStatus();
}

void NonOverlappingOctaveAccumulator::Impl::Feed(size_t level, const double* x, Eigen::Index ldx, Eigen::Index n,
                                           double* probe) {
  if (level == 0 && first_level_ == 1 && n >= kFuseMin) return FeedLevels01(x, ldx, n, probe);
  const int g = g_;
  const bool differences = static_cast<int>(level) >= first_level_;
  if (levels_.size() <= level) {
    Level fresh;
    fresh.pending = Eigen::VectorXd::Zero(g);
    fresh.prev = Eigen::VectorXd::Zero(g);
    if (differences) {
      fresh.sum_dd = Eigen::MatrixXd::Zero(PadRows(g), PadRows(g));
      fresh.dbuf = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(g) * kAccBlock + 4);  // + kernel slack
    }
    levels_.push_back(std::move(fresh));
  }
  Eigen::Index np = 0;
  const double* next = nullptr;
  {
    Level& L = levels_[level];
    const Eigen::Index need = static_cast<Eigen::Index>(g) * ((n + 1) / 2);
    if (L.next.size() < need) L.next.resize(need);
    double* nx = L.next.data();
    const double* pend = L.has_pending ? L.pending.data() : nullptr;
    double acc = 0.0;
    double* pr = probe != nullptr ? &acc : nullptr;
    Eigen::Index k = 0;
    if (differences && !L.has_prev) {
      // The very first cluster sum of the level: no difference yet.
      np += allan_simd::LevelStep(x, ldx, g, 1, nullptr, nullptr, &pend, nx, pr);
      k = 1;
    }
    const double* prev = k == 1 ? x : L.prev.data();
    while (k < n) {
      // One pass per run: differences into the buffer (every full buffer of kAccBlock goes through the
      // rank-update kernel; fixed blocks, so the result does not depend on the chunking) and pair sums.
      const Eigen::Index cnt = differences ? std::min<Eigen::Index>(kAccBlock - L.nbuf, n - k) : n - k;
      double* dout = differences ? L.dbuf.data() + L.nbuf * g : nullptr;
      np += allan_simd::LevelStep(x + k * ldx, ldx, g, cnt, prev, dout, &pend, nx + np * g, pr);
      prev = x + (k + cnt - 1) * ldx;
      k += cnt;
      if (differences) {
        L.nbuf += cnt;
        if (L.nbuf == kAccBlock) FoldFullBlock(&L);
      }
    }
    const double* last = x + (n - 1) * ldx;
    for (int i = 0; i < g; ++i) L.prev(i) = last[i];
    L.has_prev = true;
    L.clusters += n;
    // pend is either nullptr or a column of x left unpaired by this call (n >= 1 consumed any carried one).
    L.has_pending = pend != nullptr;
    if (L.has_pending) {
      for (int i = 0; i < g; ++i) L.pending(i) = pend[i];
      if (pr != nullptr) acc += allan_simd::ZeroProbe(L.pending.data(), g);
    }
    if (probe != nullptr) *probe = acc;
    next = nx;
  }
  if (np == 0) return;
  // levels_ has capacity 64 reserved (never reallocated), so this level's buffer stays put.
  Feed(level + 1, next, g, np);
}

// Level 0 without differences: levels 0 and 1 in one pass (FusedStep01). The general path takes the few
// columns until level 0 holds no unpaired sample and level 1 has its first cluster sum, and a last odd one.
void NonOverlappingOctaveAccumulator::Impl::FeedLevels01(const double* x, Eigen::Index ldx, Eigen::Index n, double* probe) {
  const int g = g_;
  double acc = 0.0;
  Eigen::Index k = 0;
  auto general = [&](Eigen::Index cnt) {
    double p = 0.0;
    Feed(0, x + k * ldx, ldx, cnt, probe != nullptr ? &p : nullptr);  // cnt < kFuseMin: not fused
    acc += p;
    k += cnt;
  };
  if (!levels_.empty() && levels_[0].has_pending) general(1);
  if (levels_.size() < 2 || !levels_[1].has_prev) general(2);
  const Eigen::Index m = (n - k) / 2;  // level-1 cluster sums formed here
  if (m > 0) {
    Level& L0 = levels_[0];
    Level& L = levels_[1];
    const Eigen::Index need = static_cast<Eigen::Index>(g) * ((m + 1) / 2);
    if (L.next.size() < need) L.next.resize(need);
    double* nx = L.next.data();
    Eigen::Index np = 0;
    bool pending = L.has_pending;
    double* pr = probe != nullptr ? &acc : nullptr;
    for (Eigen::Index j = 0; j < m;) {
      const Eigen::Index cnt = std::min<Eigen::Index>(kAccBlock - L.nbuf, m - j);
      bool left = false;
      np += allan_simd::FusedStep01(x + (k + 2 * j) * ldx, ldx, g, cnt, L.prev.data(), L.dbuf.data() + L.nbuf * g,
                        pending ? L.pending.data() : nullptr, L.pending.data(), &left, nx + np * g, pr);
      pending = left;
      j += cnt;
      L.nbuf += cnt;
      if (L.nbuf == kAccBlock) FoldFullBlock(&L);
    }
    L.has_pending = pending;
    L.clusters += m;
    const double* last = x + (k + 2 * m - 1) * ldx;
    for (int i = 0; i < g; ++i) L0.prev(i) = last[i];
    L0.clusters += 2 * m;
    k += 2 * m;
    if (np > 0) Feed(2, nx, g, np);
  }
  if (k < n) general(n - k);
  if (probe != nullptr) *probe = acc;
}

StatusOr<AllanCovarianceSet> NonOverlappingOctaveAccumulator::Impl::Finish(const std::vector<std::int64_t>& m_in) const {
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
  set.gyro_names = DefaultGyroNames(g_);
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
    if (L.nbuf > 0) allan_simd::SyrkLower(L.dbuf.data(), g_, g_, L.nbuf, sum_dd.data(), sum_dd.rows());
    set.ac.push_back(Eigen::MatrixXd(sum_dd.topLeftCorner(g_, g_).selfadjointView<Eigen::Lower>()) /
                     (md * md * 2.0 * static_cast<double>(L.clusters - 1)));
  }
  return set;
}

}  // namespace vgyro
