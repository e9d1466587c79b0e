// Prints every number the Allan estimators produce on fixed inputs, as exact hexadecimal doubles (%a),
// one per line. Built twice (tests/allan/kernels/CMakeLists.txt): against vgyro::allan (AVX2 + FMA kernels
// chosen at run time on a capable machine) and against a copy of the same sources compiled with
// VGYRO_ALLAN_NO_AVX2 (portable kernels only). compare_kernels.sh runs both and compares the outputs, so the
// portable path is exercised on an AVX2 machine. The first line says which kernels ran.
#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan.h"
#include "vgyro/models/simulator.h"

namespace {

int failures = 0;

void Dump(const std::string& label, const vgyro::StatusOr<vgyro::AllanCovarianceSet>& set) {
  if (!set.ok()) {
    std::fprintf(stderr, "%s: %s\n", label.c_str(), set.status().ToString().c_str());
    ++failures;
    return;
  }
  for (size_t k = 0; k < set->num_scales(); ++k) {
    const Eigen::MatrixXd& a = set->ac[k];
    for (Eigen::Index j = 0; j < a.cols(); ++j) {
      for (Eigen::Index i = j; i < a.rows(); ++i) {
        std::printf("%s m=%" PRId64 " (%d,%d) %a\n", label.c_str(), set->m[k], static_cast<int>(i),
                    static_cast<int>(j), a(i, j));
      }
    }
  }
}

}  // namespace

int main() {
#if defined(VGYRO_ALLAN_NO_AVX2)
  std::printf("kernels: portable (built with VGYRO_ALLAN_NO_AVX2)\n");
#elif defined(__x86_64__) && defined(__GNUC__)
  std::printf("kernels: %s\n", __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") ? "avx2" : "portable");
#else
  std::printf("kernels: portable (no x86-64 dispatch)\n");
#endif
  // Sizes that are not multiples of the blocks (4096 columns, 128 differences, 256 push epochs, 4 rows).
  const Eigen::Index n = 50001;
  for (int g : {1, 3, 6, 13, 28}) {
    vgyro::NormalRng rng(1000 + static_cast<std::uint64_t>(g));
    Eigen::MatrixXd y(g, n);
    double walk = 0.0;
    for (Eigen::Index k = 0; k < n; ++k) {
      walk += 1e-3 * rng.Normal();
      for (int i = 0; i < g; ++i) y(i, k) = rng.Normal() + walk + 0.5 * i;
    }
    const std::string tag = "g=" + std::to_string(g);
    for (auto est : {vgyro::AllanEstimator::kNonOverlapping, vgyro::AllanEstimator::kOverlapping}) {
      for (const char* spec : {"octave", "10/decade"}) {
        auto m = vgyro::MakeScales(spec, n, est);
        if (!m.ok()) {
          std::fprintf(stderr, "%s\n", m.status().ToString().c_str());
          return 1;
        }
        const std::string l = tag + " " + vgyro::AllanEstimatorName(est) + " " + spec;
        Dump(l, vgyro::ComputeAllanCovariance(y, 0.01, vgyro::InputKind::kRate, est, *m));
        Dump(l + " diag", vgyro::ComputeAllanCovariance(y, 0.01, vgyro::InputKind::kRate, est, *m, false));
      }
    }
    // Angle input (cumulative sums of the rate).
    Eigen::MatrixXd theta(g, n + 1);
    theta.col(0).setZero();
    for (Eigen::Index k = 0; k < n; ++k) theta.col(k + 1) = theta.col(k) + 0.01 * y.col(k);
    auto mo = vgyro::MakeScales("octave", n, vgyro::AllanEstimator::kOverlapping);
    if (mo.ok()) {
      Dump(tag + " overlapping angle", vgyro::ComputeAllanCovariance(theta, 0.01, vgyro::InputKind::kAngle,
                                                                     vgyro::AllanEstimator::kOverlapping, *mo));
    }
    // The streaming octave accumulator, in uneven chunks.
    for (Eigen::Index chunk : {Eigen::Index{1000}, Eigen::Index{7777}}) {
      vgyro::NonOverlappingOctaveAccumulator acc(g, 0.01);
      for (Eigen::Index k0 = 0; k0 < n; k0 += chunk) {
        const Eigen::Index len = std::min(chunk, n - k0);
        const vgyro::Status st = acc.Push(y.middleCols(k0, len));
        if (!st.ok()) {
          std::fprintf(stderr, "push: %s\n", st.ToString().c_str());
          return 1;
        }
      }
      Dump(tag + " accumulator chunk=" + std::to_string(chunk), acc.Finish());
    }
  }
  return failures == 0 ? 0 : 1;
}
