// AdviseHugePages and ReleasePages (vgyro/core/huge_pages.h).
#include "vgyro/core/huge_pages.h"

#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif

namespace vgyro {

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

void ReleasePages(void* p, std::size_t bytes) {
#if defined(__linux__) && defined(MADV_DONTNEED)
  const long page = sysconf(_SC_PAGESIZE);
  if (page <= 0) return;
  const std::uintptr_t size = static_cast<std::uintptr_t>(page);
  const std::uintptr_t a = reinterpret_cast<std::uintptr_t>(p);
  const std::uintptr_t begin = (a + size - 1) & ~(size - 1);
  const std::uintptr_t end = (a + bytes) & ~(size - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
#else
  (void)p;
  (void)bytes;
#endif
}

}  // namespace vgyro
