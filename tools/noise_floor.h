// The static detector's noise floors without its channels x windows array of variances (tools/segments.cc).
#ifndef VGYRO_TOOLS_NOISE_FLOOR_H_
#define VGYRO_TOOLS_NOISE_FLOOR_H_

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace vgyro::tools {

// The noise floors of the static detector: for each channel i, the 25 % quantile of its W window variances
// (the element of rank r = floor(0.25 W), as nth_element over all of them selects it) or, where that is not
// positive, the smallest positive variance (1e-300 if none), without the channels x W array of variances. The
// variances are fed window by window; each keeps a 16-bit key, the top 16 bits of the double (sign, exponent
// and 4 mantissa bits: for doubles >= +0 an order-preserving truncation), 2 bytes instead of 8. The key of rank r
// is found by counting; the element of rank r is then among the windows with that key, whose exact variances are
// computed again (Recompute: the same Stats call, the same numbers) and selected by nth_element. The order
// statistic is one value, however it is found: the floors are bit-identical to the quantile over the whole
// array. A NaN or a negative variance (neither occurs for finite samples) clears exact(): the caller then
// computes the whole array.
class FloorSelector {
 public:
  FloorSelector(int channels, size_t windows)
      : n_(channels), W_(windows), keys_(static_cast<size_t>(channels) * windows),
        min_positive_(static_cast<size_t>(channels), std::numeric_limits<double>::infinity()) {}
  void Add(size_t k, const Eigen::VectorXd& v) {
    for (int i = 0; i < n_; ++i) {
      const double x = v(i);
      std::uint64_t bits;
      std::memcpy(&bits, &x, sizeof bits);
      if (std::isnan(x) || (bits >> 63) != 0) exact_ = false;
      keys_[static_cast<size_t>(i) * W_ + k] = static_cast<std::uint16_t>(bits >> 48);
      if (x > 0.0) min_positive_[static_cast<size_t>(i)] = std::min(min_positive_[static_cast<size_t>(i)], x);
    }
  }
  bool exact() const { return exact_; }
  // recompute(k) -> the variances of window k (all channels), as fed to Add. At most one more pass over the
  // windows, over those whose key is some channel's key of rank k (typically a few % of them).
  template <typename Recompute>
  Eigen::VectorXd Floors(const Recompute& recompute) {
    Eigen::VectorXd floor(n_);
    if (W_ == 0) return Eigen::VectorXd::Zero(n_);
    const size_t rank = std::min(W_ - 1, static_cast<size_t>(0.25 * static_cast<double>(W_)));
    std::vector<std::uint16_t> key(static_cast<size_t>(n_));
    std::vector<size_t> below(static_cast<size_t>(n_));  // windows with a smaller key
    std::vector<std::uint32_t> count(65536);
    for (int i = 0; i < n_; ++i) {
      std::fill(count.begin(), count.end(), 0u);
      const std::uint16_t* row = keys_.data() + static_cast<size_t>(i) * W_;
      for (size_t k = 0; k < W_; ++k) ++count[row[k]];
      size_t seen = 0, b = 0;
      while (seen + count[b] <= rank) seen += count[b++];
      key[static_cast<size_t>(i)] = static_cast<std::uint16_t>(b);
      below[static_cast<size_t>(i)] = seen;
    }
    std::vector<std::vector<double>> cand(static_cast<size_t>(n_));
    for (size_t k = 0; k < W_; ++k) {
      bool any = false;
      for (int i = 0; i < n_ && !any; ++i) any = keys_[static_cast<size_t>(i) * W_ + k] == key[static_cast<size_t>(i)];
      if (!any) continue;
      const Eigen::VectorXd v = recompute(k);
      for (int i = 0; i < n_; ++i) {
        const size_t c = static_cast<size_t>(i);
        if (keys_[c * W_ + k] == key[c]) cand[c].push_back(v(i));
      }
    }
    for (int i = 0; i < n_; ++i) {
      std::vector<double>& c = cand[static_cast<size_t>(i)];
      const size_t r = rank - below[static_cast<size_t>(i)];
      std::nth_element(c.begin(), c.begin() + static_cast<std::ptrdiff_t>(r), c.end());
      double q = c[r];
      if (!(q > 0.0)) {  // quantized, mostly constant output: the smallest positive variance
        q = min_positive_[static_cast<size_t>(i)];
        if (!std::isfinite(q)) q = 1e-300;
      }
      floor(i) = q;
    }
    return floor;
  }

 private:
  int n_;
  size_t W_;
  std::vector<std::uint16_t> keys_;  // channel-major: W keys of channel 0, then channel 1, ...
  std::vector<double> min_positive_;
  bool exact_ = true;
};

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_NOISE_FLOOR_H_
