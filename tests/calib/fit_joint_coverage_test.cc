// Are the joint fit's reported standard errors honest? (slow: 24 records of the 6-gyro array.)
//
// Every accuracy check of the joint fit elsewhere (fit_joint_test, compare_test, demo_test) is scaled by
// the SE the fit reports itself; an inflated SE would make them pass for a bad fit. Here the SEs are
// scored against the simulated truth over K = 24 independent records (seeds 2000..2023, N = 2^19, the
// reference array of MATH.md §8, overlapping octave scales, default options), per parameter class:
// the diagonal R_d,ii, the diagonal Q_d,ii, the off-diagonal Q_d,ij (as reported: lifted and shrunk) and
// the OLC drift 1/(1'Q_d^-1 1).
//
// Statistics and their tolerances (n = K x entries trials of a class, z = (estimate - truth) / SE):
//   coverage of +-2 SE: for Gaussian z with the right SE, P = 0.9545; the count is Binomial(n, P)
//     if the trials are independent, so the observed fraction has SE sqrt(P (1 - P) / n): 0.0174 for
//     n = 144 (6 entries x 24), 0.0110 for n = 360 (15 off-diagonal entries x 24), 0.0425 for n = 24
//     (the drift). The check is fraction >= P - 4 SE.
//   coverage of +-1 SE (nominal 0.6827, SE sqrt(0.6827 x 0.3173 / n) = 0.0388 for n = 144): two-sided
//     within 4 SE. This is the check that sees inflated SEs: +-2 SE coverage saturates at 1, but an SE
//     inflated by 30 % moves +-1 SE coverage to 0.82 (3.5 SE of n = 144 above nominal).
//   mean of z^2: chi^2_n / n, mean 1, SD sqrt(2 / n) = 0.118 for n = 144 (0.075 for n = 360): within 4 SD.
// Measured on this run (for the record, not used by the checks): coverage +-2 SE / +-1 SE / mean z^2 =
// R 0.944 / 0.667 / 1.03, Q_ii 0.924 / 0.701 / 1.16, Q_ij 0.967 / 0.703 / 0.87, drift 0.917 / 0.583 / 1.63.
// Release run time ~9 s on the 2-core CI machine.
// Independence: the records are independent; within a record the white-noise estimates of different
// gyros are nearly independent (R is diagonal), the Q_ii estimates are correlated through the full Q
// (their correlation inflates the spread of the pooled statistics above the binomial one, so the
// bounds hold with a somewhat higher false-alarm rate than the nominal 6e-5 per check).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

struct Scores {
  std::vector<double> z;
  void Add(double est, double se, double truth) { z.push_back((est - truth) / se); }
  double Coverage(double k) const {
    int in = 0;
    for (double v : z) in += std::abs(v) <= k ? 1 : 0;
    return static_cast<double>(in) / static_cast<double>(z.size());
  }
  double MeanZ2() const {
    double s = 0;
    for (double v : z) s += v * v;
    return s / static_cast<double>(z.size());
  }
};

void CheckClass(const char* name, const Scores& s, bool check_one_se) {
  const double n = static_cast<double>(s.z.size());
  const double c2 = s.Coverage(2.0), c1 = s.Coverage(1.0), z2 = s.MeanZ2();
  std::printf("%-10s n = %3.0f  coverage(+-2 SE) %.3f  coverage(+-1 SE) %.3f  mean z^2 %.3f\n", name, n, c2, c1, z2);
  const double p2 = 0.9545, p1 = 0.6827;
  EXPECT_GE(c2, p2 - 4.0 * std::sqrt(p2 * (1 - p2) / n)) << name;
  if (check_one_se) {
    EXPECT_NEAR(c1, p1, 4.0 * std::sqrt(p1 * (1 - p1) / n)) << name;
    EXPECT_NEAR(z2, 1.0, 4.0 * std::sqrt(2.0 / n)) << name;
  }
}

TEST(JointFitCoverage, ReportedStandardErrorsCoverTheTruth) {
  const ArrayNoiseModel truth = ReferenceSixGyroModel();
  const Eigen::MatrixXd R = truth.R_per_sample(), Q = truth.Q_per_sample();
  auto drift = InverseOnesQuadratic(Q);
  ASSERT_TRUE(drift.ok());
  const std::int64_t n = std::int64_t{1} << 19;
  auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
  ASSERT_TRUE(m.ok());
  Scores r_diag, q_diag, q_off, olc;
  std::vector<double> eff;
  constexpr int kSeeds = 24;
  GyroRecord rec;
  rec.samples.resize(6, n);
  rec.sample_period_s = truth.sample_period_s();
  rec.gyro_names = truth.gyro_names();
  for (int s = 0; s < kSeeds; ++s) {
    SimulatorOptions so;
    so.seed = 2000 + static_cast<std::uint64_t>(s);
    auto sim = ArraySimulator::Create(truth, so);
    ASSERT_TRUE(sim.ok());
    sim->Generate(rec.samples);
    auto set = ComputeAllanCovariance(rec, AllanEstimator::kOverlapping, *m);
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    auto fit = FitJoint(*set, {});
    ASSERT_TRUE(fit.ok()) << fit.status().ToString();
    ASSERT_TRUE(fit->standard_errors_available);
    for (int i = 0; i < 6; ++i) {
      r_diag.Add(fit->r_d(i, i), fit->r_d_stderr(i, i), R(i, i));
      q_diag.Add(fit->q_d(i, i), fit->q_d_stderr(i, i), Q(i, i));
      for (int j = i + 1; j < 6; ++j) q_off.Add(fit->q_d(i, j), fit->q_d_stderr(i, j), Q(i, j));
    }
    olc.Add(fit->olc_drift_d, fit->olc_drift_d_stderr, *drift);
    auto e = DriftEfficiency(fit->q_d, Q);
    ASSERT_TRUE(e.ok()) << e.status().ToString();
    eff.push_back(*e);
  }
  CheckClass("R_d,ii", r_diag, true);
  CheckClass("Q_d,ii", q_diag, true);
  CheckClass("Q_d,i<j", q_off, true);
  CheckClass("OLC drift", olc, false);   // n = 24: only the +-2 SE lower bound (0.785) is informative
  // Issue 4's target for the default joint fit, drift efficiency 0.85, as a mean over the 24 records:
  // Monte Carlo (calib_montecarlo 64 19) gives a per-record mean 0.901 and sd 0.065, so the 24-record
  // mean has SE 0.013 and falls below 0.85 with probability ~7e-5 (3.8 SE) for a correct fit.
  double mean_eff = 0;
  for (double e : eff) mean_eff += e / static_cast<double>(eff.size());
  std::printf("drift efficiency: mean %.4f over %zu records, min %.4f\n", mean_eff, eff.size(),
              *std::min_element(eff.begin(), eff.end()));
  EXPECT_GE(mean_eff, 0.85);
}

}  // namespace
}  // namespace vgyro
