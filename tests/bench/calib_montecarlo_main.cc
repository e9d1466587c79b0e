// Monte Carlo of the calibration on the 6-gyro reference array (MATH.md §8), and timings.
//
//   calib_montecarlo [SEEDS [LOG2N [TAUS]]] accuracy table, paper vs joint (default 24 seeds, N = 2^20,
//                                           joint scales TAUS = the library default "octave")
//   calib_montecarlo --speed G N            time one joint calibration (statistics + fit) of a
//                                           G-gyro array (G = 6: the reference; else a 2-factor array)
//
// Figures per mode, over the seeds:
//   efficiency   [1/(1'Q^-1 1)] / (c_hat' Q c_hat), c_hat the OLC weights of the fitted Q, true Q
//   rel. err R   mean over gyros of |R_hat_ii - R_ii| / R_ii
//   rel. err Q   mean over all entries of |Q_hat_ij - Q_ij| / sqrt(Q_ii Q_jj) (scaled so that small
//                off-diagonal entries do not dominate)
//   coverage     fraction of (seed, gyro) with |Q_hat_ii - Q_ii| <= 2 SE(Q_hat_ii) (joint only)
// Paper mode: the paper's non-overlapping octave estimator; "paper+ovl": the same algorithm fed with
// the overlapping estimator (MATH.md §8 quotes 0.94 for it). Joint: the library default.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/paper.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace {

using vgyro::AllanEstimator;

struct Stats {
  std::vector<double> eff, rel_r, rel_q, time_s;
  int covered = 0, coverage_total = 0, failures = 0;
  void Print(const char* name) const {
    if (eff.empty()) {
      std::printf("%-10s no successful runs (%d failures)\n", name, failures);
      return;
    }
    auto mean = [](const std::vector<double>& v) {
      double s = 0;
      for (double x : v) s += x;
      return v.empty() ? 0.0 : s / static_cast<double>(v.size());
    };
    std::printf("%-10s runs %3zu  eff mean %.4f  min %.4f  max %.4f  relerr R %.4f  relerr Q %.4f", name, eff.size(),
                mean(eff), *std::min_element(eff.begin(), eff.end()), *std::max_element(eff.begin(), eff.end()),
                mean(rel_r), mean(rel_q));
    if (coverage_total > 0) std::printf("  coverage(Q_ii +-2SE) %.3f", double(covered) / coverage_total);
    std::printf("  time %.3f s/run", mean(time_s));
    if (failures > 0) std::printf("  failures %d", failures);
    std::printf("\n");
  }
};

void Score(const Eigen::MatrixXd& r_d, const Eigen::MatrixXd& q_d, const Eigen::MatrixXd& q_se,
           const vgyro::ArrayNoiseModel& truth, double secs, Stats* st) {
  const Eigen::MatrixXd R = truth.R_per_sample(), Q = truth.Q_per_sample();
  auto eff = vgyro::DriftEfficiency(q_d, Q);
  if (!eff.ok()) {
    ++st->failures;
    return;
  }
  st->eff.push_back(*eff);
  const int g = static_cast<int>(Q.rows());
  double er = 0, eq = 0;
  for (int i = 0; i < g; ++i) {
    er += std::abs(r_d(i, i) - R(i, i)) / R(i, i);
    for (int j = 0; j < g; ++j) eq += std::abs(q_d(i, j) - Q(i, j)) / std::sqrt(Q(i, i) * Q(j, j));
  }
  st->rel_r.push_back(er / g);
  st->rel_q.push_back(eq / (g * g));
  st->time_s.push_back(secs);
  if (q_se.size() > 0 && q_se.maxCoeff() > 0) {
    for (int i = 0; i < g; ++i) {
      ++st->coverage_total;
      if (std::abs(q_d(i, i) - Q(i, i)) <= 2.0 * q_se(i, i)) ++st->covered;
    }
  }
}

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

vgyro::GyroRecord Simulate(const vgyro::ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed) {
  vgyro::SimulatorOptions so;
  so.seed = seed;
  auto sim = vgyro::ArraySimulator::Create(model, so);
  if (!sim.ok()) {
    std::fprintf(stderr, "simulator: %s\n", sim.status().message().c_str());
    std::exit(1);
  }
  vgyro::GyroRecord rec;
  rec.samples.resize(model.num_gyros(), n);
  rec.sample_period_s = model.sample_period_s();
  rec.gyro_names = model.gyro_names();
  rec.kind = vgyro::InputKind::kRate;
  sim->Generate(rec.samples);
  return rec;
}

// A g-gyro array driven by two common drift factors plus individual drifts (MATH.md §3's example).
vgyro::ArrayNoiseModel FactorArray(int g) {
  vgyro::NormalRng rng(77);
  Eigen::MatrixXd R = Eigen::MatrixXd::Zero(g, g), F(g, 2);
  Eigen::VectorXd d(g);
  for (int i = 0; i < g; ++i) {
    R(i, i) = (0.5 + rng.Uniform()) * 1e-5;  // rad^2/s
    F(i, 0) = (0.8 + 0.4 * rng.Uniform()) * 1e-5;
    F(i, 1) = rng.Normal() * 1e-5;
    d(i) = (0.2 + 0.3 * rng.Uniform()) * 1e-10;
  }
  Eigen::MatrixXd Q = F * F.transpose();
  Q.diagonal() += d;
  auto m = vgyro::ArrayNoiseModel::Create(0.01, R, Q);
  if (!m.ok()) std::exit(1);
  return *m;
}

// The factor array sampled directly, O(N g) (the general simulator costs O(N g^2)): the bias is
// b_k = F f_k + e_k with f, e independent random walks; point-sampled (the interval-average term
// Q T^2/(6 tau) is negligible at these scales).
vgyro::GyroRecord SimulateFactorArray(int g, std::int64_t n, std::uint64_t seed) {
  vgyro::NormalRng rng(seed);
  vgyro::NormalRng rng_model(77);
  Eigen::VectorXd r(g), f0(g), f1(g), d(g);
  for (int i = 0; i < g; ++i) {  // same draws as FactorArray
    r(i) = (0.5 + rng_model.Uniform()) * 1e-5;
    f0(i) = (0.8 + 0.4 * rng_model.Uniform()) * 1e-5;
    f1(i) = rng_model.Normal() * 1e-5;
    d(i) = (0.2 + 0.3 * rng_model.Uniform()) * 1e-10;
  }
  const double T = 0.01;
  const Eigen::VectorXd sr = (r / T).cwiseSqrt(), sd = (d * T).cwiseSqrt();
  const double sf = std::sqrt(T);
  vgyro::GyroRecord rec;
  rec.samples.resize(g, n);
  rec.sample_period_s = T;
  for (int i = 0; i < g; ++i) rec.gyro_names.push_back("g" + std::to_string(i));
  Eigen::VectorXd e = Eigen::VectorXd::Zero(g), z(g), v(g);
  double a0 = 0, a1 = 0;
  for (std::int64_t k = 0; k < n; ++k) {
    rng.FillNormal(z.data(), g);
    rng.FillNormal(v.data(), g);
    e += sd.cwiseProduct(z);
    a0 += sf * rng.Normal();
    a1 += sf * rng.Normal();
    rec.samples.col(k) = a0 * f0 + a1 * f1 + e + sr.cwiseProduct(v);
  }
  return rec;
}

int Speed(int g, std::int64_t n) {
  const vgyro::ArrayNoiseModel model = g == 6 ? vgyro::ReferenceSixGyroModel() : FactorArray(g);
  auto t0 = std::chrono::steady_clock::now();
  const vgyro::GyroRecord rec = g == 6 ? Simulate(model, n, 1) : SimulateFactorArray(g, n, 1);
  std::printf("simulated g = %d, N = %lld in %.2f s\n", g, static_cast<long long>(n), Seconds(t0));
  for (int rep = 0; rep < (g > 6 ? 1 : 3); ++rep) {
    vgyro::CalibrationOptions opt;
    double t_stats = 0.0;
    t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    opt.progress = [&](const std::string& s) {
      if (s.rfind("paper fit", 0) == 0) t_stats = Seconds(t0);
    };
    auto cal = vgyro::CalibrateRecord(rec, opt);
    const double total = Seconds(t0);
    const double cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    if (!cal.ok()) {
      std::printf("calibration failed: %s\n", cal.status().message().c_str());
      return 1;
    }
    auto eff = vgyro::DriftEfficiency(cal->model.Q_per_sample(), model.Q_per_sample());
    auto eff_paper = vgyro::DriftEfficiency(cal->paper.q_d, model.Q_per_sample());
    std::printf("paper-mode start (same statistics): efficiency %s\n",
                eff_paper.ok() ? std::to_string(*eff_paper).c_str() : eff_paper.status().message().c_str());
    std::printf(
        "joint calibration g = %d N = %lld: wall %.3f s (statistics %.3f s, fits %.3f s), CPU %.3f s, efficiency "
        "%.4f; %s\n",
        g, static_cast<long long>(n), total, t_stats, total - t_stats, cpu, eff.ok() ? *eff : -1.0,
                cal->summary.BriefReport().c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc >= 2 && std::string(argv[1]) == "--speed") {
    const int g = argc > 2 ? std::atoi(argv[2]) : 6;
    const std::int64_t n = argc > 3 ? static_cast<std::int64_t>(std::atof(argv[3])) : (std::int64_t{1} << 20);
    return Speed(g, n);
  }
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 24;
  const int log2n = argc > 2 ? std::atoi(argv[2]) : 20;
  const std::int64_t n = std::int64_t{1} << log2n;
  const std::string taus = argc > 3 ? argv[3] : "octave";
  const bool joint_only = argc > 4 && std::string(argv[4]) == "joint";
  const vgyro::ArrayNoiseModel truth = vgyro::ReferenceSixGyroModel();
  Stats paper, paper_ovl, joint, joint_nonovl;
  for (int s = 0; s < seeds; ++s) {
    const vgyro::GyroRecord rec = Simulate(truth, n, 1000 + s);
    if (!joint_only) {
      auto t0 = std::chrono::steady_clock::now();
      vgyro::CalibrationOptions opt;
      opt.method = vgyro::CalibrationMethod::kPaper;
      opt.require_identified_q = false;
      auto cal = vgyro::CalibrateRecord(rec, opt);
      if (cal.ok()) {
        Score(cal->paper.r_d, cal->paper.q_d, Eigen::MatrixXd(), truth, Seconds(t0), &paper);
      } else {
        ++paper.failures;
      }
      t0 = std::chrono::steady_clock::now();
      opt.estimator = AllanEstimator::kOverlapping;
      cal = vgyro::CalibrateRecord(rec, opt);
      if (cal.ok()) {
        Score(cal->paper.r_d, cal->paper.q_d, Eigen::MatrixXd(), truth, Seconds(t0), &paper_ovl);
      } else {
        ++paper_ovl.failures;
      }
    }
    for (int e = 0; e < 2; ++e) {
      auto t0 = std::chrono::steady_clock::now();
      vgyro::CalibrationOptions opt;
      opt.taus = taus;
      if (e == 1 && joint_only) continue;
      if (e == 1) opt.estimator = AllanEstimator::kNonOverlapping;
      auto cal = vgyro::CalibrateRecord(rec, opt);
      Stats* st = e == 0 ? &joint : &joint_nonovl;
      if (cal.ok() && cal->joint) {
        Score(cal->joint->r_d, cal->joint->q_d, cal->joint->q_d_stderr, truth, Seconds(t0), st);
      } else {
        ++st->failures;
        if (!cal.ok()) std::fprintf(stderr, "seed %d: %s\n", 1000 + s, cal.status().message().c_str());
      }
    }
    std::fprintf(stderr, "seed %d done\n", 1000 + s);
  }
  std::printf("6-gyro reference array (MATH.md 8), N = 2^%d, %d seeds (1000..%d), joint scales %s\n", log2n, seeds,
              999 + seeds, taus.c_str());
  paper.Print("paper");
  paper_ovl.Print("paper+ovl");
  joint.Print("joint");
  joint_nonovl.Print("joint+nov");
  return 0;
}
