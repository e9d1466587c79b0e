// AVX2 + FMA versions of the Allan engine's hot loops (contract: allan_simd.h). The only file of vgyro::allan
// compiled with -mavx2 -mfma (allan/CMakeLists.txt, x86-64 with GCC or Clang); the library otherwise targets
// the baseline ISA and calls these only when the CPU has AVX2 and FMA (allan_simd::HasAvx2()). No Eigen and
// no inline code from other headers is compiled here (allan_simd.h explains why); everything but the entry
// points of namespace avx2 has internal linkage.
#include "allan_simd.h"

#if VGYRO_ALLAN_AVX2
#if !defined(__AVX2__) || !defined(__FMA__)
#error "allan_simd_avx2.cc must be compiled with -mavx2 -mfma (see allan/CMakeLists.txt)"
#endif

#include <immintrin.h>

#include <cstdint>

namespace vgyro {
namespace allan_simd {
namespace {

// The rank update prefetches the next input block, a line every (kPrefetchMask + 1)-th step of its loop: a
// line per step costs the kernel more than the pass over the block gains (measured). Tuning constants (no
// effect on the result): the mask, the hint (T0/T1/T2/NTA measured alike on Zen 3: all fill L1, and those
// fills, not the instructions, are what the kernel pays) and the step (bytes between prefetches; a line in
// 2 or more leaves gaps the hardware prefetcher does not fill in time, measured slower).
constexpr std::int64_t kPrefetchMask = 1;
constexpr std::int64_t kPrefetchStepBytes = 64;
constexpr auto kPrefetchHint = _MM_HINT_T1;

// Register tiles of C: rows r0 .. r0 + 4R - 1 by columns j0 .. j0 + 3, over all b columns of D, with the
// R x 4 accumulators in named registers (R = 3: 12 of the 16 ymm registers; GCC keeps arrays of
// vectors indexed in loops on the stack). Columns past g read D's padding/slack and land in C's padding.
// With a single row vector the 4 FMA chains would be latency-bound, so even and odd k go to two sets.
#define VGYRO_SYRK_LOAD(c, r) _mm256_loadu_pd(C + (j0 + (c)) * ldc + r0 + 4 * (r))
#define VGYRO_SYRK_STORE(c, r, v) _mm256_storeu_pd(C + (j0 + (c)) * ldc + r0 + 4 * (r), (v))

void SyrkTile3Avx2(const double* D, std::int64_t ldd, std::int64_t b, int r0,
                    int j0, double* C, std::int64_t ldc, PrefetchCursor* pf) {
  const char* q = pf->next;
  const char* const q_end = pf->end;
  __m256d a00 = VGYRO_SYRK_LOAD(0, 0), a10 = VGYRO_SYRK_LOAD(0, 1), a20 = VGYRO_SYRK_LOAD(0, 2);
  __m256d a01 = VGYRO_SYRK_LOAD(1, 0), a11 = VGYRO_SYRK_LOAD(1, 1), a21 = VGYRO_SYRK_LOAD(1, 2);
  __m256d a02 = VGYRO_SYRK_LOAD(2, 0), a12 = VGYRO_SYRK_LOAD(2, 1), a22 = VGYRO_SYRK_LOAD(2, 2);
  __m256d a03 = VGYRO_SYRK_LOAD(3, 0), a13 = VGYRO_SYRK_LOAD(3, 1), a23 = VGYRO_SYRK_LOAD(3, 2);
  const double* p = D;
  for (std::int64_t k = 0; k < b; ++k, p += ldd) {
    if (q < q_end && (k & kPrefetchMask) == 0) {
      _mm_prefetch(q, kPrefetchHint);
      q += kPrefetchStepBytes;
    }
    const __m256d v0 = _mm256_loadu_pd(p + r0), v1 = _mm256_loadu_pd(p + r0 + 4), v2 = _mm256_loadu_pd(p + r0 + 8);
    __m256d x = _mm256_broadcast_sd(p + j0);
    a00 = _mm256_fmadd_pd(v0, x, a00);
    a10 = _mm256_fmadd_pd(v1, x, a10);
    a20 = _mm256_fmadd_pd(v2, x, a20);
    x = _mm256_broadcast_sd(p + j0 + 1);
    a01 = _mm256_fmadd_pd(v0, x, a01);
    a11 = _mm256_fmadd_pd(v1, x, a11);
    a21 = _mm256_fmadd_pd(v2, x, a21);
    x = _mm256_broadcast_sd(p + j0 + 2);
    a02 = _mm256_fmadd_pd(v0, x, a02);
    a12 = _mm256_fmadd_pd(v1, x, a12);
    a22 = _mm256_fmadd_pd(v2, x, a22);
    x = _mm256_broadcast_sd(p + j0 + 3);
    a03 = _mm256_fmadd_pd(v0, x, a03);
    a13 = _mm256_fmadd_pd(v1, x, a13);
    a23 = _mm256_fmadd_pd(v2, x, a23);
  }
  VGYRO_SYRK_STORE(0, 0, a00); VGYRO_SYRK_STORE(0, 1, a10); VGYRO_SYRK_STORE(0, 2, a20);
  VGYRO_SYRK_STORE(1, 0, a01); VGYRO_SYRK_STORE(1, 1, a11); VGYRO_SYRK_STORE(1, 2, a21);
  VGYRO_SYRK_STORE(2, 0, a02); VGYRO_SYRK_STORE(2, 1, a12); VGYRO_SYRK_STORE(2, 2, a22);
  VGYRO_SYRK_STORE(3, 0, a03); VGYRO_SYRK_STORE(3, 1, a13); VGYRO_SYRK_STORE(3, 2, a23);
  pf->next = q;
}

void SyrkTile2Avx2(const double* D, std::int64_t ldd, std::int64_t b, int r0,
                    int j0, double* C, std::int64_t ldc, PrefetchCursor* pf) {
  const char* q = pf->next;
  const char* const q_end = pf->end;
  __m256d a00 = VGYRO_SYRK_LOAD(0, 0), a10 = VGYRO_SYRK_LOAD(0, 1);
  __m256d a01 = VGYRO_SYRK_LOAD(1, 0), a11 = VGYRO_SYRK_LOAD(1, 1);
  __m256d a02 = VGYRO_SYRK_LOAD(2, 0), a12 = VGYRO_SYRK_LOAD(2, 1);
  __m256d a03 = VGYRO_SYRK_LOAD(3, 0), a13 = VGYRO_SYRK_LOAD(3, 1);
  const double* p = D;
  for (std::int64_t k = 0; k < b; ++k, p += ldd) {
    if (q < q_end && (k & kPrefetchMask) == 0) {
      _mm_prefetch(q, kPrefetchHint);
      q += kPrefetchStepBytes;
    }
    const __m256d v0 = _mm256_loadu_pd(p + r0), v1 = _mm256_loadu_pd(p + r0 + 4);
    __m256d x = _mm256_broadcast_sd(p + j0);
    a00 = _mm256_fmadd_pd(v0, x, a00);
    a10 = _mm256_fmadd_pd(v1, x, a10);
    x = _mm256_broadcast_sd(p + j0 + 1);
    a01 = _mm256_fmadd_pd(v0, x, a01);
    a11 = _mm256_fmadd_pd(v1, x, a11);
    x = _mm256_broadcast_sd(p + j0 + 2);
    a02 = _mm256_fmadd_pd(v0, x, a02);
    a12 = _mm256_fmadd_pd(v1, x, a12);
    x = _mm256_broadcast_sd(p + j0 + 3);
    a03 = _mm256_fmadd_pd(v0, x, a03);
    a13 = _mm256_fmadd_pd(v1, x, a13);
  }
  VGYRO_SYRK_STORE(0, 0, a00); VGYRO_SYRK_STORE(0, 1, a10);
  VGYRO_SYRK_STORE(1, 0, a01); VGYRO_SYRK_STORE(1, 1, a11);
  VGYRO_SYRK_STORE(2, 0, a02); VGYRO_SYRK_STORE(2, 1, a12);
  VGYRO_SYRK_STORE(3, 0, a03); VGYRO_SYRK_STORE(3, 1, a13);
  pf->next = q;
}

void SyrkTile1Avx2(const double* D, std::int64_t ldd, std::int64_t b, int r0,
                    int j0, double* C, std::int64_t ldc) {
  __m256d a0 = VGYRO_SYRK_LOAD(0, 0), a1 = VGYRO_SYRK_LOAD(1, 0), a2 = VGYRO_SYRK_LOAD(2, 0),
          a3 = VGYRO_SYRK_LOAD(3, 0);
  __m256d e0 = _mm256_setzero_pd(), e1 = e0, e2 = e0, e3 = e0;  // odd k
  const double* p = D;
  std::int64_t k = 0;
  for (; k + 2 <= b; k += 2, p += 2 * ldd) {
    const __m256d v = _mm256_loadu_pd(p + r0), w = _mm256_loadu_pd(p + ldd + r0);
    a0 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0), a0);
    a1 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0 + 1), a1);
    a2 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0 + 2), a2);
    a3 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0 + 3), a3);
    e0 = _mm256_fmadd_pd(w, _mm256_broadcast_sd(p + ldd + j0), e0);
    e1 = _mm256_fmadd_pd(w, _mm256_broadcast_sd(p + ldd + j0 + 1), e1);
    e2 = _mm256_fmadd_pd(w, _mm256_broadcast_sd(p + ldd + j0 + 2), e2);
    e3 = _mm256_fmadd_pd(w, _mm256_broadcast_sd(p + ldd + j0 + 3), e3);
  }
  if (k < b) {
    const __m256d v = _mm256_loadu_pd(p + r0);
    a0 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0), a0);
    a1 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0 + 1), a1);
    a2 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0 + 2), a2);
    a3 = _mm256_fmadd_pd(v, _mm256_broadcast_sd(p + j0 + 3), a3);
  }
  VGYRO_SYRK_STORE(0, 0, _mm256_add_pd(a0, e0));
  VGYRO_SYRK_STORE(1, 0, _mm256_add_pd(a1, e1));
  VGYRO_SYRK_STORE(2, 0, _mm256_add_pd(a2, e2));
  VGYRO_SYRK_STORE(3, 0, _mm256_add_pd(a3, e3));
}
#undef VGYRO_SYRK_LOAD
#undef VGYRO_SYRK_STORE

// Lower triangle in column panels of 4; each panel's rows (from the diagonal down, whole 4-row vectors)
// in tiles of 3 or 2 vectors (7 = 3+2+2, 6 = 3+3, 5 = 3+2, 4 = 2+2), a single vector only when the
// panel has one. Each tile is one pass over the block of D (the block stays in L1/L2).
void SyrkLowerImpl(const double* D, std::int64_t ldd, int g, std::int64_t b,
                    double* C, std::int64_t ldc, PrefetchCursor* pf) {
  const int gp = PadRows(g);
  for (int j0 = 0; j0 < g; j0 += 4) {
    int rv = (gp - j0) / 4;
    int r0 = j0;
    while (rv > 0) {
      const int R = rv == 1 ? 1 : (rv == 2 || rv == 4) ? 2 : 3;
      if (R == 3) {
        SyrkTile3Avx2(D, ldd, b, r0, j0, C, ldc, pf);
      } else if (R == 2) {
        SyrkTile2Avx2(D, ldd, b, r0, j0, C, ldc, pf);
      } else {
        SyrkTile1Avx2(D, ldd, b, r0, j0, C, ldc);
      }
      r0 += 4 * R;
      rv -= R;
    }
  }
}

double ZeroProbeImpl(const double* p, std::int64_t len) {
  const __m256d zero = _mm256_setzero_pd();
  __m256d a0 = zero, a1 = zero, a2 = zero, a3 = zero;
  std::int64_t t = 0;
  for (; t + 16 <= len; t += 16) {
    a0 = _mm256_fmadd_pd(_mm256_loadu_pd(p + t), zero, a0);
    a1 = _mm256_fmadd_pd(_mm256_loadu_pd(p + t + 4), zero, a1);
    a2 = _mm256_fmadd_pd(_mm256_loadu_pd(p + t + 8), zero, a2);
    a3 = _mm256_fmadd_pd(_mm256_loadu_pd(p + t + 12), zero, a3);
  }
  alignas(32) double lanes[4];
  _mm256_store_pd(lanes, _mm256_add_pd(_mm256_add_pd(a0, a1), _mm256_add_pd(a2, a3)));
  double total = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
  for (; t < len; ++t) total += p[t] * 0.0;
  return total;
}

// The AVX2 probe ORs the bit patterns of v * 0 (each lane +-0 or a NaN): the OR of +-0 is +-0 and a NaN
// stays a NaN, so the lanes' sum is 0 exactly when the generic version's sum is. An OR has one cycle of
// latency (an accumulating FMA chain had four and bound the whole pass); two accumulators, and none at all
// when the caller does not probe (kProbe = false).
inline void DiffColAvx2(const double* c, const double* p, int g, double* o) {
  int r = 0;
  for (; r + 4 <= g; r += 4) _mm256_storeu_pd(o + r, _mm256_sub_pd(_mm256_loadu_pd(c + r), _mm256_loadu_pd(p + r)));
  for (; r < g; ++r) o[r] = c[r] - p[r];
}
template <bool kProbe>
inline void PairColAvx2(const double* a, const double* b, int g, double* o,
                        __m256d* acc, double* acc_s) {
  int r = 0;
  for (; r + 4 <= g; r += 4) {
    const __m256d v = _mm256_add_pd(_mm256_loadu_pd(a + r), _mm256_loadu_pd(b + r));
    _mm256_storeu_pd(o + r, v);
    if (kProbe) *acc = _mm256_or_pd(*acc, _mm256_mul_pd(v, _mm256_setzero_pd()));
  }
  for (; r < g; ++r) {
    o[r] = a[r] + b[r];
    if (kProbe) *acc_s += o[r] * 0.0;
  }
}
// Rows in whole 4-wide vectors (two at a time), the last g % 4 rows scalar. Pairs are processed two
// columns at a time once the carried-in column is consumed (no branch per column).
template <bool kDiff, bool kProbe>
std::int64_t LevelStepImpl(const double* x, std::int64_t ldx, int g,
                            std::int64_t n, const double* prev0, double* d,
                            const double** pend, double* out, double* probe) {
  const int gv = g & ~3;
  const int gv2 = g & ~7;
  const __m256d zero = _mm256_setzero_pd();
  __m256d acc = zero, acc2 = zero;
  double acc_s = 0.0;
  std::int64_t np = 0;
  std::int64_t q = 0;
  const double* prev = prev0;
  if (*pend != nullptr && n > 0) {
    if (kDiff) DiffColAvx2(x, prev, g, d);
    PairColAvx2<kProbe>(*pend, x, g, out, &acc, &acc_s);
    np = 1;
    prev = x;
    q = 1;
  }
  for (; q + 2 <= n; q += 2) {
    const double* c0 = x + q * ldx;
    const double* c1 = c0 + ldx;
    double* s = out + np * g;
    double* o = kDiff ? d + q * g : nullptr;
    int r = 0;
    for (; r < gv2; r += 8) {
      const __m256d u0 = _mm256_loadu_pd(c0 + r), u1 = _mm256_loadu_pd(c1 + r);
      const __m256d w0 = _mm256_loadu_pd(c0 + r + 4), w1 = _mm256_loadu_pd(c1 + r + 4);
      if (kDiff) {
        _mm256_storeu_pd(o + r, _mm256_sub_pd(u0, _mm256_loadu_pd(prev + r)));
        _mm256_storeu_pd(o + r + 4, _mm256_sub_pd(w0, _mm256_loadu_pd(prev + r + 4)));
        _mm256_storeu_pd(o + g + r, _mm256_sub_pd(u1, u0));
        _mm256_storeu_pd(o + g + r + 4, _mm256_sub_pd(w1, w0));
      }
      const __m256d su = _mm256_add_pd(u0, u1), sw = _mm256_add_pd(w0, w1);
      _mm256_storeu_pd(s + r, su);
      _mm256_storeu_pd(s + r + 4, sw);
      if (kProbe) {
        acc = _mm256_or_pd(acc, _mm256_mul_pd(su, zero));
        acc2 = _mm256_or_pd(acc2, _mm256_mul_pd(sw, zero));
      }
    }
    for (; r < gv; r += 4) {
      const __m256d u0 = _mm256_loadu_pd(c0 + r), u1 = _mm256_loadu_pd(c1 + r);
      if (kDiff) {
        _mm256_storeu_pd(o + r, _mm256_sub_pd(u0, _mm256_loadu_pd(prev + r)));
        _mm256_storeu_pd(o + g + r, _mm256_sub_pd(u1, u0));
      }
      const __m256d su = _mm256_add_pd(u0, u1);
      _mm256_storeu_pd(s + r, su);
      if (kProbe) acc = _mm256_or_pd(acc, _mm256_mul_pd(su, zero));
    }
    for (; r < g; ++r) {
      if (kDiff) {
        o[r] = c0[r] - prev[r];
        o[g + r] = c1[r] - c0[r];
      }
      s[r] = c0[r] + c1[r];
      if (kProbe) acc_s += s[r] * 0.0;
    }
    ++np;
    prev = c1;
  }
  const double* pd = nullptr;
  if (q < n) {
    const double* c = x + q * ldx;
    if (kDiff) DiffColAvx2(c, prev, g, d + q * g);
    pd = c;
  }
  *pend = pd;
  if (kProbe) {
    alignas(32) double lanes[4];
    _mm256_store_pd(lanes, _mm256_or_pd(acc, acc2));
    *probe += ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + acc_s;
  }
  return np;
}

template <bool kProbe>
std::int64_t FusedStep01Impl(const double* x, std::int64_t ldx, int g,
                              std::int64_t n, double* prev, double* d,
                              const double* pend_in, double* pend_out,
                              bool* pend_left, double* out, double* probe) {
  const int gv = g & ~3;
  const __m256d zero = _mm256_setzero_pd();
  __m256d acc = zero, acc2 = zero;
  double acc_s = 0.0;
  std::int64_t np = 0;
  std::int64_t q = 0;
  if (pend_in != nullptr && n > 0) {
    int r = 0;
    for (; r < gv; r += 4) {
      const __m256d a = _mm256_add_pd(_mm256_loadu_pd(x + r), _mm256_loadu_pd(x + ldx + r));
      _mm256_storeu_pd(d + r, _mm256_sub_pd(a, _mm256_loadu_pd(prev + r)));
      _mm256_storeu_pd(out + r, _mm256_add_pd(_mm256_loadu_pd(pend_in + r), a));
      _mm256_storeu_pd(prev + r, a);
      if (kProbe) acc = _mm256_or_pd(acc, _mm256_mul_pd(a, zero));
    }
    for (; r < g; ++r) {
      const double a = x[r] + x[ldx + r];
      d[r] = a - prev[r];
      out[r] = pend_in[r] + a;
      prev[r] = a;
      if (kProbe) acc_s += a * 0.0;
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
    int r = 0;
    for (; r < gv; r += 4) {
      const __m256d a = _mm256_add_pd(_mm256_loadu_pd(c0 + r), _mm256_loadu_pd(c1 + r));
      const __m256d b = _mm256_add_pd(_mm256_loadu_pd(c2 + r), _mm256_loadu_pd(c3 + r));
      _mm256_storeu_pd(o + r, _mm256_sub_pd(a, _mm256_loadu_pd(prev + r)));
      _mm256_storeu_pd(o + g + r, _mm256_sub_pd(b, a));
      _mm256_storeu_pd(w + r, _mm256_add_pd(a, b));
      _mm256_storeu_pd(prev + r, b);
      if (kProbe) {
        acc = _mm256_or_pd(acc, _mm256_mul_pd(a, zero));
        acc2 = _mm256_or_pd(acc2, _mm256_mul_pd(b, zero));
      }
    }
    for (; r < g; ++r) {
      const double a = c0[r] + c1[r], b = c2[r] + c3[r];
      o[r] = a - prev[r];
      o[g + r] = b - a;
      w[r] = a + b;
      prev[r] = b;
      if (kProbe) acc_s += a * 0.0 + b * 0.0;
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
      if (kProbe) acc_s += a * 0.0;
    }
  }
  if (kProbe) {
    alignas(32) double lanes[4];
    _mm256_store_pd(lanes, _mm256_or_pd(acc, acc2));
    *probe += ((lanes[0] + lanes[1]) + (lanes[2] + lanes[3])) + acc_s;
  }
  return np;
}

double SecondDiffSumSqImpl(const double* s, std::int64_t m, std::int64_t k0,
                             std::int64_t b) {
  __m256d acc[4] = {_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd()};
  const __m256d two = _mm256_set1_pd(2.0);
  std::int64_t k = k0;
  const std::int64_t end = k0 + b;
  for (; k + 16 <= end; k += 16) {
    for (int u = 0; u < 4; ++u) {
      const double* p = s + k + 4 * u;
      const __m256d outer = _mm256_add_pd(_mm256_loadu_pd(p + 2 * m), _mm256_loadu_pd(p));
      const __m256d d = _mm256_fnmadd_pd(two, _mm256_loadu_pd(p + m), outer);  // (a + c) - 2 b
      acc[u] = _mm256_fmadd_pd(d, d, acc[u]);
    }
  }
  const __m256d t = _mm256_add_pd(_mm256_add_pd(acc[0], acc[1]), _mm256_add_pd(acc[2], acc[3]));
  alignas(32) double lanes[4];
  _mm256_store_pd(lanes, t);
  double total = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
  if (k < end) total += portable::SecondDiffSumSq(s, m, k, end - k);
  return total;
}

// D[t] = (a[t] + c[t]) - 2 mid[t], t < len.
void SecondDiffFlatImpl(const double* a, const double* mid, const double* c,
                         std::int64_t len, double* D) {
  const __m256d two = _mm256_set1_pd(2.0);
  std::int64_t t = 0;
  for (; t + 8 <= len; t += 8) {
    const __m256d o0 = _mm256_add_pd(_mm256_loadu_pd(a + t), _mm256_loadu_pd(c + t));
    const __m256d o1 = _mm256_add_pd(_mm256_loadu_pd(a + t + 4), _mm256_loadu_pd(c + t + 4));
    _mm256_storeu_pd(D + t, _mm256_fnmadd_pd(two, _mm256_loadu_pd(mid + t), o0));
    _mm256_storeu_pd(D + t + 4, _mm256_fnmadd_pd(two, _mm256_loadu_pd(mid + t + 4), o1));
  }
  for (; t < len; ++t) D[t] = __builtin_fma(-2.0, mid[t], a[t] + c[t]);  // std::fma, without <cmath>
}

// 2 <= g <= 8 gyros: the column as two 4-wide vectors (masked past g). Vector adds round exactly like the
// scalar ones, so the Kahan cumulative sum gives the portable version's bits; the column sum adds even and
// odd epochs separately (two chains), so it may differ from the portable one in the last bits.
void ColumnMasks(int g, __m256i* lo, __m256i* hi) {
  alignas(32) long long m[8];
  for (int i = 0; i < 8; ++i) m[i] = i < g ? -1 : 0;
  *lo = _mm256_load_si256(reinterpret_cast<const __m256i*>(m));
  *hi = _mm256_load_si256(reinterpret_cast<const __m256i*>(m + 4));
}

void ColumnSumsImpl(const double* in, std::int64_t ld, int g, std::int64_t n,
                    double* sum) {
  __m256i lo, hi;
  ColumnMasks(g, &lo, &hi);
  __m256d a0 = _mm256_setzero_pd(), a1 = a0, b0 = a0, b1 = a0;
  std::int64_t k = 0;
  for (; k + 2 <= n; k += 2) {
    const double* c0 = in + k * ld;
    const double* c1 = c0 + ld;
    a0 = _mm256_add_pd(a0, _mm256_maskload_pd(c0, lo));
    b0 = _mm256_add_pd(b0, _mm256_maskload_pd(c0 + 4, hi));
    a1 = _mm256_add_pd(a1, _mm256_maskload_pd(c1, lo));
    b1 = _mm256_add_pd(b1, _mm256_maskload_pd(c1 + 4, hi));
  }
  if (k < n) {
    a0 = _mm256_add_pd(a0, _mm256_maskload_pd(in + k * ld, lo));
    b0 = _mm256_add_pd(b0, _mm256_maskload_pd(in + k * ld + 4, hi));
  }
  alignas(32) double t[8];
  _mm256_store_pd(t, _mm256_add_pd(a0, a1));
  _mm256_store_pd(t + 4, _mm256_add_pd(b0, b1));
  for (int i = 0; i < g; ++i) sum[i] = t[i];
}

void CenteredKahanCumsumImpl(const double* in, std::int64_t ld, int g, std::int64_t n,
                      const double* mu, double* out) {
  __m256i lo, hi;
  ColumnMasks(g, &lo, &hi);
  const __m256d mlo = _mm256_maskload_pd(mu, lo), mhi = _mm256_maskload_pd(mu + 4, hi);
  __m256d slo = _mm256_setzero_pd(), clo = slo, shi = slo, chi = slo;
  for (std::int64_t k = 0; k < n; ++k) {
    const double* col = in + k * ld;
    double* o = out + k * g;
    const __m256d xlo = _mm256_sub_pd(_mm256_sub_pd(_mm256_maskload_pd(col, lo), mlo), clo);
    const __m256d tlo = _mm256_add_pd(slo, xlo);
    clo = _mm256_sub_pd(_mm256_sub_pd(tlo, slo), xlo);
    slo = tlo;
    _mm256_maskstore_pd(o, lo, slo);
    if (g > 4) {
      const __m256d xhi = _mm256_sub_pd(_mm256_sub_pd(_mm256_maskload_pd(col + 4, hi), mhi), chi);
      const __m256d thi = _mm256_add_pd(shi, xhi);
      chi = _mm256_sub_pd(_mm256_sub_pd(thi, shi), xhi);
      shi = thi;
      _mm256_maskstore_pd(o + 4, hi, shi);
    }
  }
}

}  // namespace

namespace avx2 {

void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc,
               PrefetchCursor* pf) {
  SyrkLowerImpl(D, ldd, g, b, C, ldc, pf);
}

double ZeroProbe(const double* p, std::int64_t len) { return ZeroProbeImpl(p, len); }

std::int64_t LevelStep(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
                       const double** pend, double* out, double* probe) {
  if (d != nullptr) {
    return probe != nullptr ? LevelStepImpl<true, true>(x, ldx, g, n, prev0, d, pend, out, probe)
                            : LevelStepImpl<true, false>(x, ldx, g, n, prev0, d, pend, out, probe);
  }
  return probe != nullptr ? LevelStepImpl<false, true>(x, ldx, g, n, prev0, d, pend, out, probe)
                          : LevelStepImpl<false, false>(x, ldx, g, n, prev0, d, pend, out, probe);
}

std::int64_t FusedStep01(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                         const double* pend_in, double* pend_out, bool* pend_left, double* out, double* probe) {
  return probe != nullptr ? FusedStep01Impl<true>(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe)
                          : FusedStep01Impl<false>(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe);
}

double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b) {
  return SecondDiffSumSqImpl(s, m, k0, b);
}

void SecondDiffFlat(const double* a, const double* mid, const double* c, std::int64_t len, double* D) {
  SecondDiffFlatImpl(a, mid, c, len, D);
}

void ColumnSums(const double* in, std::int64_t ld, int g, std::int64_t n, double* sum) {
  ColumnSumsImpl(in, ld, g, n, sum);
}

void CenteredKahanCumsum(const double* in, std::int64_t ld, int g, std::int64_t n, const double* mu, double* out) {
  CenteredKahanCumsumImpl(in, ld, g, n, mu, out);
}

}  // namespace avx2
}  // namespace allan_simd
}  // namespace vgyro

#endif  // VGYRO_ALLAN_AVX2
