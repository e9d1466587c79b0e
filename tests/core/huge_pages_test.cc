// vgyro/core/huge_pages.h: ReleasePages gives the whole pages inside a range back (Linux: they leave the
// resident set and read as zero), and leaves every byte outside them as it was.
#include "vgyro/core/huge_pages.h"

#include <cstddef>
#include <cstdio>
#include <cstdint>
#include <memory>

#if defined(__linux__)
#include <unistd.h>
#endif

#include <gtest/gtest.h>

namespace vgyro {
namespace {

#if defined(__linux__)
// Resident set of this process, bytes (/proc/self/statm, second field, in pages).
long ResidentBytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return -1;
  long size = 0, resident = 0;
  const int n = std::fscanf(f, "%ld %ld", &size, &resident);
  std::fclose(f);
  return n == 2 ? resident * sysconf(_SC_PAGESIZE) : -1;
}
#endif

TEST(ReleasePages, TheWholePagesInsideLeaveTheResidentSetAndTheRestIsKept) {
#if defined(__linux__)
  const std::size_t n = std::size_t{8} << 20;  // 64 MiB of doubles
  std::unique_ptr<double[]> p(new double[n]);
  for (std::size_t k = 0; k < n; ++k) p[k] = 1.0;
  const long before = ResidentBytes();
  ASSERT_GT(before, 0);
  // An unaligned range: [1000, n - 1000) doubles, ~64 MiB less two partial pages at its ends.
  const std::size_t b = 1000, e = n - 1000;
  ReleasePages(p.get() + b, sizeof(double) * (e - b));
  const long after = ResidentBytes();
  EXPECT_LT(after, before - (60L << 20)) << before << " -> " << after;
  // Outside the whole pages: kept, also the doubles of the partial pages at both ends of the range.
  const std::uintptr_t page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
  const std::uintptr_t first = (reinterpret_cast<std::uintptr_t>(p.get() + b) + page - 1) & ~(page - 1);
  const std::uintptr_t last = reinterpret_cast<std::uintptr_t>(p.get() + e) & ~(page - 1);
  for (std::size_t k = 0; k < n; ++k) {
    const std::uintptr_t a = reinterpret_cast<std::uintptr_t>(p.get() + k);
    if (a < first || a >= last) {
      ASSERT_EQ(p[k], 1.0) << k;
    }
  }
  EXPECT_EQ(p[n / 2], 0.0);  // a released page reads as zero
#else
  GTEST_SKIP() << "ReleasePages is a hint that does nothing here";
#endif
}

}  // namespace
}  // namespace vgyro
