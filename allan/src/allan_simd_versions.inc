// allan/src/allan_simd_versions.inc (internal): the kernels that both versions declare with the same
// signature. allan_simd.h includes this file twice, inside namespace portable and inside namespace avx2,
// so that the two lists cannot drift apart; it has no include guard on purpose and only declarations.
// SyrkLower differs between the versions (the AVX2 one takes a PrefetchCursor) and stays in allan_simd.h.
double ZeroProbe(const double* p, std::int64_t len);
std::int64_t LevelStep(const double* x, std::int64_t ldx, int g, std::int64_t n, const double* prev0, double* d,
                       const double** pend, double* out, double* probe);
std::int64_t FusedStep01(const double* x, std::int64_t ldx, int g, std::int64_t n, double* prev, double* d,
                         const double* pend_in, double* pend_out, bool* pend_left, double* out, double* probe);
double SecondDiffSumSq(const double* s, std::int64_t m, std::int64_t k0, std::int64_t b);
// D[t] = (a[t] + c[t]) - 2 mid[t], t < len (fused multiply-add in the AVX2 version).
void SecondDiffFlat(const double* a, const double* mid, const double* c, std::int64_t len, double* D);
void ColumnSums(const double* in, std::int64_t ld, int g, std::int64_t n, double* sum);
void CenteredKahanCumsum(const double* in, std::int64_t ld, int g, std::int64_t n, const double* mu, double* out);
