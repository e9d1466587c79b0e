// Scale grids, the estimator names and the input checks of the Allan estimators (allan.h, allan_internal.h).
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "allan_internal.h"
#include "allan_simd.h"
#include "vgyro/allan/allan.h"

namespace vgyro {
namespace allan_internal {

std::string Num(std::int64_t v) { return std::to_string(v); }

Status CheckFinite(const Eigen::Ref<const Eigen::MatrixXd>& x, std::int64_t epoch_offset,
                   const std::vector<std::string>* names) {
  if (allan_simd::AllFinite(x.data(), x.outerStride(), static_cast<int>(x.rows()), x.cols())) return OkStatus();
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
    if (mm > n / 2) {  // n < 2 m without forming 2 m (which overflows for m > 2^62)
      const std::string need = mm <= INT64_MAX / 2 ? Num(2 * mm) : std::string("more than 2^63");
      return OutOfRangeError("cluster size m = " + Num(mm) + " needs at least 2 clusters, i.e. " + need +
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

}  // namespace allan_internal

using allan_internal::CheckScales;
using allan_internal::Num;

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
    errno = 0;
    const long long v = std::strtoll(t.c_str(), &end, 10);
    if (t.empty() || end == t.c_str() || *end != '\0' || v < 1 || errno == ERANGE) {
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

AllanCovarianceSet SubsetOfScales(const AllanCovarianceSet& set, const std::vector<std::int64_t>& m) {
  AllanCovarianceSet out = set;
  out.m.clear();
  out.ac.clear();
  out.count.clear();
  for (size_t k = 0; k < set.m.size(); ++k) {
    if (std::find(m.begin(), m.end(), set.m[k]) == m.end()) continue;
    out.m.push_back(set.m[k]);
    out.ac.push_back(set.ac[k]);
    if (k < set.count.size()) out.count.push_back(set.count[k]);
  }
  return out;
}

}  // namespace vgyro
