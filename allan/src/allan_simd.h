// allan/src/allan_simd.h (internal, not installed): the contract of the Allan engine's hot loops, shared by
// the portable versions (allan_simd_portable.cc) and the AVX2 + FMA versions (allan_simd_avx2.cc, the only
// file compiled with -mavx2 -mfma; allan/CMakeLists.txt). Callers use the dispatchers in namespace
// allan_simd, which pick the AVX2 version at run time when the CPU has AVX2 and FMA (HasAvx2()); the
// namespaces portable:: and avx2:: name the versions themselves (tests/allan/allan_simd_test.cc runs both on
// the same input).
//
// Rules that keep the AVX2 file safe on a CPU without AVX2:
//   - it includes neither Eigen nor any header whose inline functions or templates it would instantiate
//     (an inline function compiled there could be the copy the linker keeps for the whole program);
//   - what this header defines (PadRows, KahanStep) is `static`: every file has its own copy.
//
// Same bits: LevelStep, FusedStep01 and CenteredKahanCumsum give bit-identical results in both versions
// (exact IEEE additions in the same order); ZeroProbe gives 0 in both exactly when every value is finite.
// SyrkLower, SecondDiffSumSq and SecondDiffBlock (contiguous case) use fused multiply-adds in the AVX2
// version, and its ColumnSums adds even and odd epochs in two accumulators: these may differ in the last
// bits (tests/allan/allan_simd_test.cc checks the rounding bounds kernel by kernel,
// tests/allan/kernels/compare_kernels.py the estimates).
#ifndef VGYRO_ALLAN_SRC_ALLAN_SIMD_H_
#define VGYRO_ALLAN_SRC_ALLAN_SIMD_H_

#include <cstdint>

// VGYRO_ALLAN_AVX2_KERNELS: set by allan/CMakeLists.txt when it compiles allan_simd_avx2.cc with AVX2 flags
// (x86-64, GCC or Clang). VGYRO_ALLAN_NO_AVX2: build only the portable versions (the test copy of the
// library in tests/allan/kernels/ uses it to run the portable path on an AVX2 machine).
#if defined(VGYRO_ALLAN_AVX2_KERNELS) && !defined(VGYRO_ALLAN_NO_AVX2)
#define VGYRO_ALLAN_AVX2 1
#else
#define VGYRO_ALLAN_AVX2 0
#endif

namespace vgyro {
namespace allan_simd {

// True when the AVX2 versions are built and the CPU runs them (AVX2 and FMA); false otherwise.
bool HasAvx2();

// Rows padded to a multiple of the 4-wide vector.
static constexpr int PadRows(int g) { return (g + 3) & ~3; }

// One step of Kahan's compensated sum: *sum += v, *comp carries the lost low-order part.
static inline void KahanStep(double v, double* sum, double* comp) {
  const double x = v - *comp;
  const double t = *sum + x;
  *comp = (t - *sum) - x;
  *sum = t;
}

// Memory the caller will read next, prefetched by the AVX2 rank update a line every other step of its loop
// (no effect on the result). next advances as lines are prefetched.
struct PrefetchCursor {
  const char* next = nullptr;
  const char* end = nullptr;
};

// Symmetric rank-b update C += D D' (lower triangle), D column-major g x b with column stride ldd, C
// column-major with leading dimension ldc. C has at least PadRows(g) rows and columns, and D is readable up
// to PadRows(g) - g doubles past its last element (the AVX2 kernel loads whole 4-row vectors; the rows past
// g land in C's padding). Only the lower g x g triangle of C is meaningful afterwards. The result depends
// only on (D, C): the same block always gives the same bits. pf: optional prefetch (see PrefetchCursor).
void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc,
               PrefetchCursor* pf = nullptr);

// Diagonal only: diag[i] += sum_k D(i, k)^2 (portable only).
void SumSquaresRows(const double* D, std::int64_t ldd, int g, std::int64_t b, double* diag);

// sum_t p[t] * 0 over len doubles: 0 exactly when every value is finite, NaN otherwise.
double ZeroProbe(const double* p, std::int64_t len);

// Every value of a g x n column-major block (column stride ld) finite?
bool AllFinite(const double* x, std::int64_t ld, int g, std::int64_t n);

// One octave pyramid step over columns x(:, 0 .. n-1) of a level (cluster sums, column stride ldx), a
// single pass over x:
//   d != nullptr: d(:, q) = x(:, q) - x(:, q-1), with prev0 for x(:, -1); d contiguous g x n;
//   pair sums of consecutive columns into out (contiguous, the next level's cluster sums); *pend is the
//   unpaired column carried in (paired with x(:, 0)) and, on return, the unpaired column left (a pointer
//   into x) or nullptr;
//   probe != nullptr: adds a value to *probe that is 0 exactly when every pair sum is finite.
// Returns the number of pair sums written.
std::int64_t LevelStep(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
                       const double** pend, double* out, double* probe);

// Levels 0 and 1 of the pyramid in one pass when level 0 has no differences (the octave grid without
// m = 1): level 1's input column q is S(q) = x(:, 2q) + x(:, 2q+1), formed in registers. For q = 0 .. n-1:
// d(:, q) = S(q) - S(q-1) (prev holds S(-1) on entry and the last S on return); pair sums of consecutive S
// into out, pend_in (or nullptr) being an unpaired S carried in; an S left unpaired is written to pend_out
// (which may alias pend_in) and *pend_left set. probe != nullptr: adds a value that is 0 exactly when every
// S is finite. Same IEEE operations in the same order as LevelStep on level 0 then on level 1, so the same
// bits. Returns the number of pair sums written.
std::int64_t FusedStep01(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                         const double* pend_in, double* pend_out, bool* pend_left, double* out, double* probe);

// sum_{k=k0}^{k0+b-1} (s[k+2m] - 2 s[k+m] + s[k])^2 for one gyro (four independent partial sums).
double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b);

// D(:, q) = s(:, k0+q+2m) - 2 s(:, k0+q+m) + s(:, k0+q) for q < b; s column stride lds, D contiguous g x b.
void SecondDiffBlock(const double* s, std::int64_t lds, int g, std::int64_t m, std::int64_t k0, std::int64_t b,
                     double* D);

// Several gyros (2 <= g): sum[i] = sum_k in(i, k) over n columns (column stride ld); portable: in epoch
// order; AVX2: even and odd epochs in two partial sums, then added.
void ColumnSums(const double* in, std::int64_t ld, int g, std::int64_t n, double* sum);

// Several gyros (2 <= g): out(:, k) = compensated running sum of in(:, t) - mu for t <= k (KahanStep per
// gyro), out contiguous g x n.
void CenteredKahanCumsum(const double* in, std::int64_t ld, int g, std::int64_t n, const double* mu, double* out);

// The versions themselves (same contracts; the AVX2 ones exist only when VGYRO_ALLAN_AVX2 is 1, and may
// run only when HasAvx2()). avx2::ColumnSums and avx2::CenteredKahanCumsum need 2 <= g <= 8.
// The rest of each list, the same in both: allan_simd_versions.inc.
namespace portable {
void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc);
#include "allan_simd_versions.inc"
}  // namespace portable

#if VGYRO_ALLAN_AVX2
namespace avx2 {
void SyrkLower(const double* D, std::int64_t ldd, int g, std::int64_t b, double* C, std::int64_t ldc,
               PrefetchCursor* pf);
#include "allan_simd_versions.inc"
}  // namespace avx2
#endif

}  // namespace allan_simd
}  // namespace vgyro

#endif  // VGYRO_ALLAN_SRC_ALLAN_SIMD_H_
