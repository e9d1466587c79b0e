// python/bench/cpp_timing.cc: the C++ baseline of python/bench/bench_python.py. Times exactly the library
// calls that vgyro.allan and vgyro.Fuser.update_batch make, on the same simulated data (same model, seed
// and length as the Python script), and prints one line per case:
//   <case> <min_wall_s> <median_wall_s> <min_cpu_s> <median_cpu_s> <checksum>
// (cpu: this thread's CPU time, CLOCK_THREAD_CPUTIME_ID: on a shared, overloaded machine the wall time
// mostly measures waiting for a core).
// Usage: vgyro_python_bench_cpp N_ALLAN N_FUSE REPS
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <string>
#include <vector>

#include "vgyro/allan/allan.h"
#include "vgyro/filters/fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace {

using Clock = std::chrono::steady_clock;

double ThreadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

Eigen::MatrixXd Simulate(const vgyro::ArrayNoiseModel& model, Eigen::Index n, std::uint64_t seed) {
  vgyro::SimulatorOptions so;
  so.seed = seed;
  auto sim = vgyro::ArraySimulator::Create(model, so);
  if (!sim.ok()) std::abort();
  Eigen::MatrixXd y(model.num_gyros(), n);
  sim->Generate(y);
  return y;
}

void Time(const char* name, int reps, const std::function<double()>& body) {
  std::vector<double> t, c;
  double checksum = 0.0;
  for (int r = 0; r < reps; ++r) {
    const auto t0 = Clock::now();
    const double c0 = ThreadCpuSeconds();
    checksum = body();
    c.push_back(ThreadCpuSeconds() - c0);
    t.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  std::sort(c.begin(), c.end());
  std::printf("%s %.6e %.6e %.6e %.6e %.17g\n", name, t.front(), t[t.size() / 2], c.front(), c[c.size() / 2],
              checksum);
  std::fflush(stdout);
}

// What vgyro.allan(y, T, estimator, taus="octave") does: scales, estimates, bounds.
double Allan(const Eigen::MatrixXd& y, vgyro::AllanEstimator est) {
  auto m = vgyro::MakeScales("octave", y.cols(), est);
  auto set = vgyro::ComputeAllanCovariance(y, 1.0, vgyro::InputKind::kRate, est, *m, false);
  auto b = vgyro::AllanConfidenceBounds(*set);
  if (!b.ok()) std::abort();
  return b->adev.sum() + b->edf.sum();
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s N_ALLAN N_FUSE REPS\n", argv[0]);
    return 2;
  }
  const Eigen::Index n_allan = std::atoll(argv[1]);
  const Eigen::Index n_fuse = std::atoll(argv[2]);
  const int reps = std::atoi(argv[3]);
  const vgyro::ArrayNoiseModel six = vgyro::ReferenceSixGyroModel();
  {
    const Eigen::MatrixXd y = Simulate(*six.Subset({0}), n_allan, 1);
    Time("allan_overlapping", reps, [&] { return Allan(y, vgyro::AllanEstimator::kOverlapping); });
    Time("allan_nonoverlapping", reps, [&] { return Allan(y, vgyro::AllanEstimator::kNonOverlapping); });
  }
  const Eigen::MatrixXd y = Simulate(six, n_fuse, 1);
  vgyro::FuserOptions opt;
  opt.kind = vgyro::FuserKind::kOlc;
  auto fuser = vgyro::MakeFuser(opt, six);
  vgyro::FuseBatch out;
  double t0 = 0.0;
  // One call on the whole record (fresh output buffers each time, as update_batch without out=).
  Time("olc_batch_whole", reps, [&] {
    vgyro::FuseBatch fresh;
    if (!(*fuser)->UpdateBatch(t0, y, &fresh).ok()) std::abort();
    t0 += static_cast<double>(y.cols());
    return fresh.rate_rad_s.sum();
  });
  // Blocks of 2^16 epochs into a reused buffer (tests/bench/filters_fusers_bench.cc's setting; out= in Python).
  constexpr Eigen::Index kBlock = 1 << 16;
  Time("olc_batch_blocks", reps, [&] {
    double s = 0.0;
    for (Eigen::Index k = 0; k + kBlock <= y.cols(); k += kBlock) {
      if (!(*fuser)->UpdateBatch(t0, y.middleCols(k, kBlock), &out).ok()) std::abort();
      t0 += static_cast<double>(kBlock);
      s += out.rate_rad_s(0);
    }
    return s;
  });
  return 0;
}
