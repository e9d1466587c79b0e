// Monte Carlo of the calibration on the 6-gyro reference array (MATH.md §8), and timings.
//
//   calib_montecarlo [SEEDS [LOG2N [TAUS]]] accuracy table, paper vs joint (default 24 seeds, N = 2^20,
//                                           joint scales TAUS = the library default "octave")
//   calib_montecarlo --speed G N            time one joint calibration (statistics + fit) of a
//                                           G-gyro array (G = 6: the reference; else a 2-factor array)
//   calib_montecarlo --factor-mc G N SEEDS  efficiency of paper / projected paper / joint variants on
//                                           the 2-factor array over SEEDS seeds (100, 101, ...)
//   calib_montecarlo --joint-factor-mc ARRAY G N SEEDS [auto|factor]  the joint fit with a factor Q
//                                           against the joint full-Q fit on the same records (ARRAY:
//                                           six | factor | design); with the calibration of Q's
//                                           standard errors (z per entry, ZStats) and of the OLC drift
//                                           (OlcZ: the in-sample c' Q_hat c and the predicted drift, each
//                                           in its SE, against c' Q c, c the fitted weights); ZDIAG=1
//                                           per seed and gyro: z, D_i / Q_ii and the SE against the full fit's
//   calib_montecarlo --whittle-mc ARRAY G N SEEDS [joint]  the whittle fit (QSTRUCT, RANK, FULLR, TAPER
//                                           from the environment; SEED0 the first seed; RANKCRIT=aic the
//                                           factor rank by AIC), with the same
//                                           ZStats and OlcZ
//   calib_montecarlo --diagnose G N SEED    one 2-factor record: eigenvalues of the fitted Q against the
//                                           truth, and the fit started and weighted at the truth
// Environment: VGYRO_ORACLE=1 makes the accuracy table's joint row use oracle weights (the estimator
// covariance at the true model, one reweighting); LW=D (diagnose) sets lifted_weights_damping.
//
// Figures per mode, over the seeds:
//   efficiency   [1/(1'Q^-1 1)] / (c_hat' Q c_hat), c_hat the OLC weights of the fitted Q, true Q
//   rel. err R   mean over gyros of |R_hat_ii - R_ii| / R_ii
//   rel. err Q   mean over all entries of |Q_hat_ij - Q_ij| / sqrt(Q_ii Q_jj) (scaled so that small
//                off-diagonal entries do not dominate)
//   coverage     fraction of (seed, gyro) with |Q_hat_ii - Q_ii| <= 2 SE(Q_hat_ii) (joint only)
// Paper mode: the paper's non-overlapping octave estimator; "paper+ovl": the same algorithm fed with
// the overlapping estimator (MATH.md §8 quotes 0.94 for it). Joint: the library default;
// "joint+nov": with the non-overlapping estimator; "joint-shr": without the correlation shrinkage.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <sys/resource.h>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include "factor_array.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/paper.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/calib/whittle_stream.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/large_reference_array.h"
#include "vgyro/models/simulator.h"

namespace {

using vgyro::AllanEstimator;

// A floor for a single-seed efficiency check, from the Monte-Carlo sample: z = log(1 - eff) is
// modelled as normal (eff <= 1 with a long lower tail), and the floor 1 - exp(mean_z + 4 sd_z) is
// undercut by a correct fit with probability 3e-5 under that model. Also printed: the sample minimum
// (an estimate of the 1/(K+1) quantile).
std::string LowerTailFloor(const std::vector<double>& eff) {
  std::vector<double> z;
  for (double e : eff) z.push_back(std::log(std::max(1e-12, 1.0 - e)));
  if (z.size() < 2) return "";
  double m = 0, ss = 0;
  for (double v : z) m += v / static_cast<double>(z.size());
  for (double v : z) ss += (v - m) * (v - m);
  const double sd = std::sqrt(ss / static_cast<double>(z.size() - 1));
  char buf[160];
  std::snprintf(buf, sizeof(buf), "log(1-eff) mean %.3f sd %.3f -> 4-sd floor %.3f", m, sd, 1.0 - std::exp(m + 4 * sd));
  return buf;
}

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
    double ss = 0.0;
    for (double x : eff) ss += (x - mean(eff)) * (x - mean(eff));
    const double se = eff.size() > 1 ? std::sqrt(ss / static_cast<double>(eff.size() - 1) / eff.size()) : 0.0;
    std::printf("%-10s runs %3zu  eff mean %.4f (se %.4f)  min %.4f  max %.4f  relerr R %.4f  relerr Q %.4f", name,
                eff.size(), mean(eff), se, *std::min_element(eff.begin(), eff.end()),
                *std::max_element(eff.begin(), eff.end()), mean(rel_r), mean(rel_q));
    if (coverage_total > 0) std::printf("  coverage(Q_ii +-2SE) %.3f", double(covered) / coverage_total);
    std::printf("  %s", LowerTailFloor(eff).c_str());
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

// Calibration of the reported standard errors of Q over the seeds: z = (Q_hat - Q_true) / SE per
// entry (diagonal and off-diagonal separately), mean z^2 (1 when the SEs are right) with its SE from
// the spread of the per-seed means (the entries of one seed are correlated), mean z (bias), the
// fraction of |z| > 2 (0.046 for a normal z), and per entry the Monte-Carlo sd of Q_hat and its RMS
// error about the truth against the RMS of the reported SE (averaged over the entries: 1 when right).
struct ZStats {
  std::vector<Eigen::MatrixXd> q, se;
  void Add(const Eigen::MatrixXd& q_hat, const Eigen::MatrixXd& q_se) {
    q.push_back(q_hat);
    se.push_back(q_se);
  }
  void Print(const char* name, const Eigen::MatrixXd& Q) const {
    const size_t S = q.size();
    if (S < 2) return;
    const int g = static_cast<int>(Q.rows());
    for (int diag = 1; diag >= 0; --diag) {
      std::vector<double> seed_z2(S, 0.0);
      double sz = 0, big = 0, cnt = 0, r_sd = 0, r_rms = 0, n_ent = 0;
      for (int i = 0; i < g; ++i) {
        for (int j = 0; j <= i; ++j) {
          if ((i == j) != (diag == 1)) continue;
          double m = 0, ss = 0, mse = 0, se2 = 0;
          for (size_t s = 0; s < S; ++s) m += q[s](i, j) / static_cast<double>(S);
          for (size_t s = 0; s < S; ++s) {
            const double z = (q[s](i, j) - Q(i, j)) / se[s](i, j);
            seed_z2[s] += z * z;
            sz += z;
            big += std::abs(z) > 2.0 ? 1.0 : 0.0;
            cnt += 1.0;
            ss += (q[s](i, j) - m) * (q[s](i, j) - m);
            mse += (q[s](i, j) - Q(i, j)) * (q[s](i, j) - Q(i, j));
            se2 += se[s](i, j) * se[s](i, j);
          }
          r_sd += std::sqrt(ss / static_cast<double>(S - 1)) / std::sqrt(se2 / static_cast<double>(S));
          r_rms += std::sqrt(mse / static_cast<double>(S)) / std::sqrt(se2 / static_cast<double>(S));
          n_ent += 1.0;
        }
      }
      if (n_ent == 0) continue;
      double m = 0, ss = 0;
      for (double& v : seed_z2) {
        v /= n_ent;
        m += v / static_cast<double>(S);
      }
      for (double v : seed_z2) ss += (v - m) * (v - m);
      std::printf("  %-30s %s: mean z^2 %.3f (se %.3f)  mean z %+.3f  P(|z|>2) %.3f  sd_MC/SE %.3f  rmse/SE %.3f  "
                  "(%zu seeds x %d entries)\n",
                  name, diag ? "diag   " : "offdiag", m, std::sqrt(ss / static_cast<double>(S - 1) / S), sz / cnt,
                  big / cnt, r_sd / n_ent, r_rms / n_ent, S, static_cast<int>(n_ent));
    }
  }
};

// Calibration of the OLC drift's prediction over the seeds: the drift the fitted weights c_hat really have,
// D = c_hat' Q_true c_hat, against (a) "in-sample": the reported c_hat' Q_hat c_hat = 1/(1'Q_hat^-1 1) with its
// first-order SE (what vgyro reported before), and (b) "predicted": PredictOlcDrift's in_sample + 2 tr(MC) with
// its SE. z = (reported - D) / SE; mean z^2 (1 when calibrated) with its SE from the spread of z^2 over the
// seeds, mean z (bias), P(|z| > 2) (0.046 for a normal z), and the mean of reported / D.
struct OlcZ {
  std::vector<double> z_in, z_pred, r_in, r_pred;
  // All in the same units (per sample or SI).
  void Add(double in_sample, double in_se, double predicted, double predicted_se, double truth) {
    if (!(in_se > 0.0) || !(predicted_se > 0.0) || !(truth > 0.0)) return;
    z_in.push_back((in_sample - truth) / in_se);
    z_pred.push_back((predicted - truth) / predicted_se);
    r_in.push_back(in_sample / truth);
    r_pred.push_back(predicted / truth);
  }
  void Add(const Eigen::MatrixXd& q_hat, double in_se, double predicted, double predicted_se, const Eigen::MatrixXd& q) {
    auto c = vgyro::OlcWeights(q_hat);
    if (!c.ok()) return;
    Add(1.0 / q_hat.ldlt().solve(Eigen::VectorXd::Ones(q.rows())).sum(), in_se, predicted, predicted_se,
        c->dot(q * *c));
  }
  static void Line(const char* name, const char* what, const std::vector<double>& z, const std::vector<double>& r) {
    const size_t n = z.size();
    if (n < 2) return;
    double m2 = 0, m1 = 0, big = 0, mr = 0;
    for (size_t k = 0; k < n; ++k) {
      m2 += z[k] * z[k] / n;
      m1 += z[k] / n;
      big += (std::abs(z[k]) > 2.0 ? 1.0 : 0.0) / n;
      mr += r[k] / n;
    }
    double ss = 0;
    for (double v : z) ss += (v * v - m2) * (v * v - m2);
    std::printf("  OLC drift %-22s %-10s mean z^2 %8.3f (se %7.3f)  mean z %+7.3f  P(|z|>2) %.3f  reported/true %.4f  "
                "(%zu seeds)\n",
                name, what, m2, std::sqrt(ss / static_cast<double>(n - 1) / n), m1, big, mr, n);
  }
  void Print(const char* name) const {
    Line(name, "in-sample", z_in, r_in);
    Line(name, "predicted", z_pred, r_pred);
  }
};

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

vgyro::ArrayNoiseModel FactorArray(int g) { return vgyro::TwoFactorArray(g).Model(); }

// The factor array sampled directly, O(N g) (the general simulator costs O(N g^2)): the bias is
// b_k = F f_k + e_k with f, e independent random walks; point-sampled (the interval-average term
// Q T^2/(6 tau) is negligible at these scales).
vgyro::GyroRecord SimulateFactorArray(int g, std::int64_t n, std::uint64_t seed) {
  vgyro::NormalRng rng(seed);
  const vgyro::TwoFactorArray fa(g);
  const Eigen::VectorXd r = fa.r, f0 = fa.f.col(0), f1 = fa.f.col(1), d = fa.d;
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


// The designed 28-gyro array of issue 16 (docs/calibration.md, "the designed 28-gyro array"):
// ReferenceLargeArrayModel, two common drift factors with widely varying loadings, correlated white noise.
vgyro::ArrayNoiseModel DesignedArray(int g, Eigen::MatrixXd* f_out = nullptr, Eigen::VectorXd* d_out = nullptr) {
  return vgyro::ReferenceLargeArrayModel(g, f_out, d_out);
}

// Any model with a factor-structured Q, sampled in O(N g^2) through Cholesky factors of R and Q.
vgyro::GyroRecord SimulateDesignedArray(const vgyro::ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed) {
  vgyro::NormalRng rng(seed);
  const int g = model.num_gyros();
  const Eigen::MatrixXd lr = model.R_per_sample().llt().matrixL(), lq = model.Q_per_sample().llt().matrixL();
  vgyro::GyroRecord rec;
  rec.samples.resize(g, n);
  rec.sample_period_s = model.sample_period_s();
  for (int i = 0; i < g; ++i) rec.gyro_names.push_back("g" + std::to_string(i));
  Eigen::VectorXd bias = Eigen::VectorXd::Zero(g), z(g), v(g);
  for (std::int64_t k = 0; k < n; ++k) {
    rng.FillNormal(z.data(), g);
    rng.FillNormal(v.data(), g);
    bias += lq * z;
    rec.samples.col(k) = bias + lr * v;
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


// Diagnosis of the joint fit on the factor array: the default fit, and the fit started (and weighted)
// at the true model, with the eigenvalues of the fitted Q in the true model's whitening basis.
int Diagnose(int g, std::int64_t n, std::uint64_t seed) {
  const vgyro::ArrayNoiseModel model = FactorArray(g);
  const vgyro::GyroRecord rec = SimulateFactorArray(g, n, seed);
  auto set = vgyro::ComputeAllanCovariance(rec, AllanEstimator::kOverlapping,
                                           *vgyro::MakeScales("octave", n, AllanEstimator::kOverlapping));
  if (!set.ok()) return 1;
  const Eigen::MatrixXd Q = model.Q_per_sample(), R = model.R_per_sample();
  auto report = [&](const char* what, const Eigen::MatrixXd& q_hat, const std::string& extra) {
    auto eff = vgyro::DriftEfficiency(q_hat, Q);
    Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(q_hat, Q);
    std::printf("%-22s eff %s  eig(Q_hat vs Q): min %.3g max %.3g  %s\n", what,
                eff.ok() ? std::to_string(*eff).c_str() : eff.status().message().c_str(), ges.eigenvalues().minCoeff(),
                ges.eigenvalues().maxCoeff(), extra.c_str());
  };
  auto pf = vgyro::FitPaper(*set);
  if (pf.ok()) report("paper", pf->q_d, "");
  vgyro::JointFitOptions jo;
  jo.compute_standard_errors = false;
  if (const char* w = std::getenv("LW")) {
    jo.lifted_weights = true;
    jo.lifted_weights_damping = std::atof(w);
  }
  auto t0 = std::chrono::steady_clock::now();
  auto jf = vgyro::FitJoint(*set, jo, pf.ok() ? &*pf : nullptr);
  if (jf.ok()) report("joint", jf->q_d, jf->summary.BriefReport());
  std::printf("  (%.2f s)\n", Seconds(t0));
  if (pf.ok()) {
    vgyro::PaperFitResult at_truth = *pf;
    at_truth.r_d = R;
    at_truth.q_d = Q;
    for (int i = 0; i < g; ++i) {
      at_truth.gyros[i].r_d = R(i, i);
      at_truth.gyros[i].q_d = Q(i, i);
    }
    jo.max_reweightings = 1;
    auto jt = vgyro::FitJoint(*set, jo, &at_truth);
    if (jt.ok()) report("joint, truth weights", jt->q_d, jt->summary.BriefReport());
  }
  return 0;
}

// Several seeds on the factor array: the efficiency of the paper fit (as is, and projected onto the
// PSD cone by clipping its eigenvalues at 1e-3 of the mean diagonal) and of joint-fit variants.
int FactorMonteCarlo(int g, std::int64_t n, int seeds) {
  const vgyro::ArrayNoiseModel model = FactorArray(g);
  const Eigen::MatrixXd Q = model.Q_per_sample();
  const char* names[] = {"paper", "paper, PSD-projected", "joint (default)", "joint, cone point", "joint, lift only"};
  std::vector<std::vector<double>> eff(5);
  std::vector<int> fail(5, 0);
  auto add = [&](int k, const Eigen::MatrixXd& q_hat) {
    auto e = vgyro::DriftEfficiency(q_hat, Q);
    if (e.ok()) eff[k].push_back(*e); else ++fail[k];
  };
  for (int s = 0; s < seeds; ++s) {
    const vgyro::GyroRecord rec = SimulateFactorArray(g, n, 100 + s);
    auto set = vgyro::ComputeAllanCovariance(rec, AllanEstimator::kOverlapping,
                                             *vgyro::MakeScales("octave", n, AllanEstimator::kOverlapping));
    auto pf = vgyro::FitPaper(*set);
    if (!set.ok() || !pf.ok()) return 1;
    add(0, pf->q_d);
    {
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(pf->q_d);
      const double floor = 1e-3 * pf->q_d.diagonal().cwiseMax(0.0).mean();
      add(1, es.eigenvectors() * es.eigenvalues().cwiseMax(floor).asDiagonal() * es.eigenvectors().transpose());
    }
    for (int v = 0; v < 3; ++v) {
      vgyro::JointFitOptions jo;
      jo.compute_standard_errors = false;
      if (v == 1) jo.lift_unresolved = false;  // the least-squares point on the PSD cone
      if (v >= 1) jo.shrink_correlations = false;
      auto jf = vgyro::FitJoint(*set, jo, &*pf);
      if (jf.ok()) add(2 + v, jf->q_d); else ++fail[2 + v];
    }
  }
  std::printf("factor array g = %d, N = %lld, %d seeds\n", g, static_cast<long long>(n), seeds);
  for (int k = 0; k < 5; ++k) {
    std::vector<double> v = eff[k];
    std::sort(v.begin(), v.end());
    double mean = 0;
    for (double x : v) mean += x;
    mean = v.empty() ? 0 : mean / v.size();
    std::printf("  %-24s mean %.3f  median %.3f  min %.3f  (no weights: %d)  %s\n", names[k], mean,
                v.empty() ? 0 : v[v.size() / 2], v.empty() ? 0 : v.front(), fail[k], LowerTailFloor(v).c_str());
  }
  // The default joint fit must always give OLC weights (its Q is positive definite by construction).
  if (fail[2] > 0) std::printf("calib_montecarlo: FAIL the default joint fit gave no weights %d times\n", fail[2]);
  return fail[2] > 0 ? 1 : 0;
}


// The information limit of a factor-model fit at the truth: E[eff] ~ E[1/(1+x)] (PredictedDriftEfficiency;
// *first_order: 1 - E[x] = 1 - s tr(M Cov(Q c))) with Cov
// the inverse Fisher information of (F lower trapezoidal, D, R full or diagonal) for the Whittle
// likelihood of N samples (the default taper and bins, without a record: E I_b = S_b). Any regular
// estimator of the factor model has at least this loss to first order; a value far from 1 (or
// negative) says the record is too short for the asymptotics, i.e. for any method.
struct LimitTail {
  double p_below_08 = 0.0, sd = 0.0, q05 = 0.0;  // P(eff < 0.8), sd and 5 % quantile of eff at the limit
};
double FactorInformationLimit(std::int64_t n, const Eigen::MatrixXd& f0, const Eigen::VectorXd& d,
                              const Eigen::MatrixXd& r, bool full_r, double* first_order = nullptr,
                              LimitTail* tail = nullptr) {
  const int g = static_cast<int>(f0.rows()), k = static_cast<int>(f0.cols());
  const std::int64_t L = n - 1, K = (L - 1) / 2;
  const double tf = vgyro::WhittleOptions().taper_fraction;
  const int bins = vgyro::WhittleOptions().frequency_bins;
  std::vector<double> h(static_cast<size_t>(L), 1.0);
  const std::int64_t w = static_cast<std::int64_t>(std::floor(tf * static_cast<double>(L) / 2.0));
  for (std::int64_t t = 0; t < w; ++t) {
    const double sn = std::sin(M_PI * (t + 0.5) / (2.0 * w));
    h[t] = h[L - 1 - t] = sn * sn;
  }
  double s2 = 0, s4 = 0, d2 = h[0] * h[0] + h[L - 1] * h[L - 1];
  for (std::int64_t t = 0; t < L; ++t) {
    s2 += h[t] * h[t];
    s4 += h[t] * h[t] * h[t] * h[t];
    if (t + 1 < L) d2 += (h[t + 1] - h[t]) * (h[t + 1] - h[t]);
  }
  const double omr = d2 / (2 * s2), kappa = static_cast<double>(L) * s4 / (s2 * s2);
  std::vector<std::int64_t> edges{1};
  const double lk = std::log(static_cast<double>(K) + 1.0);
  for (int j = 1; j <= bins; ++j) {
    const auto e = static_cast<std::int64_t>(std::llround(std::exp(lk * j / bins)));
    if (e > edges.back()) edges.push_back(std::min<std::int64_t>(e, K + 1));
  }
  if (edges.back() != K + 1) edges.push_back(K + 1);
  std::vector<double> cnt, a;
  for (size_t b = 0; b + 1 < edges.size(); ++b) {
    double sa = 0;
    for (std::int64_t q = edges[b]; q < edges[b + 1]; ++q) {
      const double sk = std::sin(M_PI * static_cast<double>(q) / static_cast<double>(L));
      sa += 2 * omr + 4 * (1 - omr) * sk * sk;
    }
    cnt.push_back(static_cast<double>(edges[b + 1] - edges[b]));
    a.push_back(sa / cnt.back());
  }
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(f0.transpose());
  const Eigen::MatrixXd F = Eigen::MatrixXd(qr.matrixQR().triangularView<Eigen::Upper>()).transpose().leftCols(k);
  Eigen::MatrixXd Q = F * F.transpose();
  Q.diagonal() += d;
  std::vector<Eigen::MatrixXd> dq, dr;
  const Eigen::MatrixXd z = Eigen::MatrixXd::Zero(g, g);
  for (int c = 0; c < k; ++c) {
    for (int i = c; i < g; ++i) {
      Eigen::MatrixXd m = z;
      m.row(i) += F.col(c).transpose();
      m.col(i) += F.col(c);
      dq.push_back(m);
      dr.push_back(z);
    }
  }
  for (int i = 0; i < g; ++i) {
    Eigen::MatrixXd m = z;
    m(i, i) = 1;
    dq.push_back(m);
    dr.push_back(z);
  }
  const int nq = static_cast<int>(dq.size());
  for (int j = 0; j < g; ++j) {
    for (int i = j; i < g; ++i) {
      if (!full_r && i != j) continue;
      Eigen::MatrixXd m = z;
      m(i, j) = m(j, i) = 1;
      dr.push_back(m);
      dq.push_back(z);
    }
  }
  const int np = static_cast<int>(dq.size());
  Eigen::GeneralizedSelfAdjointEigenSolver<Eigen::MatrixXd> ges(Q, r);
  const Eigen::MatrixXd V = ges.eigenvectors();
  const Eigen::VectorXd lam = ges.eigenvalues();
  Eigen::ArrayXXd c0 = Eigen::ArrayXXd::Zero(g, g), c1 = c0, c2 = c0;
  for (size_t b = 0; b < cnt.size(); ++b) {
    const Eigen::VectorXd si = (lam.array() + a[b]).inverse().matrix();
    const Eigen::ArrayXXd wt = cnt[b] * (si * si.transpose()).array();
    c0 += wt;
    c1 += a[b] * wt;
    c2 += a[b] * a[b] * wt;
  }
  std::vector<Eigen::ArrayXXd> tq, tr;
  for (int p = 0; p < np; ++p) {
    tq.push_back((V.transpose() * dq[p] * V).array());
    tr.push_back((V.transpose() * dr[p] * V).array());
  }
  Eigen::MatrixXd fi(np, np);
  for (int p = 0; p < np; ++p) {
    for (int q = p; q < np; ++q) {
      fi(p, q) = fi(q, p) = (c0 * tq[p] * tq[q] + c1 * (tq[p] * tr[q] + tr[p] * tq[q]) + c2 * tr[p] * tr[q]).sum();
    }
  }
  const Eigen::MatrixXd cov = kappa * fi.ldlt().solve(Eigen::MatrixXd::Identity(np, np));
  const int P = g * (g + 1) / 2;
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(P, nq);
  for (int p = 0; p < nq; ++p) {
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) J(vgyro::VechIndex(i, j, g), p) = dq[p](i, j);
    }
  }
  const Eigen::MatrixXd vc = J * cov.topLeftCorner(nq, nq) * J.transpose();
  if (tail != nullptr) {
    // The distribution of eff = 1/(1+x) at the limit: x = s u'Mu, u = dQ c ~ N(0, C) (vgyro/calib/fit.h),
    // sampled through the eigenvalues l_k of s C^1/2 M C^1/2 (x = sum l_k z_k^2); 2e5 draws, fixed seed.
    const Eigen::VectorXd one = Eigen::VectorXd::Ones(g);
    const Eigen::VectorXd qi1 = Q.ldlt().solve(one);
    const double s = qi1.sum();
    const Eigen::VectorXd c = qi1 / s;
    const Eigen::MatrixXd M = Q.ldlt().solve(Eigen::MatrixXd::Identity(g, g)) - qi1 * qi1.transpose() / s;
    Eigen::MatrixXd B = Eigen::MatrixXd::Zero(g, P);
    for (int j = 0; j < g; ++j) {
      for (int i = j; i < g; ++i) {
        B(i, vgyro::VechIndex(i, j, g)) += c(j);
        if (i != j) B(j, vgyro::VechIndex(i, j, g)) += c(i);
      }
    }
    const Eigen::MatrixXd C = B * vc * B.transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ec(0.5 * (C + C.transpose()));
    const Eigen::MatrixXd ch =
        ec.eigenvectors() * ec.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() * ec.eigenvectors().transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> ea(s * ch * M * ch);
    const Eigen::VectorXd l = ea.eigenvalues().cwiseMax(0.0);
    vgyro::NormalRng rng(12345);
    const int draws = 200000;
    std::vector<double> e(draws);
    for (int k = 0; k < draws; ++k) {
      double x = 0.0;
      for (int m = 0; m < g; ++m) {
        const double z = rng.Normal();
        x += l(m) * z * z;
      }
      e[k] = 1.0 / (1.0 + x);
    }
    std::sort(e.begin(), e.end());
    tail->p_below_08 = static_cast<double>(std::lower_bound(e.begin(), e.end(), 0.8) - e.begin()) / draws;
    tail->sd = 0.0;
    double m = 0.0;
    for (double v : e) m += v;
    m /= draws;
    for (double v : e) tail->sd += (v - m) * (v - m);
    tail->sd = std::sqrt(tail->sd / (draws - 1));
    tail->q05 = e[draws / 20];
  }
  if (first_order != nullptr) {
    // 1 - E[x] = 1 - s tr(M C) = 1 - excess / in_sample (vgyro/calib/fit.h).
    auto pd = vgyro::PredictOlcDrift(Q, vc);
    *first_order = pd.ok() ? 1.0 - pd->excess / pd->in_sample : std::nan("");
  }
  auto pe = vgyro::PredictedDriftEfficiency(Q, vc);
  return pe.ok() ? *pe : std::nan("");
}

// Whittle (spectral ML) against the joint fit on the same records: efficiency, predicted E[eff], time.
// ARRAY: "six" (MATH.md 8), "factor" (tests/factor_array.h), "design" (DesignedArray below).
int WhittleMonteCarlo(const std::string& array, int g, std::int64_t n, int seeds, bool with_joint) {
  const vgyro::ArrayNoiseModel model =
      array == "six" ? vgyro::ReferenceSixGyroModel() : array == "design" ? DesignedArray(g) : FactorArray(g);
  g = model.num_gyros();
  const Eigen::MatrixXd Q = model.Q_per_sample();
  if (array != "six") {
    // Per-sample F = F sqrt(T), D = D T.
    Eigen::MatrixXd f;
    Eigen::VectorXd d;
    if (array == "design") {
      DesignedArray(g, &f, &d);
    } else {
      const vgyro::TwoFactorArray fa(g);
      f = fa.f;
      d = fa.d;
    }
    const double T = model.sample_period_s();
    const bool full_r = std::getenv("FULLR") != nullptr && std::atoi(std::getenv("FULLR")) != 0;
    double first_order = 0.0;
    LimitTail tail;
    const double lim =
        FactorInformationLimit(n, f * std::sqrt(T), d * T, model.R_per_sample(), full_r, &first_order, &tail);
    std::printf("information limit of the rank-2 factor model at the truth, N = %lld (%s R): E[eff] ~ %.4f "
                "(E[1/(1+x)]; first order 1 - E[x]: %.4f); at the limit sd(eff) %.4f, 5 %% quantile %.4f, "
                "P(eff < 0.8) %.4f\n",
                static_cast<long long>(n), full_r ? "full" : "diagonal", lim, first_order, tail.sd, tail.q05,
                tail.p_below_08);
  }
  {
    // The drift gain the true model's weights give against the plain average (the efficiency's scale).
    const Eigen::VectorXd one = Eigen::VectorXd::Ones(g);
    std::printf("possible drift gain (true weights against the average): %.1f\n",
                one.dot(Q * one) / (g * g) * one.dot(Q.ldlt().solve(one)));
  }
  std::vector<double> ew, ej, pw, tw, tj, spec_t;
  ZStats z_whittle;
  OlcZ olc_whittle, olc_joint;
  const Eigen::MatrixXd Q_si = model.Q_rad2_per_s3();
  // The calibration's OLC drift (SI, after every inflation) against c_hat' Q c_hat.
  auto olc_add = [&](const vgyro::CalibrationResult& r, OlcZ* z) {
    if (!r.olc_available) return;
    z->Add(r.olc_drift_rad2_per_s3, r.olc_drift_stderr_rad2_per_s3, r.olc_drift_predicted_rad2_per_s3,
           r.olc_drift_predicted_stderr_rad2_per_s3, r.olc_weights.dot(Q_si * r.olc_weights));
  };
  std::vector<int> ranks;
  for (int s = 0; s < seeds; ++s) {
    // SEED0=k: the seeds from k (default 100, six: 1000).
    const std::uint64_t seed =
        (std::getenv("SEED0") ? std::strtoull(std::getenv("SEED0"), nullptr, 10) : (array == "six" ? 1000 : 100)) + s;
    const vgyro::GyroRecord rec = array == "six" ? Simulate(model, n, seed)
                                  : array == "design" ? SimulateDesignedArray(model, n, seed)
                                                      : SimulateFactorArray(g, n, seed);
    auto t0 = std::chrono::steady_clock::now();
    vgyro::CalibrationOptions opt;
    opt.method = vgyro::CalibrationMethod::kWhittle;
    opt.require_identified_q = false;
    if (const char* qs = std::getenv("QSTRUCT")) opt.whittle.q_structure = *vgyro::ParseQStructure(qs);
    if (std::getenv("FULLR")) opt.whittle.full_r = std::atoi(std::getenv("FULLR")) != 0;
    if (std::getenv("TAPER")) opt.whittle.taper_fraction = std::atof(std::getenv("TAPER"));
    if (std::getenv("RANK")) opt.whittle.factor_rank = std::atoi(std::getenv("RANK"));
    if (std::getenv("RANKCRIT") && std::string(std::getenv("RANKCRIT")) == "aic") {
      opt.whittle.rank_criterion = vgyro::WhittleOptions::RankCriterion::kAic;
    }
    double t_spec = 0.0;
    opt.progress = [&](const std::string& m) {
      if (t_spec == 0.0 && m.rfind("whittle fit", 0) == 0) t_spec = Seconds(t0);
    };
    auto cal = vgyro::CalibrateRecord(rec, opt);
    const double tw1 = Seconds(t0);
    if (!cal.ok() || !cal->whittle) {
      std::printf("seed %llu whittle failed: %s\n", static_cast<unsigned long long>(seed),
                  cal.ok() ? "no result" : cal.status().message().c_str());
      continue;
    }
    auto e = vgyro::DriftEfficiency(cal->whittle->q_d, Q);
    if (!e.ok()) std::printf("efficiency: %s\n", e.status().message().c_str());
    ew.push_back(e.ok() ? *e : 0.0);
    pw.push_back(cal->whittle->predicted_efficiency);
    if (cal->whittle->q_d_stderr.size() > 0 && cal->whittle->q_d_stderr.minCoeff() > 0.0) {
      z_whittle.Add(cal->whittle->q_d, cal->whittle->q_d_stderr);
    }
    olc_add(*cal, &olc_whittle);
    tw.push_back(tw1);
    spec_t.push_back(t_spec);
    ranks.push_back(cal->whittle->q_structure == "full" ? -1 : cal->whittle->factor_rank);
    std::printf("seed %llu whittle eff %.4f predicted %.4f (%s r=%d, chi2/dof %.3f) %.2f s (spectrum %.2f s)",
                static_cast<unsigned long long>(seed), ew.back(), pw.back(), cal->whittle->q_structure.c_str(),
                cal->whittle->factor_rank, cal->summary.chi2_per_dof, tw1, t_spec);
    if (std::getenv("VERBOSE")) {
      const vgyro::WhittleFitResult& wf = *cal->whittle;
      if (cal->whittle_mask) {
        std::printf("\n   mask: %d of %d bins kept (%lld of %lld frequencies)", cal->whittle_mask->bins_kept,
                    cal->whittle_mask->bins_total, static_cast<long long>(cal->whittle_mask->frequencies_kept),
                    static_cast<long long>(cal->whittle_mask->frequencies_total));
      }
      std::printf("; R %s", wf.r_d.isDiagonal() ? "diagonal" : "full");
      if (wf.q_structure == "factor") {
        // Specific variances against the diagonal of Q (a Heywood case shows as a tiny ratio).
        const Eigen::ArrayXd ratio = wf.specific_d.array() / wf.q_d.diagonal().array();
        std::printf("\n   D_i / Q_ii: min %.3g max %.3g", ratio.minCoeff(), ratio.maxCoeff());
      }
      for (const auto& c : cal->whittle->candidates) {
        std::printf("\n   %s r=%d nll %.3f p %d bic %.2f aic %.2f it %d conv %d pd %d", c.structure.c_str(), c.rank,
                    c.nll, c.num_parameters, c.bic, c.aic, c.iterations, c.converged ? 1 : 0,
                    c.q_positive_definite ? 1 : 0);
      }
      std::printf("\n  ");
    }
    if (with_joint) {
      t0 = std::chrono::steady_clock::now();
      vgyro::CalibrationOptions jo;
      jo.require_identified_q = false;
      auto cj = vgyro::CalibrateRecord(rec, jo);
      tj.push_back(Seconds(t0));
      auto e2 = cj.ok() ? vgyro::DriftEfficiency(cj->model.Q_per_sample(), Q) : vgyro::StatusOr<double>(0.0);
      ej.push_back(e2.ok() ? *e2 : 0.0);
      if (cj.ok()) olc_add(*cj, &olc_joint);
      std::printf("  joint eff %.4f %.2f s", ej.back(), tj.back());
    }
    std::printf("\n");
    std::fflush(stdout);
  }
  auto summary = [](const char* name, const std::vector<double>& v) {
    if (v.empty()) return;
    double m = 0, ss = 0;
    for (double x : v) m += x;
    m /= static_cast<double>(v.size());
    for (double x : v) ss += (x - m) * (x - m);
    const double se = v.size() > 1 ? std::sqrt(ss / static_cast<double>(v.size() - 1) / v.size()) : 0.0;
    std::printf("  %-22s mean %.4f (se %.4f)  min %.4f  max %.4f\n", name, m, se, *std::min_element(v.begin(), v.end()),
                *std::max_element(v.begin(), v.end()));
  };
  std::printf("array %s g = %d, N = %lld, %d seeds\n", array.c_str(), g, static_cast<long long>(n), seeds);
  summary("whittle efficiency", ew);
  summary("whittle predicted", pw);
  summary("whittle time s", tw);
  summary("  of which spectrum s", spec_t);
  summary("joint efficiency", ej);
  summary("joint time s", tj);
  std::printf("standard errors of Q (z = (Q_hat - Q) / SE):\n");
  z_whittle.Print("whittle", Q);
  std::printf("OLC drift of the fitted weights (CalibrateRecord, SI, after the misfit inflations):\n");
  olc_whittle.Print("whittle");
  olc_joint.Print("joint (default)");
  return 0;
}

// The joint fit with a factor-structured Q (JointFitOptions::q_structure = the last argument, default auto)
// against the joint full-Q fit on the same records and the same Allan covariances: efficiency, the
// chosen structure, and the CPU time of each fit. ARRAY as for --whittle-mc. Environment: FULLR=1 both
// fits with a full R; RANK=R the factor fit at this rank (QSTRUCT factor); FREW=1 factor_reweight; QLRT=1 the
// sequential likelihood-ratio rank criterion.
int JointFactorMonteCarlo(const std::string& array, int g, std::int64_t n, int seeds, const std::string& qs) {
  const vgyro::ArrayNoiseModel model =
      array == "six" ? vgyro::ReferenceSixGyroModel() : array == "design" ? DesignedArray(g) : FactorArray(g);
  g = model.num_gyros();
  const Eigen::MatrixXd Q = model.Q_per_sample();
  auto structure = vgyro::ParseQStructure(qs);
  if (!structure.ok()) return 2;
  std::vector<double> ef, ej, tf, tj, pf_eff, pj_eff;
  ZStats z_full, z_fac, z_fac_fit, z_fac_delta;
  OlcZ olc_full, olc_fac;
  for (int s = 0; s < seeds; ++s) {
    const std::uint64_t seed = (array == "six" ? 1000 : 100) + s;
    const vgyro::GyroRecord rec = array == "six" ? Simulate(model, n, seed)
                                  : array == "design" ? SimulateDesignedArray(model, n, seed)
                                                      : SimulateFactorArray(g, n, seed);
    auto set = vgyro::ComputeAllanCovariance(rec, AllanEstimator::kOverlapping,
                                             *vgyro::MakeScales("octave", n, AllanEstimator::kOverlapping));
    if (!set.ok()) return 1;
    auto pf = vgyro::FitPaper(*set);
    if (!pf.ok()) return 1;
    auto fit = [&](vgyro::QStructure q, double* cpu) {
      vgyro::JointFitOptions jo;
      jo.q_structure = q;
      if (std::getenv("QLRT")) jo.q_rank_criterion = vgyro::JointFitOptions::QRankCriterion::kSequentialLrt;
      if (std::getenv("FULLR")) jo.full_r = std::atoi(std::getenv("FULLR")) != 0;
      if (q != vgyro::QStructure::kFull && std::getenv("RANK")) jo.factor_rank = std::atoi(std::getenv("RANK"));
      if (q != vgyro::QStructure::kFull && std::getenv("FREW")) jo.factor_reweight = std::atoi(std::getenv("FREW")) != 0;
      const std::clock_t c0 = std::clock();
      auto jf = vgyro::FitJoint(*set, jo, &*pf);
      *cpu = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
      return jf;
    };
    double cj = 0.0, cf = 0.0;
    auto jfull = fit(vgyro::QStructure::kFull, &cj);
    auto jfac = fit(*structure, &cf);
    if (!jfull.ok() || !jfac.ok()) {
      std::printf("seed %llu: fit failed: %s\n", static_cast<unsigned long long>(seed),
                  (!jfull.ok() ? jfull.status() : jfac.status()).message().c_str());
      continue;
    }
    auto e1 = vgyro::DriftEfficiency(jfull->q_d, Q);
    auto e2 = vgyro::DriftEfficiency(jfac->q_d, Q);
    ej.push_back(e1.ok() ? *e1 : 0.0);
    ef.push_back(e2.ok() ? *e2 : 0.0);
    tj.push_back(cj);
    tf.push_back(cf);
    pj_eff.push_back(jfull->predicted_efficiency);
    pf_eff.push_back(jfac->predicted_efficiency);
    if (jfull->standard_errors_available) z_full.Add(jfull->q_d, jfull->q_d_stderr);
    // The OLC drift of the fitted weights against its value c_hat' Q c_hat under the true Q, in its SE.
    olc_full.Add(jfull->q_d, jfull->olc_drift_d_stderr, jfull->olc_drift_predicted_d, jfull->olc_drift_predicted_d_stderr, Q);
    olc_fac.Add(jfac->q_d, jfac->olc_drift_d_stderr, jfac->olc_drift_predicted_d, jfac->olc_drift_predicted_d_stderr, Q);
    if (std::getenv("ZDIAG") && jfac->q_structure == "factor") {
      // Per gyro: z of Q_ii (reported and as fitted), D_i / Q_ii, and the SE of Q_ii against the full fit's.
      std::printf("   lifted %d:", jfac->q_unresolved_directions);
      for (int i = 0; i < g; ++i) {
        std::printf(" [z %+.2f fit %+.2f D/Q %.3f se/se_full %.2f]", (jfac->q_d(i, i) - Q(i, i)) / jfac->q_d_stderr(i, i),
                    (jfac->q_d_fit(i, i) - Q(i, i)) / jfac->q_d_stderr(i, i), jfac->specific_d(i) / jfac->q_d(i, i),
                    jfac->q_d_stderr(i, i) / jfull->q_d_stderr(i, i));
      }
      std::printf("\n");
    }
    if (jfac->standard_errors_available) {
      z_fac.Add(jfac->q_d, jfac->q_d_stderr);
      z_fac_fit.Add(jfac->q_d_fit, jfac->q_d_stderr);
      if (jfac->q_d_cov.rows() == g * (g + 1) / 2) {
        // The delta method's SEs (q_d_cov: the code before issue 16 reported these for every entry).
        Eigen::MatrixXd se_delta(g, g);
        for (int j = 0; j < g; ++j) {
          for (int i = j; i < g; ++i) {
            const int v = vgyro::VechIndex(i, j, g);
            se_delta(i, j) = se_delta(j, i) = std::sqrt(std::max(0.0, jfac->q_d_cov(v, v)));
          }
        }
        z_fac_delta.Add(jfac->q_d, se_delta);
      }
    }
    std::printf("seed %llu joint full eff %.4f (pred %.4f, %.2f s CPU)  joint %s eff %.4f (pred %.4f, %s r=%d, %.2f s CPU)\n",
                static_cast<unsigned long long>(seed), ej.back(), pj_eff.back(), cj, qs.c_str(), ef.back(),
                pf_eff.back(), jfac->q_structure.c_str(), jfac->factor_rank, cf);
    if (std::getenv("VERBOSE")) {
      for (const auto& note : jfac->notes) std::printf("   note: %s\n", note.c_str());
      std::printf("   %s\n", jfac->summary.BriefReport().c_str());
    }
    std::fflush(stdout);
  }
  auto summary = [](const char* name, const std::vector<double>& v) {
    if (v.empty()) return;
    double m = 0, ss = 0;
    for (double x : v) m += x;
    m /= static_cast<double>(v.size());
    for (double x : v) ss += (x - m) * (x - m);
    const double se = v.size() > 1 ? std::sqrt(ss / static_cast<double>(v.size() - 1) / v.size()) : 0.0;
    std::printf("  %-26s mean %.4f (se %.4f)  min %.4f  max %.4f\n", name, m, se, *std::min_element(v.begin(), v.end()),
                *std::max_element(v.begin(), v.end()));
  };
  std::printf("array %s g = %d, N = %lld, %d seeds, joint q_structure %s vs full\n", array.c_str(), g,
              static_cast<long long>(n), seeds, qs.c_str());
  summary("joint full efficiency", ej);
  summary("joint full predicted", pj_eff);
  summary("joint full fit CPU s", tj);
  summary("joint factor efficiency", ef);
  summary("joint factor predicted", pf_eff);
  summary("joint factor fit CPU s", tf);
  std::printf("standard errors of Q (z = (Q_hat - Q) / SE):\n");
  z_full.Print("joint full", Q);
  z_fac.Print(("joint " + qs + " (reported q_d)").c_str(), Q);
  z_fac_delta.Print(("joint " + qs + " (delta-method SE)").c_str(), Q);
  z_fac_fit.Print(("joint " + qs + " (q_d_fit, no lift)").c_str(), Q);
  std::printf("OLC drift of the fitted weights (FitJoint, no misfit inflation):\n");
  olc_full.Print("joint full");
  olc_fac.Print(("joint " + qs).c_str());
  return 0;
}

long MaxRssMb() {
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024;
}

// Time the whittle calibration (spectrum, fit, whole CalibrateRecord) and its peak memory above the
// record; ARRAY six | factor | design. "joint" also times the default joint calibration (baseline).
int SpeedWhittle(const std::string& array, int g, std::int64_t n, bool with_joint, bool mask) {
  const vgyro::ArrayNoiseModel model =
      array == "six" ? vgyro::ReferenceSixGyroModel() : array == "design" ? DesignedArray(g) : FactorArray(g);
  g = model.num_gyros();
  const vgyro::GyroRecord rec = array == "six" ? Simulate(model, n, 1)
                                : array == "design" ? SimulateDesignedArray(model, n, 1)
                                                    : SimulateFactorArray(g, n, 1);
  const long rss_record = MaxRssMb();
  for (int rep = 0; rep < (g > 6 ? 1 : 3); ++rep) {
    auto t0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock();
    auto sp = vgyro::ComputeWhittleSpectrum(rec);
    const double t_sp = Seconds(t0), c_sp = double(std::clock() - c0) / CLOCKS_PER_SEC;
    if (!sp.ok()) return 1;
    t0 = std::chrono::steady_clock::now();
    c0 = std::clock();
    auto fit = vgyro::FitWhittle(*sp);
    const double t_fit = Seconds(t0), c_fit = double(std::clock() - c0) / CLOCKS_PER_SEC;
    if (!fit.ok()) return 1;
    t0 = std::chrono::steady_clock::now();
    c0 = std::clock();
    vgyro::CalibrationOptions opt;
    opt.method = vgyro::CalibrationMethod::kWhittle;
    opt.whittle.mask.enabled = mask;
    auto cal = vgyro::CalibrateRecord(rec, opt);
    const double t_cal = Seconds(t0), c_cal = double(std::clock() - c0) / CLOCKS_PER_SEC;
    if (!cal.ok()) return 1;
    auto eff = vgyro::DriftEfficiency(cal->model.Q_per_sample(), model.Q_per_sample());
    std::printf("whittle g = %d N = %lld: spectrum %.3f s (CPU %.3f), fit %.3f s (CPU %.3f), calibrate (all, with the "
                "report's Allan variances, frequency mask %s) %.3f s (CPU %.3f); efficiency %.4f predicted %.4f; Q %s "
                "r=%d; peak RSS %ld MB, of which record %ld MB\n",
                g, static_cast<long long>(n), t_sp, c_sp, t_fit, c_fit, mask ? "on" : "off", t_cal, c_cal,
                eff.ok() ? *eff : -1.0,
                cal->predicted_efficiency, cal->whittle->q_structure.c_str(), cal->whittle->factor_rank, MaxRssMb(),
                rss_record);
  }
  if (with_joint) {
    auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    vgyro::CalibrationOptions opt;
    auto cal = vgyro::CalibrateRecord(rec, opt);
    if (!cal.ok()) return 1;
    auto eff = vgyro::DriftEfficiency(cal->model.Q_per_sample(), model.Q_per_sample());
    std::printf("joint (baseline) g = %d: %.3f s (CPU %.3f), efficiency %.4f predicted %.4f\n", g, Seconds(t0),
                double(std::clock() - c0) / CLOCKS_PER_SEC, eff.ok() ? *eff : -1.0, cal->predicted_efficiency);
  }
  return 0;
}

// The whittle calibration of a record streamed in chunks (WhittleRecordStream: the record is never whole in
// memory), its time (the chunks' simulation excluded) and its peak RSS; "whole" then calibrates the same record
// whole (CalibrateRecord, the baseline of the same run; its record and peak come after the stream's).
int StreamWhittle(const std::string& array, int g, std::int64_t n, bool whole) {
  const vgyro::ArrayNoiseModel model =
      array == "six" ? vgyro::ReferenceSixGyroModel() : array == "design" ? DesignedArray(g) : FactorArray(g);
  g = model.num_gyros();
  vgyro::SimulatorOptions so;
  so.seed = 1;
  auto sim = vgyro::ArraySimulator::Create(model, so);
  if (!sim.ok()) return 1;
  vgyro::CalibrationOptions opt;
  opt.method = vgyro::CalibrationMethod::kWhittle;
  const long rss0 = MaxRssMb();
  auto stream = vgyro::WhittleRecordStream::Create(model.gyro_names(), model.sample_period_s(), n, opt);
  if (!stream.ok()) return 1;
  Eigen::MatrixXd chunk(g, 65536);
  double t_push = 0.0, c_push = 0.0;
  for (std::int64_t k = 0; k < n; k += chunk.cols()) {
    const Eigen::Index len = static_cast<Eigen::Index>(std::min<std::int64_t>(chunk.cols(), n - k));
    sim->Generate(chunk.leftCols(len));
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    if (!(*stream)->Push(chunk.leftCols(len)).ok()) return 1;
    t_push += Seconds(t0);
    c_push += double(std::clock() - c0) / CLOCKS_PER_SEC;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  auto cal = (*stream)->Finish();
  const double t_fin = Seconds(t0), c_fin = double(std::clock() - c0) / CLOCKS_PER_SEC;
  if (!cal.ok()) {
    std::fprintf(stderr, "stream: %s\n", cal.status().message().c_str());
    return 1;
  }
  auto eff = vgyro::DriftEfficiency(cal->model.Q_per_sample(), model.Q_per_sample());
  std::printf("whittle streamed g = %d N = %lld: push %.3f s (CPU %.3f), finish %.3f s (CPU %.3f), total %.3f s; "
              "efficiency %.4f predicted %.4f; Q %s r=%d; peak RSS %ld MB (%ld MB before the stream)\n",
              g, static_cast<long long>(n), t_push, c_push, t_fin, c_fin, t_push + t_fin, eff.ok() ? *eff : -1.0,
              cal->predicted_efficiency, cal->whittle->q_structure.c_str(), cal->whittle->factor_rank, MaxRssMb(), rss0);
  std::fflush(stdout);
  if (whole) {
    // The same record (the same seed), whole.
    auto sim2 = vgyro::ArraySimulator::Create(model, so);
    vgyro::GyroRecord rec;
    rec.samples.resize(g, n);
    rec.sample_period_s = model.sample_period_s();
    rec.gyro_names = model.gyro_names();
    for (std::int64_t k = 0; k < n; k += 65536) {
      const Eigen::Index len = static_cast<Eigen::Index>(std::min<std::int64_t>(65536, n - k));
      sim2->Generate(rec.samples.middleCols(k, len));
    }
    const auto t1 = std::chrono::steady_clock::now();
    const std::clock_t c1 = std::clock();
    auto w = vgyro::CalibrateRecord(rec, opt);
    if (!w.ok()) return 1;
    auto eff2 = vgyro::DriftEfficiency(w->model.Q_per_sample(), model.Q_per_sample());
    const double dq = (w->model.Q_per_sample() - cal->model.Q_per_sample()).cwiseAbs().maxCoeff() /
                      w->model.Q_per_sample().cwiseAbs().maxCoeff();
    std::printf("whittle whole (baseline) g = %d: %.3f s (CPU %.3f); efficiency %.4f; max |dQ| / max |Q| against the "
                "stream %.2e; peak RSS %ld MB\n",
                g, Seconds(t1), double(std::clock() - c1) / CLOCKS_PER_SEC, eff2.ok() ? *eff2 : -1.0, dq, MaxRssMb());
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
  if (argc >= 2 && std::string(argv[1]) == "--factor-mc") {
    return FactorMonteCarlo(argc > 2 ? std::atoi(argv[2]) : 12,
                            argc > 3 ? static_cast<std::int64_t>(std::atof(argv[3])) : 1000000,
                            argc > 4 ? std::atoi(argv[4]) : 16);
  }
  if (argc >= 2 && std::string(argv[1]) == "--speed-whittle") {
    // --speed-whittle ARRAY G N [joint] [nomask]  (nomask: the calibration with --no-frequency-mask)
    bool joint = false, mask = true;
    for (int a = 5; a < argc; ++a) {
      joint = joint || std::string(argv[a]) == "joint";
      mask = mask && std::string(argv[a]) != "nomask";
    }
    return SpeedWhittle(argc > 2 ? argv[2] : "factor", argc > 3 ? std::atoi(argv[3]) : 28,
                        argc > 4 ? static_cast<std::int64_t>(std::atof(argv[4])) : 10000000, joint, mask);
  }
  if (argc >= 2 && std::string(argv[1]) == "--stream-whittle") {
    // --stream-whittle ARRAY G N [whole]
    return StreamWhittle(argc > 2 ? argv[2] : "factor", argc > 3 ? std::atoi(argv[3]) : 28,
                         argc > 4 ? static_cast<std::int64_t>(std::atof(argv[4])) : 10000000,
                         argc > 5 && std::string(argv[5]) == "whole");
  }
  if (argc >= 2 && std::string(argv[1]) == "--whittle-mc") {
    // --whittle-mc ARRAY G N SEEDS [joint]
    return WhittleMonteCarlo(argc > 2 ? argv[2] : "factor", argc > 3 ? std::atoi(argv[3]) : 28,
                             argc > 4 ? static_cast<std::int64_t>(std::atof(argv[4])) : 1000000,
                             argc > 5 ? std::atoi(argv[5]) : 4, argc > 6 && std::string(argv[6]) == "joint");
  }
  if (argc >= 2 && std::string(argv[1]) == "--joint-factor-mc") {
    // --joint-factor-mc ARRAY G N SEEDS [auto|factor]
    return JointFactorMonteCarlo(argc > 2 ? argv[2] : "factor", argc > 3 ? std::atoi(argv[3]) : 12,
                                 argc > 4 ? static_cast<std::int64_t>(std::atof(argv[4])) : 1000000,
                                 argc > 5 ? std::atoi(argv[5]) : 4, argc > 6 ? argv[6] : "auto");
  }
  if (argc >= 2 && std::string(argv[1]) == "--diagnose") {
    const int g = argc > 2 ? std::atoi(argv[2]) : 28;
    const std::int64_t n = argc > 3 ? static_cast<std::int64_t>(std::atof(argv[3])) : 2000000;
    const std::uint64_t seed = argc > 4 ? std::strtoull(argv[4], nullptr, 10) : 1;
    return Diagnose(g, n, seed);
  }
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 24;
  const int log2n = argc > 2 ? std::atoi(argv[2]) : 20;
  const std::int64_t n = std::int64_t{1} << log2n;
  const std::string taus = argc > 3 ? argv[3] : "octave";
  const bool joint_only = argc > 4 && std::string(argv[4]) == "joint";
  const vgyro::ArrayNoiseModel truth = vgyro::ReferenceSixGyroModel();
  Stats paper, paper_ovl, joint, joint_nonovl, joint_noshrink;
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
    for (int e = 0; e < 3; ++e) {
      auto t0 = std::chrono::steady_clock::now();
      vgyro::CalibrationOptions opt;
      opt.taus = taus;
      if (e == 1 && joint_only) continue;
      if (e == 1) opt.estimator = AllanEstimator::kNonOverlapping;
      if (e == 2) opt.joint.shrink_correlations = false;
      Stats* st = e == 0 ? &joint : e == 1 ? &joint_nonovl : &joint_noshrink;
      if (std::getenv("VGYRO_ORACLE") != nullptr && e == 0) {
        // Oracle weights: one reweighting, the estimator covariance evaluated at the true model.
        auto set = vgyro::ComputeAllanCovariance(rec, AllanEstimator::kOverlapping,
                                                 *vgyro::MakeScales(taus, n, AllanEstimator::kOverlapping));
        auto pf = vgyro::FitPaper(*set);
        vgyro::PaperFitResult at_truth = *pf;
        at_truth.r_d = truth.R_per_sample();
        at_truth.q_d = truth.Q_per_sample();
        for (int i = 0; i < 6; ++i) at_truth.gyros[i].r_d = at_truth.r_d(i, i);
        vgyro::JointFitOptions jo;
        jo.max_reweightings = 1;
        auto jf = vgyro::FitJoint(*set, jo, &at_truth);
        if (jf.ok()) Score(jf->r_d, jf->q_d, jf->q_d_stderr, truth, Seconds(t0), st);
        continue;
      }
      auto cal = vgyro::CalibrateRecord(rec, opt);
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
  joint_noshrink.Print("joint-shr");
  if (joint.eff.size() == joint_noshrink.eff.size() && joint.eff.size() > 1) {
    // Paired over the same seeds: what the correlation shrinkage adds.
    const size_t k = joint.eff.size();
    double m = 0.0, ss = 0.0;
    for (size_t i = 0; i < k; ++i) m += joint.eff[i] - joint_noshrink.eff[i];
    m /= static_cast<double>(k);
    for (size_t i = 0; i < k; ++i) ss += std::pow(joint.eff[i] - joint_noshrink.eff[i] - m, 2);
    std::printf("joint - joint-shr, paired: %+.4f (se %.4f)\n", m, std::sqrt(ss / static_cast<double>(k - 1) / k));
  }
  // A joint calibration that fails, or gives a Q without OLC weights, is a defect (the paper fit may
  // legitimately return an indefinite Q): exit 1 so that the reduced run under ctest gates on it.
  const int joint_failures = joint.failures + joint_nonovl.failures + joint_noshrink.failures;
  if (joint_failures > 0) std::printf("calib_montecarlo: FAIL %d joint runs failed\n", joint_failures);
  return joint_failures > 0 ? 1 : 0;
}
