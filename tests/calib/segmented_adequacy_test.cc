// Segment-pooled Allan statistics and model adequacy (issue 13 item 1 with issue 12 item 1):
//  (a) the exact covariance of the pooled estimate (vgyro/allan/segmented_allan.h) against a Monte Carlo of the
//      pooled estimates, entry by entry, across pairs and scales, and through the chi-square it implies;
//  (b) the goodness-of-fit test (calib/adequacy.h) on segment-pooled sets: calibrated for the true family, and
//      "misfit" for a wrong one (white-noise correlations the default fit leaves out; no random walk).
// All seeds fixed. Labelled slow (tests/calib/CMakeLists.txt): ~10 s in Release, Monte Carlo.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/calib/adequacy.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

// T = 0.01 s; per-sample white variance ~1e-6 (rad/s)^2 and random-walk variance ~1e-10 (rad/s)^2 per sample,
// tau0 = sqrt(3 R_d/Q_d) ~ 170 samples. correlated_white: R_d with off-diagonal entries (white-noise
// correlations 0.1 .. 0.25), which the default joint fit (diagonal R, the paper's family) cannot represent.
ArrayNoiseModel Model(int g, bool correlated_white) {
  Eigen::MatrixXd rd(3, 3), qd(3, 3);
  rd << 1.0, 0.3, 0.1, 0.3, 1.5, 0.2, 0.1, 0.2, 0.8;
  qd << 1.0, 0.4, 0.0, 0.4, 2.0, 0.5, 0.0, 0.5, 1.5;
  if (!correlated_white) rd = Eigen::MatrixXd(rd.diagonal().asDiagonal());
  rd = rd.topLeftCorner(g, g).eval() * 1e-6;
  qd = qd.topLeftCorner(g, g).eval() * 1e-10;
  const double T = 0.01;
  const std::vector<std::string> names = {"a", "b", "c"};
  auto m = ArrayNoiseModel::Create(T, rd * T, qd / T, std::vector<std::string>(names.begin(), names.begin() + g));
  EXPECT_TRUE(m.ok()) << m.status().ToString();
  return *m;
}

struct SegmentedRecord {
  GyroRecord record;
  std::vector<SampleSegment> segments;
};

// `lengths` pieces separated by dropped stretches of `gap` samples (the record holds the gaps too).
SegmentedRecord Simulate(const ArrayNoiseModel& model, const std::vector<std::int64_t>& lengths, std::int64_t gap,
                         std::uint64_t seed) {
  SegmentedRecord s;
  std::int64_t at = 0;
  for (std::int64_t n : lengths) {
    at += gap;
    s.segments.push_back({at, at + n});
    at += n;
  }
  SimulatorOptions so;
  so.seed = seed;
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok());
  s.record.samples.resize(model.num_gyros(), at);
  sim->Generate(s.record.samples);
  s.record.sample_period_s = model.sample_period_s();
  s.record.gyro_names = model.gyro_names();
  return s;
}

// S segment lengths, uniform on [lo, hi].
std::vector<std::int64_t> RandomLengths(int S, std::int64_t lo, std::int64_t hi, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<std::int64_t> len(lo, hi);
  std::vector<std::int64_t> out;
  for (int s = 0; s < S; ++s) out.push_back(len(rng));
  return out;
}

StatusOr<AllanCovarianceSet> PooledSet(const SegmentedRecord& s, AllanEstimator est) {
  VGYRO_ASSIGN_OR_RETURN(auto m, MakeSegmentScales("octave", SegmentLengths(s.segments), est));
  return ComputeSegmentedAllanCovariance(s.record, s.segments, est, m);
}

// (a) Monte Carlo of the pooled estimates: R = 1500 records (fixed seeds) of a 2-gyro array (white + random walk,
// both correlated across gyros) cut into 5 segments of unequal length (1200 .. 5000 samples; scales up to
// m = 2048, which only the longest segment supports). Every pooled entry AC_ij(m), i <= j, is one coordinate
// x_e (E = 3 K of them); W = the code's exact covariance of the pooled estimate under the true model
// (ComputePooledKernelTable + AllanEstimateCovariance).
//
// Tolerances, from the Monte Carlo's own sampling error:
//  * Covariance element (e, f), variances included: the MC estimate is the mean over replicates of
//    u_r = (x_re - mu_e)(x_rf - mu_f) (true means mu known: E[AC(m)] = R_d/m + Q_d m/3), so its standard
//    error is sd(u)/sqrt(R), sd(u) the sample sd of u over the replicates (for a variance, e = f, this is
//    sqrt((mu4 - sigma^4)/R), the sampling error of a variance including the estimates' excess kurtosis, which
//    is large at the long scales where few terms enter). |MC - W| < 4.5 SE for each of the E(E+1)/2 elements:
//    two-sided Gaussian tail 6.8e-6 each, family-wise < 6.8e-6 * 528 = 3.6e-3 (per estimator).
//  * chi2_r = x_r' W^-1 x_r (the quantity the adequacy test sums): E[chi2] = tr(W^-1 Cov x) = E exactly when
//    W is right, whatever the distribution. Its MC mean has SE = sd(chi2)/sqrt(R); |mean - E| < 4 SE
//    (two-sided 6.3e-5). The same check with the kernel of one contiguous record of the same total length (what
//    treating the pooled set as one record would use) must fail: it is what makes the check able to fail.
// (A kernel that ignores the count weights, equal weights 1/S per segment, over-predicts the short-scale
// variances by ~25 %: the element check then fails at z = -5 .. -8; checked by hand when this test was written.)
TEST(SegmentedAllanMonteCarlo, PooledCovarianceMatchesMonteCarloOfThePooledEstimates) {
  const ArrayNoiseModel model = Model(2, /*correlated_white=*/true);
  const Eigen::MatrixXd rd = model.R_per_sample(), qd = model.Q_per_sample();
  const std::vector<std::int64_t> lengths = {3000, 5000, 1200, 4100, 2500};
  std::int64_t total = 0;
  for (std::int64_t n : lengths) total += n;
  const int reps = 1500;
  for (AllanEstimator est : {AllanEstimator::kOverlapping, AllanEstimator::kNonOverlapping}) {
    auto m = MakeSegmentScales("octave", lengths, est);
    ASSERT_TRUE(m.ok()) << m.status().ToString();
    ASSERT_GE(m->size(), 10u);
    const auto entries = AllanEntries(2, m->size());
    const int E = static_cast<int>(entries.size());
    Eigen::MatrixXd X(reps, E);  // x_re - mu_e
    for (int r = 0; r < reps; ++r) {
      const SegmentedRecord s = Simulate(model, lengths, 300, 20000 + static_cast<std::uint64_t>(r));
      auto set = ComputeSegmentedAllanCovariance(s.record, s.segments, est, *m);
      ASSERT_TRUE(set.ok()) << set.status().ToString();
      for (int e = 0; e < E; ++e) {
        const AllanEntry& en = entries[static_cast<size_t>(e)];
        const Eigen::MatrixXd mean = AllanCovarianceMean(rd, qd, (*m)[static_cast<size_t>(en.scale)]);
        X(r, e) = set->ac[static_cast<size_t>(en.scale)](en.i, en.j) - mean(en.i, en.j);
      }
    }
    const Eigen::MatrixXd W = AllanEstimateCovariance(ComputePooledKernelTable(est, lengths, *m), rd, qd, entries);
    int bad = 0;
    double worst = 0.0;
    for (int e = 0; e < E; ++e) {
      for (int f = e; f < E; ++f) {
        const Eigen::ArrayXd u = X.col(e).array() * X.col(f).array();
        const double mc = u.mean();
        const double se = std::sqrt((u - mc).square().sum() / (reps - 1) / reps);
        const double z = (mc - W(e, f)) / se;
        worst = std::max(worst, std::abs(z));
        if (std::abs(z) >= 4.5) {
          ++bad;
          ADD_FAILURE() << AllanEstimatorName(est) << ": Cov(m=" << (*m)[entries[e].scale] << " (" << entries[e].i
                        << "," << entries[e].j << "), m=" << (*m)[entries[f].scale] << " (" << entries[f].i << ","
                        << entries[f].j << ")): MC " << mc << " exact " << W(e, f) << ", z = " << z;
        }
        if (bad > 10) return;
      }
    }
    // chi2 of each replicate against the exact pooled covariance, and against the contiguous kernel.
    auto mean_chi2 = [&](const Eigen::MatrixXd& cov, double* se) {
      Eigen::LLT<Eigen::MatrixXd> llt(cov);
      EXPECT_EQ(llt.info(), Eigen::Success);
      Eigen::VectorXd c(reps);
      for (int r = 0; r < reps; ++r) c(r) = llt.matrixL().solve(X.row(r).transpose()).squaredNorm();
      const double mean = c.mean();
      *se = std::sqrt((c.array() - mean).square().sum() / (reps - 1) / reps);
      return mean;
    };
    double se = 0.0, se_naive = 0.0;
    const double chi2 = mean_chi2(W, &se);
    EXPECT_NEAR(chi2, E, 4.0 * se) << AllanEstimatorName(est) << ": mean chi2 against the pooled covariance";
    const Eigen::MatrixXd W_naive = AllanEstimateCovariance(ComputeKernelTable(est, total, *m), rd, qd, entries);
    const double chi2_naive = mean_chi2(W_naive, &se_naive);
    EXPECT_GT(std::abs(chi2_naive - E), 4.0 * se_naive)
        << AllanEstimatorName(est) << ": the contiguous kernel should not match the pooled estimates";
    RecordProperty(std::string(AllanEstimatorName(est)) + "_worst_z", std::to_string(worst));
    RecordProperty(std::string(AllanEstimatorName(est)) + "_mean_chi2",
                   std::to_string(chi2) + " (E = " + std::to_string(E) + ", contiguous kernel " +
                       std::to_string(chi2_naive) + ")");
  }
}

// (b) Adequacy on one segment-pooled record per family (fixed seeds), through CalibrateAllanSet (the path
// `vgyro calibrate --segments` takes). Under the model the p-value is uniform on (0, 1) (asymptotically; the
// calibration below measures it), so a correct test fails this record's check p in (1e-3, 1 - 1e-3) with
// probability 2e-3 per record. A p below 1e-3 would be a false alarm; above 1 - 1e-3 an inflated covariance
// (a chi2 far below its dof).
void ExpectAdequateOnTheTrueFamily(const ArrayNoiseModel& model, const CalibrationOptions& opt, std::uint64_t seed) {
  const SegmentedRecord s = Simulate(model, RandomLengths(25, 3000, 5000, seed), 700, seed + 1);
  auto set = PooledSet(s, AllanEstimator::kOverlapping);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_FALSE(set->segment_lengths.empty());
  auto cal = CalibrateAllanSet(*set, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->adequacy.has_value()) << "adequacy not assessed on a segment-pooled set";
  const AdequacyResult& a = *cal->adequacy;
  EXPECT_GT(a.p_value, 1e-3) << a.Summary(set->gyro_names);
  EXPECT_LT(a.p_value, 1.0 - 1e-3) << a.Summary(set->gyro_names);
  EXPECT_TRUE(a.adequate) << a.Summary(set->gyro_names);
  EXPECT_EQ(a.se_inflation, 1.0);
  // dof: 6 pairs x K scales minus the 3 + 6 (diagonal R) or 6 + 6 (full R) parameters.
  EXPECT_EQ(a.dof, 6 * static_cast<int>(set->num_scales()) - cal->summary.num_parameters);
}

TEST(SegmentedAdequacy, TrueFamilyDiagonalWhiteNoiseIsAdequate) {
  ExpectAdequateOnTheTrueFamily(Model(3, /*correlated_white=*/false), CalibrationOptions{}, 77);
}

TEST(SegmentedAdequacy, TrueFamilyCorrelatedWhiteNoiseWithFullRIsAdequate) {
  CalibrationOptions opt;
  opt.joint.full_r = true;
  ExpectAdequateOnTheTrueFamily(Model(3, /*correlated_white=*/true), opt, 77);
}

// Wrong families on segment-pooled records, both flagged misfit:
//  * correlated white noise (R_d off-diagonals 0.3, 0.1, 0.2 of diagonals 1, 1.5, 0.8) fitted with the default
//    diagonal R: the shortest scales' cross-Allan covariances ~ R_ij/m are left unexplained. This is the record
//    (25 segments, seeds 77/78) behind the chi2/dof = 134 of the integration: measured 133.9 segmented, and 94 on
//    a contiguous record of the same model and length, i.e. a real misfit, not a pooled-covariance defect.
//  * no random walk: the true family's fitted R_d with Q_d = 0, tested against the same pooled set.
// The threshold: misfit at the default significance 0.01 (p < 0.01); both chi2 are hundreds of times their dof.
TEST(SegmentedAdequacy, WrongFamiliesAreMisfit) {
  const ArrayNoiseModel model = Model(3, /*correlated_white=*/true);
  const SegmentedRecord s = Simulate(model, RandomLengths(25, 3000, 5000, 77), 700, 78);
  auto set = PooledSet(s, AllanEstimator::kOverlapping);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  CalibrationOptions diag;
  diag.require_identified_q = false;  // the misfit un-identifies RRW where its inflated SE allows zero
  auto cal = CalibrateAllanSet(*set, diag);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  ASSERT_TRUE(cal->adequacy.has_value()) << "adequacy not assessed on a segment-pooled set";
  EXPECT_FALSE(cal->adequacy->adequate) << cal->adequacy->Summary(set->gyro_names);
  EXPECT_GT(cal->adequacy->chi2 / cal->adequacy->dof, 10.0);
  EXPECT_GT(cal->adequacy->se_inflation, 1.0);
  // The worst scale is the shortest (white-noise correlations dominate there).
  ASSERT_FALSE(cal->adequacy->worst_scales.empty());
  EXPECT_EQ(cal->adequacy->worst_scales.front(), 0);

  CalibrationOptions full;
  full.joint.full_r = true;
  auto good = CalibrateAllanSet(*set, full);
  ASSERT_TRUE(good.ok()) << good.status().message();
  ASSERT_TRUE(good->joint.has_value());
  const int g = set->num_gyros();
  auto white_only = AssessAdequacy(*set, good->joint->r_d, Eigen::MatrixXd::Zero(g, g), {}, g * (g + 1) / 2);
  ASSERT_TRUE(white_only.ok()) << white_only.status().ToString();
  EXPECT_FALSE(white_only->adequate) << white_only->Summary(set->gyro_names);
  EXPECT_GT(white_only->chi2 / white_only->dof, 10.0);
}

// Calibration over seeds: 100 records of the diagonal-R family, each 25 segments of 3000-5000 samples, fitted
// with the default joint fit. Measured when written (200 seeds): mean chi2/dof 1.011, alarms at p < 0.01 3.5 %
// (25 segments) and 5.0 % (5 segments of 8000-20000), p deciles 0.07 .. 0.93.
//  * mean chi2/dof within 4 SE of 1: SE = sample sd of chi2/dof over the records / sqrt(100) (~0.019 for
//    dof = 57); two-sided 6.3e-5. An inflated or deflated pooled covariance (e.g. a factor 1.2) moves it by 10 SE.
//  * false alarms <= 10 of 100: the target is a rate <= 5 %; if the rate were exactly 5 %, more than
//    10 alarms would have probability 1.1 % (binomial tail), at the measured 3.5 % it is 0.05 %.
TEST(SegmentedAdequacy, FalseAlarmRateOnSegmentedRecords) {
  const ArrayNoiseModel model = Model(3, /*correlated_white=*/false);
  const int runs = 100;
  int alarms = 0;
  Eigen::VectorXd ratio(runs);
  for (int r = 0; r < runs; ++r) {
    const std::uint64_t seed = 3000 + static_cast<std::uint64_t>(r);
    const SegmentedRecord s = Simulate(model, RandomLengths(25, 3000, 5000, seed), 700, seed + 100000);
    auto set = PooledSet(s, AllanEstimator::kOverlapping);
    ASSERT_TRUE(set.ok()) << set.status().ToString();
    CalibrationOptions opt;
    opt.require_identified_q = false;
    auto cal = CalibrateAllanSet(*set, opt);
    ASSERT_TRUE(cal.ok()) << cal.status().message();
    ASSERT_TRUE(cal->adequacy.has_value());
    alarms += cal->adequacy->adequate ? 0 : 1;
    ratio(r) = cal->adequacy->chi2 / cal->adequacy->dof;
  }
  const double mean = ratio.mean();
  const double se = std::sqrt((ratio.array() - mean).square().sum() / (runs - 1) / runs);
  EXPECT_NEAR(mean, 1.0, 4.0 * se) << "mean chi2/dof over " << runs << " segmented records";
  EXPECT_LE(alarms, 10) << "false alarms in " << runs << " segmented records";
  RecordProperty("mean_chi2_per_dof", std::to_string(mean) + " +- " + std::to_string(se));
  RecordProperty("false_alarms", alarms);
}

}  // namespace
}  // namespace vgyro
