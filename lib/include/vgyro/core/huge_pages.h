// Memory hints. AdviseHugePages, for large buffers written once and then streamed (records, cumulative sums,
// FFT buffers, spectra): ask Linux for transparent huge pages over the 2 MiB-aligned part of [p, p + bytes).
// 512x fewer first-touch page faults; measured, e.g., on `vgyro allan` (1e7 binary samples: CPU 0.51 -> 0.29-0.43
// s) and on the whittle spectrum (g = 6, N = 2^20: ~0.1 s of 0.15 s). A hint: ignored where unsupported, never an
// error.
#ifndef VGYRO_CORE_HUGE_PAGES_H_
#define VGYRO_CORE_HUGE_PAGES_H_

#include <cstddef>

namespace vgyro {

void AdviseHugePages(void* p, std::size_t bytes);

// Gives the whole pages inside [p, p + bytes) of a buffer that no longer needs their contents back to the
// operating system (Linux: madvise MADV_DONTNEED; elsewhere nothing): they leave the resident set, and read as
// zero if touched again. For a buffer whose dead middle part is to be reused later (e.g. the record's storage
// while the whittle spectrum replaces it, calib/src/whittle_spectrum.cc).
void ReleasePages(void* p, std::size_t bytes);

}  // namespace vgyro

#endif  // VGYRO_CORE_HUGE_PAGES_H_
