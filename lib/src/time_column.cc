// An exact, compact time column (vgyro/core/time_column.h).
#include "vgyro/core/time_column.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace vgyro {
namespace {

std::uint64_t Bits(double x) {
  std::uint64_t u;
  std::memcpy(&u, &x, sizeof u);
  return u;
}

double FromBits(std::uint64_t u) {
  double x;
  std::memcpy(&x, &u, sizeof x);
  return x;
}

constexpr std::int64_t kMaxDecimals = 12;
constexpr double kPow10[kMaxDecimals + 1] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12};
constexpr std::int64_t kMaxExactInt = std::int64_t{1} << 53;  // integers up to this are exact doubles
constexpr int kRawWidth = 4;                                   // the width code of a block of doubles
constexpr std::int64_t kBytes[5] = {0, 1, 2, 4, 8};

// The prediction of the j-th time of a binary block: one out-of-line function for writing and reading, so that
// both evaluate the same instructions (no contraction into a fused multiply-add at one call site and not the other).
__attribute__((noinline)) double Predict(double first, std::int64_t j, double step) {
  return first + static_cast<double>(j) * step;
}

// The j-th integer of a decimal block (exact integer arithmetic: |span| < 2^54, j <= 63).
std::int64_t PredictDecimal(std::int64_t m0, std::int64_t j, std::int64_t span) { return m0 + j * span / 63; }

// The narrowest width code (0..3) that holds every difference in [lo, hi], or kRawWidth.
int WidthCode(std::int64_t lo, std::int64_t hi) {
  if (lo == 0 && hi == 0) return 0;
  if (lo >= INT8_MIN && hi <= INT8_MAX) return 1;
  if (lo >= INT16_MIN && hi <= INT16_MAX) return 2;
  if (lo >= INT32_MIN && hi <= INT32_MAX) return 3;
  return kRawWidth;
}

// The block's times as integers m with m / 10^d == t bit for bit, or false.
bool DecimalIntegers(const double* t, std::int64_t d, std::int64_t* m) {
  const double p = kPow10[d];
  for (std::int64_t j = 0; j < 64; ++j) {
    const double x = t[j] * p;
    if (!(std::fabs(x) < static_cast<double>(kMaxExactInt))) return false;
    const std::int64_t r = std::llround(x);
    if (Bits(static_cast<double>(r) / p) != Bits(t[j])) return false;
    m[j] = r;
  }
  return true;
}

}  // namespace

TimeColumn::TimeColumn(Eigen::VectorXd times) : n_(times.size()), plain_(true), full_(std::move(times)) {}

void TimeColumn::Reserve(std::int64_t n) {
  if (plain_) {
    if (full_.size() < n) full_.conservativeResize(n);
    return;
  }
  if (blocks_.cols() < (n >> kBlockBits)) blocks_.conservativeResize(3, n >> kBlockBits);
  const std::int64_t coded = num_blocks_ << kBlockBits;
  if (coded > 0) {
    const double per_epoch = static_cast<double>(code_used_) / static_cast<double>(coded);
    const std::int64_t want = static_cast<std::int64_t>(std::ceil(per_epoch * static_cast<double>(n)));
    if (code_.size() < want) code_.conservativeResize(want);
  }
}

void TimeColumn::ShrinkToFit() {
  if (plain_) {
    if (full_.size() != n_) full_.conservativeResize(n_);
  } else {
    if (code_.size() != code_used_) code_.conservativeResize(code_used_);
    if (blocks_.cols() != num_blocks_) blocks_.conservativeResize(3, num_blocks_);
  }
}

void TimeColumn::Append(double t) {
  const std::int64_t k = n_;
  if (plain_) {
    if (full_.size() <= k) full_.conservativeResize(std::max<std::int64_t>(k + 1, k + k / 4));
    full_[k] = t;
    ++n_;
    return;
  }
  pending_[k & (kBlock - 1)] = t;
  ++n_;
  if ((n_ & (kBlock - 1)) == 0) EncodeBlock();
}

// Codes the full block in pending_ (epochs [n_ - 64, n_)) in the form and width that take the fewest bytes.
void TimeColumn::EncodeBlock() {
  const double* t = pending_;
  // Binary: two candidate steps, the one with the narrower codes kept.
  std::int64_t diff[kBlock];
  int best_width = kRawWidth + 1;
  double best_step = 0.0;
  for (const double step : {(t[63] - t[0]) / 63.0, t[1] - t[0]}) {
    std::int64_t lo = 0, hi = 0;
    for (std::int64_t j = 1; j < kBlock; ++j) {
      const std::int64_t d = static_cast<std::int64_t>(Bits(t[j]) - Bits(Predict(t[0], j, step)));
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
    const int w = WidthCode(lo, hi);
    if (w < best_width) {
      best_width = w;
      best_step = step;
    }
  }
  std::uint64_t block_a = Bits(t[0]), block_b = Bits(best_step), block_meta = 0;
  bool decimal = false;
  if (best_width > 0) {
    // Decimal: the fewest decimals that represent every time of the block exactly.
    std::int64_t m[kBlock];
    for (std::int64_t d = 0; d <= kMaxDecimals; ++d) {
      if (!DecimalIntegers(t, d, m)) continue;
      const std::int64_t span = m[63] - m[0];
      std::int64_t lo = 0, hi = 0;
      for (std::int64_t j = 1; j < kBlock; ++j) {
        const std::int64_t r = m[j] - PredictDecimal(m[0], j, span);
        lo = std::min(lo, r);
        hi = std::max(hi, r);
      }
      const int w = WidthCode(lo, hi);
      if (w < best_width) {
        best_width = w;
        decimal = true;
        block_a = static_cast<std::uint64_t>(m[0]);
        block_b = static_cast<std::uint64_t>(span);
        block_meta = 0x80u | (static_cast<std::uint64_t>(d) << 3);
        for (std::int64_t j = 1; j < kBlock; ++j) diff[j] = m[j] - PredictDecimal(m[0], j, span);
      }
      break;
    }
  }
  if (!decimal && best_width != kRawWidth) {
    for (std::int64_t j = 1; j < kBlock; ++j) {
      diff[j] = static_cast<std::int64_t>(Bits(t[j]) - Bits(Predict(t[0], j, best_step)));
    }
  }
  const std::int64_t bytes = 63 * kBytes[best_width];
  if (code_.size() < code_used_ + bytes) {
    code_.conservativeResize(std::max(code_used_ + bytes, code_.size() + code_.size() / 4));
  }
  block_meta |= (static_cast<std::uint64_t>(code_used_) << 8) | static_cast<std::uint64_t>(best_width);
  std::uint8_t* out = code_.data() + code_used_;
  for (std::int64_t j = 1; j < kBlock; ++j) {
    switch (best_width) {
      case 1: { const auto v = static_cast<std::int8_t>(diff[j]); std::memcpy(out, &v, 1); break; }
      case 2: { const auto v = static_cast<std::int16_t>(diff[j]); std::memcpy(out, &v, 2); break; }
      case 3: { const auto v = static_cast<std::int32_t>(diff[j]); std::memcpy(out, &v, 4); break; }
      case kRawWidth: std::memcpy(out, &t[j], 8); break;
      default: break;
    }
    out += kBytes[best_width];
  }
  code_used_ += bytes;
  if (blocks_.cols() <= num_blocks_) {
    blocks_.conservativeResize(3, std::max(num_blocks_ + 1, num_blocks_ + num_blocks_ / 4));
  }
  blocks_.col(num_blocks_) << block_a, block_b, block_meta;
  ++num_blocks_;
}

double TimeColumn::Decode(std::int64_t k) const {
  const std::int64_t b = k >> kBlockBits, j = k & (kBlock - 1);
  if (b >= num_blocks_) return pending_[j];
  const std::uint64_t block_a = blocks_(0, b), block_b = blocks_(1, b), block_meta = blocks_(2, b);
  const int w = static_cast<int>(block_meta & 7);
  const bool decimal = (block_meta & 0x80u) != 0;
  if (j == 0 && !decimal) return FromBits(block_a);
  std::int64_t diff = 0;
  if (j > 0) {
    const std::uint8_t* in = code_.data() + (block_meta >> 8) + (j - 1) * kBytes[w];
    switch (w) {
      case 1: { std::int8_t v; std::memcpy(&v, in, 1); diff = v; break; }
      case 2: { std::int16_t v; std::memcpy(&v, in, 2); diff = v; break; }
      case 3: { std::int32_t v; std::memcpy(&v, in, 4); diff = v; break; }
      case kRawWidth: { double v; std::memcpy(&v, in, 8); return v; }
      default: break;
    }
  }
  if (decimal) {
    const std::int64_t m =
        PredictDecimal(static_cast<std::int64_t>(block_a), j, static_cast<std::int64_t>(block_b)) + diff;
    return static_cast<double>(m) / kPow10[(block_meta >> 3) & 15];
  }
  return FromBits(Bits(Predict(FromBits(block_a), j, FromBits(block_b))) + static_cast<std::uint64_t>(diff));
}

Eigen::VectorXd TimeColumn::ToVector() const {
  if (plain_) return full_.head(n_);
  Eigen::VectorXd v(n_);
  for (std::int64_t k = 0; k < n_; ++k) v[k] = Decode(k);
  return v;
}

std::int64_t TimeColumn::bytes() const {
  if (plain_) return static_cast<std::int64_t>(full_.size()) * 8;
  return static_cast<std::int64_t>(code_.size()) +
         static_cast<std::int64_t>(blocks_.size()) * 8 + static_cast<std::int64_t>(sizeof pending_);
}

}  // namespace vgyro
