// Portable versions of the Allan engine's hot loops and the run-time dispatch between them and the AVX2 +
// FMA versions (contract: allan_simd.h; the AVX2 versions are in allan_simd_avx2.cc).
#include "allan_simd.h"

#include <vector>

#include <Eigen/Core>

namespace vgyro {
namespace allan_simd {

bool HasAvx2() {
#if VGYRO_ALLAN_AVX2
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}

namespace portable {

void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc) {
  Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>> d(D, g, b, Eigen::OuterStride<>(ldd));
  Eigen::Map<Eigen::MatrixXd, 0, Eigen::OuterStride<>> c(C, g, g, Eigen::OuterStride<>(ldc));
  if (g <= 8) {
    c.noalias() += d * d.transpose();  // few rows: the plain product beats Eigen's symmetric update
  } else {
    c.selfadjointView<Eigen::Lower>().rankUpdate(d);
  }
}

// Any non-finite value? x * 0 is 0 for finite x and NaN otherwise, so the sum is NaN exactly when one is
// there: a branch-free pass with independent accumulators (one chain would be bound by the add latency,
// not by memory).
double ZeroProbe(const double* p, std::int64_t len) {
  double acc[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  std::int64_t t = 0;
  for (; t + 8 <= len; t += 8) {
    for (int u = 0; u < 8; ++u) acc[u] += p[t + u] * 0.0;
  }
  for (; t < len; ++t) acc[0] += p[t] * 0.0;
  return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}

std::int64_t LevelStep(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
                       const double** pend, double* out, double* probe) {
  const double* prev = prev0;
  const double* pd = *pend;
  std::int64_t np = 0;
  double acc = 0.0;
  for (std::int64_t q = 0; q < n; ++q) {
    const double* c = x + q * ldx;
    if (d != nullptr) {
      double* o = d + q * g;
      for (int r = 0; r < g; ++r) o[r] = c[r] - prev[r];
    }
    if (pd != nullptr) {
      double* o = out + np * g;
      for (int r = 0; r < g; ++r) o[r] = pd[r] + c[r];
      if (probe != nullptr) {
        for (int r = 0; r < g; ++r) acc += o[r] * 0.0;
      }
      ++np;
      pd = nullptr;
    } else {
      pd = c;
    }
    prev = c;
  }
  *pend = pd;
  if (probe != nullptr) *probe += acc;
  return np;
}

std::int64_t FusedStep01(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                         const double* pend_in, double* pend_out, bool* pend_left, double* out, double* probe) {
  std::int64_t np = 0;
  std::int64_t q = 0;
  double acc = 0.0;
  if (pend_in != nullptr && n > 0) {
    for (int r = 0; r < g; ++r) {
      const double a = x[r] + x[ldx + r];
      d[r] = a - prev[r];
      out[r] = pend_in[r] + a;
      prev[r] = a;
      acc += a * 0.0;
    }
    np = 1;
    q = 1;
  }
  for (; q + 2 <= n; q += 2) {
    const double* c0 = x + 2 * q * ldx;
    const double* c1 = c0 + ldx;
    const double* c2 = c1 + ldx;
    const double* c3 = c2 + ldx;
    double* o = d + q * g;
    double* w = out + np * g;
    for (int r = 0; r < g; ++r) {
      const double a = c0[r] + c1[r], b = c2[r] + c3[r];
      o[r] = a - prev[r];
      o[g + r] = b - a;
      w[r] = a + b;
      prev[r] = b;
      acc += a * 0.0 + b * 0.0;
    }
    ++np;
  }
  *pend_left = q < n;
  if (q < n) {
    const double* c0 = x + 2 * q * ldx;
    const double* c1 = c0 + ldx;
    double* o = d + q * g;
    for (int r = 0; r < g; ++r) {
      const double a = c0[r] + c1[r];
      o[r] = a - prev[r];
      prev[r] = a;
      pend_out[r] = a;
      acc += a * 0.0;
    }
  }
  if (probe != nullptr) *probe += acc;
  return np;
}

double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b) {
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

void SecondDiffFlat(const double* a, const double* mid, const double* c, std::int64_t len, double* D) {
  for (std::int64_t t = 0; t < len; ++t) D[t] = a[t] - 2.0 * mid[t] + c[t];
}

void ColumnSums(const double* in, std::int64_t ld, int g, std::int64_t n, double* sum) {
  for (int i = 0; i < g; ++i) sum[i] = 0.0;
  for (std::int64_t k = 0; k < n; ++k) {
    const double* col = in + k * ld;
    for (int i = 0; i < g; ++i) sum[i] += col[i];
  }
}

void CenteredKahanCumsum(const double* in, std::int64_t ld, int g, std::int64_t n, const double* mu, double* out) {
  std::vector<double> sum(static_cast<size_t>(g), 0.0), comp(static_cast<size_t>(g), 0.0);
  for (std::int64_t k = 0; k < n; ++k) {
    const double* col = in + k * ld;
    double* o = out + k * g;
    for (int i = 0; i < g; ++i) {
      KahanStep(col[i] - mu[i], &sum[static_cast<size_t>(i)], &comp[static_cast<size_t>(i)]);
      o[i] = sum[static_cast<size_t>(i)];
    }
  }
}

}  // namespace portable

// ---------------------------------------------------------------------------------------------
// Dispatch.

void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc,
               PrefetchCursor* pf) {
  if (b <= 0) return;
#if VGYRO_ALLAN_AVX2
  PrefetchCursor none;
  if (HasAvx2()) return avx2::SyrkLower(D, ldd, g, b, C, ldc, pf != nullptr ? pf : &none);
#endif
  (void)pf;
  portable::SyrkLower(D, ldd, g, b, C, ldc);
}

void SumSquaresRows(const double* D, std::int64_t ldd, int g, std::int64_t b, double* diag) {
  for (std::int64_t k = 0; k < b; ++k) {
    const double* p = D + k * ldd;
    for (int i = 0; i < g; ++i) diag[i] += p[i] * p[i];
  }
}

double ZeroProbe(const double* p, std::int64_t len) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) return avx2::ZeroProbe(p, len);
#endif
  return portable::ZeroProbe(p, len);
}

bool AllFinite(const double* x, std::int64_t ld, int g, std::int64_t n) {
  if (ld == g) return ZeroProbe(x, static_cast<std::int64_t>(g) * n) == 0.0;
  double acc = 0.0;
  for (std::int64_t k = 0; k < n; ++k) acc += ZeroProbe(x + k * ld, g);
  return acc == 0.0;
}

std::int64_t LevelStep(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
                       const double** pend, double* out, double* probe) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) return avx2::LevelStep(x, ldx, g, n, prev0, d, pend, out, probe);
#endif
  return portable::LevelStep(x, ldx, g, n, prev0, d, pend, out, probe);
}

std::int64_t FusedStep01(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                         const double* pend_in, double* pend_out, bool* pend_left, double* out, double* probe) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) return avx2::FusedStep01(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe);
#endif
  return portable::FusedStep01(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe);
}

double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) return avx2::SecondDiffSumSq(s, m, k0, b);
#endif
  return portable::SecondDiffSumSq(s, m, k0, b);
}

void SecondDiffBlock(const double* s, std::int64_t lds, int g, std::int64_t m, std::int64_t k0, std::int64_t b,
                     double* D) {
  if (lds == g) {
    // Contiguous columns: one flat elementwise loop.
    const double* c = s + k0 * g;
    const double* mid = c + m * g;
    const double* a = c + 2 * m * g;
    const std::int64_t len = static_cast<std::int64_t>(g) * b;
#if VGYRO_ALLAN_AVX2
    if (HasAvx2()) return avx2::SecondDiffFlat(a, mid, c, len, D);
#endif
    return portable::SecondDiffFlat(a, mid, c, len, D);
  }
  for (std::int64_t q = 0; q < b; ++q) {
    const double* c = s + (k0 + q) * lds;
    const double* mid = c + m * lds;
    const double* a = c + 2 * m * lds;
    double* o = D + q * g;
    for (int i = 0; i < g; ++i) o[i] = a[i] - 2.0 * mid[i] + c[i];
  }
}

void ColumnSums(const double* in, std::int64_t ld, int g, std::int64_t n, double* sum) {
#if VGYRO_ALLAN_AVX2
  if (g <= 8 && HasAvx2()) return avx2::ColumnSums(in, ld, g, n, sum);
#endif
  portable::ColumnSums(in, ld, g, n, sum);
}

void CenteredKahanCumsum(const double* in, std::int64_t ld, int g, std::int64_t n, const double* mu, double* out) {
#if VGYRO_ALLAN_AVX2
  if (g <= 8 && HasAvx2()) return avx2::CenteredKahanCumsum(in, ld, g, n, mu, out);
#endif
  portable::CenteredKahanCumsum(in, ld, g, n, mu, out);
}

}  // namespace allan_simd
}  // namespace vgyro
