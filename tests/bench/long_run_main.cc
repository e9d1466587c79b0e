// Long run (issue 7): feeds the Kalman-filter virtual gyro (time-varying and steady-state) and OLC with
// N epochs (default 1e8) of the 6-gyro reference array (MATH.md §8) generated on the fly by the
// streaming simulator (constant memory), and checks at checkpoints (the ends of the chunks that reach
// every N/10 epochs, and 1e3..1e7):
//   - the time-varying filter's covariance P is exactly symmetric and positive definite (LLT succeeds,
//     smallest eigenvalue > 0); its condition number is printed (the common mode is unobservable, so P
//     grows without bound in that direction while the observable part stays at the noise level);
//   - every output rate and predicted variance is finite;
//   - the error of each output (the true rate is 0) divided by its predicted standard deviation stays
//     below 6 (a N(0,1) variable exceeds 6 with probability 2e-9 per checkpoint);
//   - resident memory (VmRSS) does not grow: after the checkpoint at N/10 (by then every chunk size and
//     cache has been used) no checkpoint, nor the end, is more than 4 MiB above the largest RSS seen up
//     to and including it.
// Prints epochs/s and RSS per checkpoint; exit 1 if a check fails. Usage:
//   long_run [--epochs N] [--chunk K] [--seed S]
// Run it from a Release build on an otherwise idle machine; 1e8 epochs take minutes.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace {

double RssMiB() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::strtod(line.c_str() + 6, nullptr) / 1024.0;
  }
  return -1.0;
}

struct Tracked {
  std::string label;
  std::unique_ptr<vgyro::Fuser> fuser;
  vgyro::FuseBatch out;
  std::int64_t non_finite = 0;
  double max_abs_z = 0.0;      // at checkpoints
  double seconds = 0.0;        // time inside UpdateBatch
};

}  // namespace

int main(int argc, char** argv) {
  std::int64_t epochs = 100000000;
  Eigen::Index chunk = 65536;
  std::uint64_t seed = 20170101;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--epochs")) epochs = static_cast<std::int64_t>(std::strtod(argv[i + 1], nullptr));
    else if (!std::strcmp(argv[i], "--chunk")) chunk = std::strtol(argv[i + 1], nullptr, 10);
    else if (!std::strcmp(argv[i], "--seed")) seed = std::strtoull(argv[i + 1], nullptr, 10);
    else {
      std::fprintf(stderr, "usage: long_run [--epochs N] [--chunk K] [--seed S]\n");
      return 2;
    }
  }
  const vgyro::ArrayNoiseModel model = vgyro::ReferenceSixGyroModel();
  const int g = model.num_gyros();
  const double T = model.sample_period_s();
  std::vector<Tracked> fusers;
  auto add = [&](const char* label, vgyro::FuserKind kind, bool steady) {
    vgyro::FuserOptions o;
    o.kind = kind;
    o.kalman_steady_state = steady;
    auto f = vgyro::MakeFuser(o, model);
    if (!f.ok()) {
      std::fprintf(stderr, "long_run: %s: %s\n", label, f.status().ToString().c_str());
      std::exit(1);
    }
    fusers.push_back({label, std::move(*f), {}, 0, 0.0, 0.0});
  };
  add("kalman-tv", vgyro::FuserKind::kKalman, false);
  add("kalman-ss", vgyro::FuserKind::kKalman, true);
  add("olc", vgyro::FuserKind::kOlc, false);
  auto* kf = dynamic_cast<vgyro::KalmanFuser*>(fusers[0].fuser.get());

  vgyro::SimulatorOptions so;
  so.seed = seed;
  auto sim = vgyro::ArraySimulator::Create(model, so);
  if (!sim.ok()) {
    std::fprintf(stderr, "long_run: simulator: %s\n", sim.status().ToString().c_str());
    return 1;
  }
  // Checkpoints: 1e3 .. 1e7 and every N/10.
  std::vector<std::int64_t> checkpoints;
  for (std::int64_t c = 1000; c < epochs && c <= 10000000; c *= 10) checkpoints.push_back(c);
  for (int k = 1; k <= 10; ++k) {
    const std::int64_t c = epochs * k / 10;
    if (c > 0 && (checkpoints.empty() || c > checkpoints.back())) checkpoints.push_back(c);
  }
  std::printf("long_run: %lld epochs of %d gyros (T = %g s), chunk %lld, seed %llu; fusers:", static_cast<long long>(epochs),
              g, T, static_cast<long long>(chunk), static_cast<unsigned long long>(seed));
  for (const auto& f : fusers) std::printf(" %s", f.fuser->Describe().c_str());
  std::printf("\n%12s %9s %10s %11s %11s %11s %9s %9s %9s\n", "epoch", "RSS_MiB", "P_cond", "P_minEig", "P_asym",
              "var_kf_tv", "z_kf_tv", "z_kf_ss", "z_olc");
  int failures = 0;
  double rss_baseline = 0.0, rss_max = 0.0;  // baseline: the largest RSS up to the checkpoint at N/10
  const std::int64_t warmup = epochs / 10;
  Eigen::MatrixXd y(g, chunk);
  std::int64_t done = 0;
  size_t next_cp = 0;
  double sim_seconds = 0.0;
  const auto t_start = std::chrono::steady_clock::now();
  while (done < epochs) {
    // Every chunk has the same size (but the last), so the buffers are allocated once; a checkpoint is
    // checked at the end of the chunk that reaches it.
    const Eigen::Index n = static_cast<Eigen::Index>(std::min<std::int64_t>(chunk, epochs - done));
    auto block = y.leftCols(n);
    const auto t0 = std::chrono::steady_clock::now();
    sim->Generate(block);
    sim_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    for (auto& f : fusers) {
      const auto t1 = std::chrono::steady_clock::now();
      const vgyro::Status st = f.fuser->UpdateBatch(static_cast<double>(done) * T, block, &f.out);
      f.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
      if (!st.ok()) {
        std::printf("long_run: FAIL %s at epoch %lld: %s\n", f.label.c_str(), static_cast<long long>(done),
                    st.ToString().c_str());
        return 1;
      }
      f.non_finite += (f.out.rate_rad_s.array().isFinite() == false).count() +
                      (f.out.variance_rad2_per_s2.array().isFinite() == false).count();
    }
    done += n;
    if (next_cp < checkpoints.size() && done >= checkpoints[next_cp]) {
      while (next_cp < checkpoints.size() && done >= checkpoints[next_cp]) ++next_cp;
      const Eigen::MatrixXd& P = kf->covariance();
      const double asym = (P - P.transpose()).cwiseAbs().maxCoeff();
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(P, Eigen::EigenvaluesOnly);
      const double min_eig = es.eigenvalues().minCoeff(), max_eig = es.eigenvalues().maxCoeff();
      const bool llt_ok = Eigen::LLT<Eigen::MatrixXd>(P).info() == Eigen::Success;
      if (asym != 0.0 || !(min_eig > 0.0) || !llt_ok) {
        std::printf("long_run: FAIL P not symmetric PD at epoch %lld (asym %g, min eig %g, LLT %s)\n",
                    static_cast<long long>(done), asym, min_eig, llt_ok ? "ok" : "failed");
        ++failures;
      }
      double z[3];
      for (size_t i = 0; i < fusers.size(); ++i) {
        auto& f = fusers[i];
        const Eigen::Index last = n - 1;
        z[i] = f.out.rate_rad_s(last) / std::sqrt(f.out.variance_rad2_per_s2(last));
        if (!(std::abs(z[i]) < 6.0)) {
          std::printf("long_run: FAIL %s: error %g rad/s is %g predicted std at epoch %lld\n", f.label.c_str(),
                      f.out.rate_rad_s(last), z[i], static_cast<long long>(done));
          ++failures;
        }
        f.max_abs_z = std::max(f.max_abs_z, std::abs(z[i]));
      }
      const double rss = RssMiB();
      if (done <= warmup) {
        rss_baseline = std::max(rss_baseline, rss);
      } else if (rss > rss_baseline + 4.0) {
        std::printf("long_run: FAIL RSS %.1f MiB at epoch %lld, more than 4 MiB above the %.1f MiB after warm-up\n",
                    rss, static_cast<long long>(done), rss_baseline);
        ++failures;
      }
      rss_max = std::max(rss_max, rss);
      std::printf("%12lld %9.1f %10.3e %11.3e %11.3e %11.3e %9.3f %9.3f %9.3f\n", static_cast<long long>(done), rss,
                  max_eig / min_eig, min_eig, asym, fusers[0].out.variance_rad2_per_s2(n - 1), z[0], z[1], z[2]);
      std::fflush(stdout);
    }
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  const double rss_end = RssMiB();
  std::printf("long_run: %lld epochs in %.1f s wall (%.3g epochs/s overall); simulator %.1f s (%.3g epochs/s)\n",
              static_cast<long long>(done), wall, static_cast<double>(done) / wall, sim_seconds,
              static_cast<double>(done) / sim_seconds);
  for (const auto& f : fusers) {
    std::printf("long_run: %-10s %.1f s in UpdateBatch (%.3g epochs/s), non-finite outputs %lld, max |z| at checkpoints %.3f\n",
                f.label.c_str(), f.seconds, static_cast<double>(done) / f.seconds, static_cast<long long>(f.non_finite),
                f.max_abs_z);
    if (f.non_finite != 0) ++failures;
    if (f.fuser->epochs() != done) {
      std::printf("long_run: FAIL %s counted %lld epochs\n", f.label.c_str(), static_cast<long long>(f.fuser->epochs()));
      ++failures;
    }
  }
  std::printf("long_run: RSS after warm-up (<= epoch %lld) %.1f MiB, max %.1f MiB, end %.1f MiB\n",
              static_cast<long long>(warmup), rss_baseline, rss_max, rss_end);
  if (rss_end > rss_baseline + 4.0) {
    std::printf("long_run: FAIL memory grew by %.1f MiB\n", rss_end - rss_baseline);
    ++failures;
  }
  std::printf("long_run: %s\n", failures == 0 ? "OK" : "FAILED");
  return failures == 0 ? 0 : 1;
}
