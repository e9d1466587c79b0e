// Allan variance / covariance estimators (MATH.md §2). Kernels and bounds are in allan_kernels.cc.
#include "vgyro/allan/allan.h"

#include <algorithm>
#include <cerrno>
#include <cctype>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <vector>

#if defined(__x86_64__) && defined(__GNUC__) && !defined(VGYRO_ALLAN_NO_AVX2)
#include <immintrin.h>
#endif
#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace vgyro {
namespace {

// Columns per block: bounds scratch memory and keeps a block of every stream in cache.
constexpr Eigen::Index kBlock = 4096;
// Fully overlapping, one gyro: epochs per block. Large blocks let the windows of neighbouring scales
// (s[k0 + m ..], s[k0 + 2m ..]) overlap in cache, so log-spaced grids do not stream the record
// three times per scale from memory.
constexpr Eigen::Index kOverlapBlock1 = 65536;
// Several gyros, fully overlapping: epochs per block, all scales in each block (the windows
// s[k0 + m ..], s[k0 + 2m ..] of neighbouring scales coincide, e.g. 2 m_j = m_{j+1} on octaves).
constexpr Eigen::Index kOverlapBlockG = 512;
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

std::string Num(std::int64_t v) { return std::to_string(v); }

// ---------------------------------------------------------------------------------------------
// Kernels. On x86-64 with GCC/Clang the hot loops have an AVX2 + FMA version selected at run time
// (__builtin_cpu_supports); the library itself is built for the baseline ISA. Only this translation
// unit's own functions carry target("avx2,fma") (no Eigen code is compiled for AVX2, so no template
// instantiation with AVX2 instructions can leak into generic code through the linker).
// Define VGYRO_ALLAN_NO_AVX2 to build only the portable versions (used to test them on AVX2 machines).
#if defined(__x86_64__) && defined(__GNUC__) && !defined(VGYRO_ALLAN_NO_AVX2)
#define VGYRO_ALLAN_AVX2 1
bool HasAvx2() {
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
}
#else
#define VGYRO_ALLAN_AVX2 0
#endif

// Rows padded to a multiple of the 4-wide vector.
int PadRows(int g) { return (g + 3) & ~3; }

// The kernel prefetches the next input block, a line every (kPrefetchMask + 1)-th step of its loop: a line
// per step costs the kernel more than the pass over the block gains (measured). Tuning constants (no
// effect on the result): the mask, the hint (T0/T1/T2/NTA measured alike on Zen 3: all fill L1, and those
// fills, not the instructions, are what the kernel pays) and the step (bytes between prefetches; a line in
// 2 or more leaves gaps the hardware prefetcher does not fill in time, measured slower).
constexpr std::int64_t kPrefetchMask = 1;
constexpr std::int64_t kPrefetchStepBytes = 64;
#if VGYRO_ALLAN_AVX2
constexpr auto kPrefetchHint = _MM_HINT_T1;
#endif
struct PrefetchCursor {
  const char* next = nullptr;
  const char* end = nullptr;

};

// Symmetric rank-b update C += D D' (lower triangle), D column-major g x b with column stride ldd,
// C column-major with leading dimension ldc. Contract shared by both versions, so that callers are
// independent of the dispatch: C has at least PadRows(g) rows and columns, and D is readable up to
// PadRows(g) - g doubles past its last element (the AVX2 kernel loads whole 4-row vectors; the rows
// past g land in C's padding). Only the lower g x g triangle of C is meaningful afterwards. The
// result depends only on (D, C): the same block always gives the same bits.
void SyrkLowerGeneric(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc) {
  Eigen::Map<const Eigen::MatrixXd, 0, Eigen::OuterStride<>> d(D, g, b, Eigen::OuterStride<>(ldd));
  Eigen::Map<Eigen::MatrixXd, 0, Eigen::OuterStride<>> c(C, g, g, Eigen::OuterStride<>(ldc));
  if (g <= 8) {
    c.noalias() += d * d.transpose();  // few rows: the plain product beats Eigen's symmetric update
  } else {
    c.selfadjointView<Eigen::Lower>().rankUpdate(d);
  }
}

#if VGYRO_ALLAN_AVX2
// Register tiles of C: rows r0 .. r0 + 4R - 1 by columns j0 .. j0 + 3, over all b columns of D, with the
// R x 4 accumulators in named registers (R = 3: 12 of the 16 ymm registers; GCC keeps arrays of
// vectors indexed in loops on the stack). Columns past g read D's padding/slack and land in C's padding.
// With a single row vector the 4 FMA chains would be latency-bound, so even and odd k go to two sets.
#define VGYRO_SYRK_LOAD(c, r) _mm256_loadu_pd(C + (j0 + (c)) * ldc + r0 + 4 * (r))
#define VGYRO_SYRK_STORE(c, r, v) _mm256_storeu_pd(C + (j0 + (c)) * ldc + r0 + 4 * (r), (v))

__attribute__((target("avx2,fma"))) void SyrkTile3Avx2(const double* D, std::int64_t ldd, std::int64_t b, int r0,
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

__attribute__((target("avx2,fma"))) void SyrkTile2Avx2(const double* D, std::int64_t ldd, std::int64_t b, int r0,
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

__attribute__((target("avx2,fma"))) void SyrkTile1Avx2(const double* D, std::int64_t ldd, std::int64_t b, int r0,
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
__attribute__((target("avx2,fma"))) void SyrkLowerAvx2(const double* D, std::int64_t ldd, int g, std::int64_t b,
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
#endif

// pf (optional): memory the caller will read next, prefetched into L2 a line per kernel step, so that
// the octave accumulator's pass over the record overlaps the rank updates (no effect on the result).
void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc,
               PrefetchCursor* pf = nullptr) {
  if (b <= 0) return;
#if VGYRO_ALLAN_AVX2
  PrefetchCursor none;
  if (HasAvx2()) return SyrkLowerAvx2(D, ldd, g, b, C, ldc, pf != nullptr ? pf : &none);
#endif
  (void)pf;
  SyrkLowerGeneric(D, ldd, g, b, C, ldc);
}

// Diagonal only: diag[i] += sum_k D(i, k)^2.
void SumSquaresRows(const double* D, std::int64_t ldd, int g, std::int64_t b, double* diag) {
  for (std::int64_t k = 0; k < b; ++k) {
    const double* p = D + k * ldd;
    for (int i = 0; i < g; ++i) diag[i] += p[i] * p[i];
  }
}

// Any non-finite value in a g x n column-major block (column stride ld)? x * 0 is 0 for finite x and
// NaN otherwise, so the sum is NaN exactly when one is there: a branch-free pass with independent
// accumulators (one chain would be bound by the add latency, not by memory).
double ZeroProbeGeneric(const double* p, std::int64_t len) {
  double acc[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
  std::int64_t t = 0;
  for (; t + 8 <= len; t += 8) {
    for (int u = 0; u < 8; ++u) acc[u] += p[t + u] * 0.0;
  }
  for (; t < len; ++t) acc[0] += p[t] * 0.0;
  return ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]));
}
#if VGYRO_ALLAN_AVX2
__attribute__((target("avx2,fma"))) double ZeroProbeAvx2(const double* p, std::int64_t len) {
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
#endif
double ZeroProbe(const double* p, std::int64_t len) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) return ZeroProbeAvx2(p, len);
#endif
  return ZeroProbeGeneric(p, len);
}

bool AllFinite(const double* x, std::int64_t ld, int g, std::int64_t n) {
  if (ld == g) return ZeroProbe(x, static_cast<std::int64_t>(g) * n) == 0.0;
  double acc = 0.0;
  for (std::int64_t k = 0; k < n; ++k) acc += ZeroProbe(x + k * ld, g);
  return acc == 0.0;
}


Status CheckFinite(const Eigen::Ref<const Eigen::MatrixXd>& x, std::int64_t epoch_offset,
                   const std::vector<std::string>* names) {
  if (AllFinite(x.data(), x.outerStride(), static_cast<int>(x.rows()), x.cols())) return OkStatus();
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

// One octave pyramid step over columns x(:, 0 .. n-1) of a level (cluster sums, column stride ldx), a
// single pass over x (sums and differences are exact IEEE operations: both versions give the same bits):
//   d != nullptr: d(:, q) = x(:, q) - x(:, q-1), with prev0 for x(:, -1); d contiguous g x n;
//   pair sums of consecutive columns into out (contiguous, the next level's cluster sums); *pend is the
//   unpaired column carried in (paired with x(:, 0)) and, on return, the unpaired column left (a pointer
//   into x) or nullptr;
//   probe != nullptr: adds sum(out * 0) (0 exactly when every pair sum is finite).
// Returns the number of pair sums written.
std::int64_t LevelStepGeneric(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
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
#if VGYRO_ALLAN_AVX2
// The AVX2 probe ORs the bit patterns of v * 0 (each lane +-0 or a NaN): the OR of +-0 is +-0 and a NaN
// stays a NaN, so the lanes' sum is 0 exactly when the generic version's sum is. An OR has one cycle of
// latency (an accumulating FMA chain had four and bound the whole pass); two accumulators, and none at all
// when the caller does not probe (kProbe = false).
__attribute__((target("avx2,fma"))) inline void DiffColAvx2(const double* c, const double* p, int g, double* o) {
  int r = 0;
  for (; r + 4 <= g; r += 4) _mm256_storeu_pd(o + r, _mm256_sub_pd(_mm256_loadu_pd(c + r), _mm256_loadu_pd(p + r)));
  for (; r < g; ++r) o[r] = c[r] - p[r];
}
template <bool kProbe>
__attribute__((target("avx2,fma"))) inline void PairColAvx2(const double* a, const double* b, int g, double* o,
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
__attribute__((target("avx2,fma"))) std::int64_t LevelStepAvx2(const double* x, std::int64_t ldx, int g,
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
#endif
std::int64_t LevelStep(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
                       const double** pend, double* out, double* probe) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) {
    if (d != nullptr) {
      return probe != nullptr ? LevelStepAvx2<true, true>(x, ldx, g, n, prev0, d, pend, out, probe)
                              : LevelStepAvx2<true, false>(x, ldx, g, n, prev0, d, pend, out, probe);
    }
    return probe != nullptr ? LevelStepAvx2<false, true>(x, ldx, g, n, prev0, d, pend, out, probe)
                            : LevelStepAvx2<false, false>(x, ldx, g, n, prev0, d, pend, out, probe);
  }
#endif
  return LevelStepGeneric(x, ldx, g, n, prev0, d, pend, out, probe);
}

// Levels 0 and 1 in one pass when level 0 has no differences (the octave grid without m = 1): level 1's
// input column q is S(q) = x(:, 2q) + x(:, 2q+1), formed in registers instead of being stored by level 0
// and read back. For q = 0 .. n-1: d(:, q) = S(q) - S(q-1) (prev holds S(-1) on entry and the last S on
// return); pair sums of consecutive S into out, pend_in (or nullptr) being an unpaired S carried in;
// an S left unpaired is written to pend_out (which may alias pend_in) and *pend_left set. probe != nullptr:
// adds sum(S * 0). Same IEEE operations in the same order as LevelStep on level 0 then on level 1, so the
// same bits. Returns the number of pair sums written.
std::int64_t FusedStep01Generic(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                                const double* pend_in, double* pend_out, bool* pend_left, double* out,
                                double* probe) {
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
#if VGYRO_ALLAN_AVX2
template <bool kProbe>
__attribute__((target("avx2,fma"))) std::int64_t FusedStep01Avx2(const double* x, std::int64_t ldx, int g,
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
#endif
std::int64_t FusedStep01(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                         const double* pend_in, double* pend_out, bool* pend_left, double* out, double* probe) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) {
    return probe != nullptr ? FusedStep01Avx2<true>(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe)
                            : FusedStep01Avx2<false>(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe);
  }
#endif
  return FusedStep01Generic(x, ldx, g, n, prev, d, pend_in, pend_out, pend_left, out, probe);
}

// Accumulator of sum d d' over blocks: PadRows(g) x PadRows(g) (lower g x g triangle valid) for the
// full matrix, g x 1 (the diagonal) otherwise.
Eigen::MatrixXd MakeAcc(int g, bool full) {
  return full ? Eigen::MatrixXd::Zero(PadRows(g), PadRows(g)) : Eigen::MatrixXd::Zero(g, 1);
}

// Folds the g x b block d (contiguous, readable PadRows(g) - g doubles past its end) into acc.
void Accumulate(Eigen::MatrixXd* acc, const double* d, int g, std::int64_t b, bool full) {
  if (full) {
    SyrkLower(d, g, g, b, acc->data(), acc->rows());
  } else {
    SumSquaresRows(d, g, g, b, acc->data());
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

// sum_{k=k0}^{k0+b-1} (s[k+2m] - 2 s[k+m] + s[k])^2 for one gyro. The generic version keeps four
// independent partial sums; on x86-64 with AVX2 + FMA (checked at run time) the same loop runs on
// 4-wide vectors with four vector accumulators and fused multiply-adds.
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

#if VGYRO_ALLAN_AVX2
__attribute__((target("avx2,fma"))) double SecondDiffSumSqAvx2(const double* s, std::int64_t m, std::int64_t k0,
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
  if (k < end) total += SecondDiffSumSqGeneric(s, m, k, end - k);
  return total;
}
#endif

double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b) {
#if VGYRO_ALLAN_AVX2
  if (HasAvx2()) return SecondDiffSumSqAvx2(s, m, k0, b);
#endif
  return SecondDiffSumSqGeneric(s, m, k0, b);
}

#if VGYRO_ALLAN_AVX2
// D[t] = (a[t] + c[t]) - 2 mid[t], t < len.
__attribute__((target("avx2,fma"))) void SecondDiffFlatAvx2(const double* a, const double* mid, const double* c,
                                                             std::int64_t len, double* D) {
  const __m256d two = _mm256_set1_pd(2.0);
  std::int64_t t = 0;
  for (; t + 8 <= len; t += 8) {
    const __m256d o0 = _mm256_add_pd(_mm256_loadu_pd(a + t), _mm256_loadu_pd(c + t));
    const __m256d o1 = _mm256_add_pd(_mm256_loadu_pd(a + t + 4), _mm256_loadu_pd(c + t + 4));
    _mm256_storeu_pd(D + t, _mm256_fnmadd_pd(two, _mm256_loadu_pd(mid + t), o0));
    _mm256_storeu_pd(D + t + 4, _mm256_fnmadd_pd(two, _mm256_loadu_pd(mid + t + 4), o1));
  }
  for (; t < len; ++t) D[t] = std::fma(-2.0, mid[t], a[t] + c[t]);
}
#endif

// D(:, q) = s(:, k0+q+2m) - 2 s(:, k0+q+m) + s(:, k0+q) for q < b; s column stride lds, D contiguous g x b.
void SecondDiffBlock(const double* s, std::int64_t lds, int g, std::int64_t m, std::int64_t k0, std::int64_t b,
                     double* D) {
  if (lds == g) {
    // Contiguous columns: one flat elementwise loop.
    const double* c = s + k0 * g;
    const double* mid = c + m * g;
    const double* a = c + 2 * m * g;
    const std::int64_t len = static_cast<std::int64_t>(g) * b;
#if VGYRO_ALLAN_AVX2
    if (HasAvx2()) return SecondDiffFlatAvx2(a, mid, c, len, D);
#endif
    for (std::int64_t t = 0; t < len; ++t) D[t] = a[t] - 2.0 * mid[t] + c[t];
    return;
  }
  for (std::int64_t q = 0; q < b; ++q) {
    const double* c = s + (k0 + q) * lds;
    const double* mid = c + m * lds;
    const double* a = c + 2 * m * lds;
    double* o = D + q * g;
    for (int i = 0; i < g; ++i) o[i] = a[i] - 2.0 * mid[i] + c[i];
  }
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
        part[si] += SecondDiffSumSq(s.data(), mm, k0, b);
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
      SecondDiffBlock(s.data(), s.outerStride(), g, m[si], k0, b, d);
      Accumulate(&acc[si], d, g, b, full);
    }
  }
  return acc;
}

// s(:, 0) = 0, s(:, k+1) = sum_{t<=k} (y(:, t) - mean): cumulative sum of the mean-removed rate (the
// estimate is invariant to a constant offset; removing it keeps the sums small), compensated (Kahan)
// summation so the sums stay accurate over long records.
void KahanStep(double v, double* sum, double* comp) {
  const double x = v - *comp;
  const double t = *sum + x;
  *comp = (t - *sum) - x;
  *sum = t;
}

#if VGYRO_ALLAN_AVX2
// 2 <= g <= 8 gyros: the column as two 4-wide vectors (masked past g). Vector adds round exactly like the
// scalar ones, so both versions give the same sums bit for bit.
__attribute__((target("avx2,fma"))) void ColumnMasks(int g, __m256i* lo, __m256i* hi) {
  alignas(32) long long m[8];
  for (int i = 0; i < 8; ++i) m[i] = i < g ? -1 : 0;
  *lo = _mm256_load_si256(reinterpret_cast<const __m256i*>(m));
  *hi = _mm256_load_si256(reinterpret_cast<const __m256i*>(m + 4));
}

__attribute__((target("avx2,fma"))) void ColumnSumAvx2(const double* in, std::int64_t ld, int g, std::int64_t n,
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

__attribute__((target("avx2,fma"))) void KahanCumsumAvx2(const double* in, std::int64_t ld, int g, std::int64_t n,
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
#endif

// Large buffers written once and streamed many times: ask Linux for transparent huge pages (fewer
// page faults and TLB misses; a hint, ignored where unsupported).
void AdviseHugePages(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr std::uintptr_t kHuge = std::uintptr_t{2} << 20;
  const std::uintptr_t a = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t begin = (a + kHuge - 1) & ~(kHuge - 1);
  const std::uintptr_t end = (a + bytes) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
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
#if VGYRO_ALLAN_AVX2
    if (g <= 8 && HasAvx2()) {
      ColumnSumAvx2(in, ld, g, n, mu.data());
    } else
#endif
    {
      for (std::int64_t k = 0; k < n; ++k) {
        const double* col = in + k * ld;
        for (int i = 0; i < g; ++i) mu[static_cast<size_t>(i)] += col[i];
      }
    }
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
        if (k < n) KahanStep(in[k * ld] - m0, &su[p], &co[p]);
      }
    }
    double start_su[kSeg], start_co[kSeg];
    double run_su = 0.0, run_co = 0.0;
    for (int p = 0; p < kSeg; ++p) {
      start_su[p] = run_su;
      start_co[p] = run_co;
      KahanStep(su[p], &run_su, &run_co);   // segment total su - co
      KahanStep(-co[p], &run_su, &run_co);
    }
    for (int p = 0; p < kSeg; ++p) {
      su[p] = start_su[p];
      co[p] = start_co[p];
    }
    for (std::int64_t t = 0; t < len; ++t) {
      for (int p = 0; p < kSeg; ++p) {
        const std::int64_t k = p * len + t;
        if (k < n) {
          KahanStep(in[k * ld] - m0, &su[p], &co[p]);
          out[k + 1] = su[p];
        }
      }
    }
    out[0] = 0.0;
    return;
  }
  // Several gyros: g independent recurrences per epoch, column by column (rowwise() on a column-major
  // matrix would stride through memory g times).
#if VGYRO_ALLAN_AVX2
  if (g <= 8 && HasAvx2()) {
    KahanCumsumAvx2(in, ld, g, n, mu.data(), out + g);
    std::fill(out, out + g, 0.0);
    return;
  }
#endif
  std::vector<double> sum(static_cast<size_t>(g), 0.0), comp(static_cast<size_t>(g), 0.0);
  for (std::int64_t k = 0; k < n; ++k) {
    const double* col = in + k * ld;
    double* o = out + (k + 1) * g;
    for (int i = 0; i < g; ++i) {
      KahanStep(col[i] - mu[static_cast<size_t>(i)], &sum[static_cast<size_t>(i)], &comp[static_cast<size_t>(i)]);
      o[i] = sum[static_cast<size_t>(i)];
    }
  }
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

namespace {

// consume (optional): the matrix `samples` refers to, which the caller no longer needs; the overlapping
// estimator on rate input then writes the cumulative sum over it instead of into a second array.
StatusOr<AllanCovarianceSet> ComputeAllanCovarianceImpl(const Eigen::Ref<const Eigen::MatrixXd>& samples,
                                                        double sample_period_s, InputKind kind,
                                                        AllanEstimator estimator,
                                                        const std::vector<std::int64_t>& m_in, bool full_matrix,
                                                        Eigen::MatrixXd* consume) {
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

// ---------------------------------------------------------------------------------------------
// Octave pyramid.

NonOverlappingOctaveAccumulator::NonOverlappingOctaveAccumulator(int num_gyros, double sample_period_s,
                                                                 InputKind kind, bool include_m1)
    : g_(num_gyros), T_(sample_period_s), kind_(kind), first_level_(include_m1 ? 0 : 1) {
  levels_.reserve(64);  // never reallocated: Feed hands a level's scratch buffer to the next level
}

Status NonOverlappingOctaveAccumulator::Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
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

Status NonOverlappingOctaveAccumulator::PushBlocks(const Eigen::Ref<const Eigen::MatrixXd>& chunk, bool check) {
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

void NonOverlappingOctaveAccumulator::Feed(size_t level, const double* x, Eigen::Index ldx, Eigen::Index n,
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
      np += LevelStep(x, ldx, g, 1, nullptr, nullptr, &pend, nx, pr);
      k = 1;
    }
    const double* prev = k == 1 ? x : L.prev.data();
    while (k < n) {
      // One pass per run: differences into the buffer (every full buffer of kAccBlock goes through the
      // rank-update kernel; fixed blocks, so the result does not depend on the chunking) and pair sums.
      const Eigen::Index cnt = differences ? std::min<Eigen::Index>(kAccBlock - L.nbuf, n - k) : n - k;
      double* dout = differences ? L.dbuf.data() + L.nbuf * g : nullptr;
      np += LevelStep(x + k * ldx, ldx, g, cnt, prev, dout, &pend, nx + np * g, pr);
      prev = x + (k + cnt - 1) * ldx;
      k += cnt;
      if (differences) {
        L.nbuf += cnt;
        if (L.nbuf == kAccBlock) {
          PrefetchCursor pf{pf_next_, pf_end_};
          SyrkLower(L.dbuf.data(), g, g, kAccBlock, L.sum_dd.data(), L.sum_dd.rows(), &pf);
          pf_next_ = pf.next;
          L.nbuf = 0;
        }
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
      if (pr != nullptr) acc += ZeroProbe(L.pending.data(), g);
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
void NonOverlappingOctaveAccumulator::FeedLevels01(const double* x, Eigen::Index ldx, Eigen::Index n, double* probe) {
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
      np += FusedStep01(x + (k + 2 * j) * ldx, ldx, g, cnt, L.prev.data(), L.dbuf.data() + L.nbuf * g,
                        pending ? L.pending.data() : nullptr, L.pending.data(), &left, nx + np * g, pr);
      pending = left;
      j += cnt;
      L.nbuf += cnt;
      if (L.nbuf == kAccBlock) {
        PrefetchCursor pf{pf_next_, pf_end_};
        SyrkLower(L.dbuf.data(), g, g, kAccBlock, L.sum_dd.data(), L.sum_dd.rows(), &pf);
        pf_next_ = pf.next;
        L.nbuf = 0;
      }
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
    if (L.nbuf > 0) SyrkLower(L.dbuf.data(), g_, g_, L.nbuf, sum_dd.data(), sum_dd.rows());
    set.ac.push_back(Eigen::MatrixXd(sum_dd.topLeftCorner(g_, g_).selfadjointView<Eigen::Lower>()) /
                     (md * md * 2.0 * static_cast<double>(L.clusters - 1)));
  }
  return set;
}

}  // namespace vgyro
