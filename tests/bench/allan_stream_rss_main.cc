// Streaming octave accumulator memory: pushes N epochs of a g-gyro array generated on the fly (never
// stored) and prints the peak RSS. Usage: allan_stream_rss N [g]. Compare N = 1e6 and 1e8:
//   /usr/bin/time -v build/release/tests/bench/allan_stream_rss 1000000
//   /usr/bin/time -v build/release/tests/bench/allan_stream_rss 100000000
#include <sys/resource.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include <Eigen/Core>

#include "vgyro/calib/allan.h"
#include "vgyro/models/simulator.h"

int main(int argc, char** argv) {
  const std::int64_t n = argc > 1 ? std::atoll(argv[1]) : 1000000;
  const int g = argc > 2 ? std::atoi(argv[2]) : 6;
  vgyro::NormalRng rng(7);
  vgyro::NonOverlappingOctaveAccumulator acc(g, 0.01, vgyro::InputKind::kRate, false);
  Eigen::MatrixXd chunk(g, 65536);
  for (std::int64_t done = 0; done < n;) {
    const Eigen::Index b = static_cast<Eigen::Index>(std::min<std::int64_t>(chunk.cols(), n - done));
    rng.FillNormal(chunk.data(), g * b);
    const vgyro::Status s = acc.Push(chunk.leftCols(b));
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.ToString().c_str());
      return 1;
    }
    done += b;
  }
  auto set = acc.Finish();
  if (!set.ok()) {
    std::fprintf(stderr, "%s\n", set.status().ToString().c_str());
    return 1;
  }
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("N = %lld, g = %d, %zu octave scales, AV(m=%lld) of gyro 0 = %.6g, peak RSS = %ld kB\n",
              static_cast<long long>(n), g, set->num_scales(), static_cast<long long>(set->m.back()),
              set->ac.back()(0, 0), ru.ru_maxrss);
  return 0;
}
