// An exact, compact time column (vgyro/core/time_column.h).
#include "vgyro/core/time_column.h"

#include <algorithm>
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

// The prediction of the j-th time of a block: one out-of-line function for writing and reading, so that both
// evaluate the same instructions (no contraction into a fused multiply-add at one call site and not the other).
__attribute__((noinline)) double Predict(double first, std::int64_t j, double step) {
  return first + static_cast<double>(j) * step;
}

}  // namespace

TimeColumn::TimeColumn(Eigen::VectorXd times) : n_(times.size()), plain_(true), full_(std::move(times)) {}

void TimeColumn::Reserve(std::int64_t n) {
  if (plain_) {
    if (full_.size() < n) full_.conservativeResize(n);
  } else if (code_.size() < n) {
    code_.conservativeResize(n);
  }
}

void TimeColumn::ShrinkToFit() {
  if (plain_) {
    if (full_.size() != n_) full_.conservativeResize(n_);
  } else {
    if (code_.size() != n_) code_.conservativeResize(n_);
    first_.shrink_to_fit();
    step_.shrink_to_fit();
    raw_.shrink_to_fit();
    raw_times_.shrink_to_fit();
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
  if (code_.size() <= k) code_.conservativeResize(std::max<std::int64_t>(k + 1, k + k / 4));
  const std::int64_t b = k >> kBlockBits, j = k & (kBlock - 1);
  code_[k] = 0;
  if (j == 0) {
    first_.push_back(t);
    step_.push_back(0.0);
    raw_.push_back(-1);
  } else if (raw_[static_cast<std::size_t>(b)] >= 0) {
    raw_times_.push_back(t);
    ++raw_epochs_;
  } else {
    if (j == 1) step_[static_cast<std::size_t>(b)] = t - first_[static_cast<std::size_t>(b)];
    const std::int64_t d = static_cast<std::int64_t>(
        Bits(t) - Bits(Predict(first_[static_cast<std::size_t>(b)], j, step_[static_cast<std::size_t>(b)])));
    if (d >= -128 && d <= 127) {
      code_[k] = static_cast<std::int8_t>(d);
    } else if (raw_times_.size() >= (std::size_t{1} << 30)) {  // the blocks' int32 offsets
      MakePlain();
      Append(t);
      return;
    } else {
      MakeBlockRaw(b);
      raw_times_.push_back(t);
      ++raw_epochs_;
    }
  }
  ++n_;
  if (raw_epochs_ > 4096 && raw_epochs_ > n_ / 8) MakePlain();
}

double TimeColumn::Decode(std::int64_t k) const {
  const std::int64_t b = k >> kBlockBits, j = k & (kBlock - 1);
  const std::int32_t r = raw_[static_cast<std::size_t>(b)];
  if (r >= 0) return raw_times_[static_cast<std::size_t>(r + j)];
  if (j == 0) return first_[static_cast<std::size_t>(b)];
  return FromBits(Bits(Predict(first_[static_cast<std::size_t>(b)], j, step_[static_cast<std::size_t>(b)])) +
                  static_cast<std::uint64_t>(static_cast<std::int64_t>(code_[k])));
}

// Block b (the last one, epochs [b 64, n_)) keeps its times as doubles from now on.
void TimeColumn::MakeBlockRaw(std::int64_t b) {
  const std::int64_t begin = b << kBlockBits;
  const std::int32_t offset = static_cast<std::int32_t>(raw_times_.size());
  for (std::int64_t k = begin; k < n_; ++k) raw_times_.push_back(Decode(k));
  raw_[static_cast<std::size_t>(b)] = offset;
  raw_epochs_ += n_ - begin;
}

void TimeColumn::MakePlain() {
  Eigen::VectorXd full(std::max<std::int64_t>(code_.size(), n_));
  for (std::int64_t k = 0; k < n_; ++k) full[k] = Decode(k);
  code_ = decltype(code_)();
  first_ = {};
  step_ = {};
  raw_ = {};
  raw_times_ = {};
  raw_epochs_ = 0;
  full_ = std::move(full);
  plain_ = true;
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
         static_cast<std::int64_t>((first_.capacity() + step_.capacity()) * sizeof(double) +
                                   raw_.capacity() * sizeof(std::int32_t) +
                                   raw_times_.capacity() * sizeof(double));
}

}  // namespace vgyro
