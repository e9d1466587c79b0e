// The joint fit with a factor-structured Q (JointFitOptions::q_structure, docs/calibration.md §2b):
// Q = F F' + diag(D) with F lower trapezoidal, the rank selected by BIC, the evidence reported, and the
// model JSON's factor keys.
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "factor_allan_set.h"
#include "factor_array.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/calib/fit.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

AllanCovarianceSet FactorSet(int g, std::int64_t n, std::uint64_t seed) { return testing::FactorAllanSet(g, n, seed); }

TEST(JointFactor, FixedRankGivesExactlyFFtPlusDWithLowerTrapezoidalF) {
  const int g = 8;
  const AllanCovarianceSet set = FactorSet(g, std::int64_t{1} << 18, 5);
  JointFitOptions opt;
  opt.q_structure = QStructure::kFactor;
  opt.factor_rank = 2;
  auto fit = FitJoint(set, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_EQ(fit->q_structure, "factor");
  EXPECT_EQ(fit->factor_rank, 2);
  ASSERT_EQ(fit->factor_loadings_d.rows(), g);
  ASSERT_EQ(fit->factor_loadings_d.cols(), 2);
  ASSERT_EQ(fit->specific_d.size(), g);
  EXPECT_EQ(fit->factor_loadings_d(0, 1), 0.0);  // lower trapezoidal: the rotation is fixed
  EXPECT_GE(fit->factor_loadings_d(0, 0), 0.0);
  EXPECT_GE(fit->factor_loadings_d(1, 1), 0.0);
  for (int i = 0; i < g; ++i) EXPECT_GT(fit->specific_d(i), 0.0);
  Eigen::MatrixXd q = fit->factor_loadings_d * fit->factor_loadings_d.transpose();
  q.diagonal() += fit->specific_d;
  EXPECT_LE((q - fit->q_d).norm(), 1e-12 * q.norm());
  EXPECT_TRUE(fit->q_candidates.size() == 1 && fit->q_candidates[0].rank == 2);
  // Standard errors through the Jacobian of F F' + diag(D): finite and positive on the diagonal.
  ASSERT_TRUE(fit->standard_errors_available);
  for (int i = 0; i < g; ++i) {
    EXPECT_GT(fit->q_d_stderr(i, i), 0.0);
    EXPECT_TRUE(std::isfinite(fit->q_d_stderr(i, i)));
  }
  auto w = OlcWeights(fit->q_d);
  EXPECT_TRUE(w.ok()) << w.status().message();
  // 2 + 2 * 8 - 1 + 8 parameters of Q: the summary counts theta, not the 36 entries.
  EXPECT_EQ(fit->summary.num_parameters, g + (2 * g - 1) + g);
}

// The true structure (rank 2) fitted on the 8-gyro factor array: each diagonal entry of Q within 4 of
// its standard errors. With correct SEs |z| > 4 has probability 6e-5 per entry, 5e-4 for the 8 entries
// of one seed; the test uses 3 fixed seeds. (Before issue 16's fix, with the delta method's SEs of
// Q_ii, the mean z^2 over these 24 entries was 1.98; the calibration itself is the next test.)
TEST(JointFactor, TrueRankRecoversQWithinItsStandardErrors) {
  const int g = 8;
  const Eigen::MatrixXd q_true = TwoFactorArray(g).Model().Q_per_sample();
  double sum_z2 = 0.0;
  int n = 0;
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    const AllanCovarianceSet set = FactorSet(g, std::int64_t{1} << 19, seed);
    JointFitOptions opt;
    opt.q_structure = QStructure::kFactor;
    opt.factor_rank = 2;
    auto fit = FitJoint(set, opt);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    for (int i = 0; i < g; ++i) {
      const double z = (fit->q_d(i, i) - q_true(i, i)) / fit->q_d_stderr(i, i);
      EXPECT_LT(std::abs(z), 4.0) << "seed " << seed << " gyro " << i;
      sum_z2 += z * z;
      ++n;
    }
  }
  std::printf("mean z^2 over %d diagonal entries: %.3f\n", n, sum_z2 / n);
}

// Issue 16: the SEs of Q's diagonal entries of the factor fit are calibrated. 30 fixed seeds (21..50)
// of the 8-gyro factor array at the true rank, N = 2^19; statistic: the mean over seeds of the per-seed
// mean z^2 of the 8 diagonal entries. Its per-seed sd is 0.44 (calib_montecarlo --joint-factor-mc, 60
// seeds, the same N; mean 0.839, se 0.057), so its SE over 30 seeds is 0.080 and the bounds are 4 SEs:
// above 1 + 0.32 the SEs are too small, below 0.839 - 0.32 far too large. Measured on these seeds:
// 0.977; with the delta method's SEs of Q_ii (the code before the fix) 1.921 (Monte Carlo 1.83, se 0.21).
TEST(JointFactor, DiagonalStandardErrorsAreCalibratedAtTheTrueRank) {
  const int g = 8;
  const Eigen::MatrixXd q_true = TwoFactorArray(g).Model().Q_per_sample();
  constexpr int kSeeds = 30;
  double mean_z2 = 0.0;
  for (int s = 0; s < kSeeds; ++s) {
    const std::uint64_t seed = 21 + static_cast<std::uint64_t>(s);
    const AllanCovarianceSet set = FactorSet(g, std::int64_t{1} << 19, seed);
    JointFitOptions opt;
    opt.q_structure = QStructure::kFactor;
    opt.factor_rank = 2;
    auto fit = FitJoint(set, opt);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    ASSERT_TRUE(fit->standard_errors_available) << seed;
    double z2 = 0.0;
    for (int i = 0; i < g; ++i) {
      const double z = (fit->q_d(i, i) - q_true(i, i)) / fit->q_d_stderr(i, i);
      z2 += z * z / g;
    }
    mean_z2 += z2 / kSeeds;
  }
  const double se = 0.44 / std::sqrt(static_cast<double>(kSeeds));
  std::printf("mean z^2 of the diagonal over %d seeds: %.3f (4 SE = %.3f)\n", kSeeds, mean_z2, 4.0 * se);
  EXPECT_LT(mean_z2, 1.0 + 4.0 * se);
  EXPECT_GT(mean_z2, 0.839 - 4.0 * se);
}

TEST(JointFactor, AutoReportsEveryCandidateAndChoosesTheLeastBic) {
  const int g = 8;
  const AllanCovarianceSet set = FactorSet(g, std::int64_t{1} << 18, 6);
  JointFitOptions opt;
  opt.q_structure = QStructure::kAuto;
  auto fit = FitJoint(set, opt);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  // Candidates: full, then ranks 0..4 (the Ledermann bound of 8 gyros: (8 - 4)^2 = 16 >= 12, (8 - 5)^2 < 13).
  ASSERT_EQ(fit->q_candidates.size(), 6u);
  EXPECT_EQ(fit->q_candidates[0].structure, "full");
  const double ln_n = std::log(fit->q_selection_n_eff);
  EXPECT_DOUBLE_EQ(fit->q_selection_n_eff, 36.0 * static_cast<double>(set.m.size()));
  int best = 0;
  for (size_t k = 0; k < fit->q_candidates.size(); ++k) {
    const JointQCandidate& c = fit->q_candidates[k];
    ASSERT_TRUE(c.ok) << k;
    EXPECT_NEAR(c.bic, c.chi2 + c.num_parameters * ln_n, 1e-9 * std::abs(c.bic));
    if (k > 0) {
      EXPECT_EQ(c.rank, static_cast<int>(k) - 1);
      EXPECT_EQ(c.num_parameters, g * c.rank - c.rank * (c.rank - 1) / 2 + g);
      EXPECT_EQ(c.lrt_dof, 36 - c.num_parameters);
    }
    if (c.bic < fit->q_candidates[static_cast<size_t>(best)].bic) best = static_cast<int>(k);
  }
  const JointQCandidate& chosen = fit->q_candidates[static_cast<size_t>(best)];
  EXPECT_EQ(fit->q_structure, chosen.structure);
  if (chosen.structure == "factor") {
    EXPECT_EQ(fit->factor_rank, chosen.rank);
  }
  bool noted = false;
  for (const auto& n : fit->notes) noted = noted || n.find("Q structure (auto, BIC") != std::string::npos;
  EXPECT_TRUE(noted);
}

TEST(JointFactor, FullIsTheDefaultAndRanksBeyondTheLedermannBoundAreRefused) {
  const int g = 6;
  const AllanCovarianceSet set = FactorSet(g, std::int64_t{1} << 16, 7);
  auto fit = FitJoint(set, {});
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_EQ(fit->q_structure, "full");
  EXPECT_TRUE(fit->q_candidates.empty());
  JointFitOptions opt;
  opt.q_structure = QStructure::kFactor;
  opt.factor_rank = 4;  // (6 - 4)^2 = 4 < 10
  auto refused = FitJoint(set, opt);
  EXPECT_EQ(refused.status().code(), StatusCode::kOutOfRange);  // exit 4: the data cannot support it
}

TEST(JointFactor, ModelJsonCarriesTheFactors) {
  const int g = 6;
  const ArrayNoiseModel truth = TwoFactorArray(g).Model();
  SimulatorOptions so;
  so.seed = 8;
  auto sim = ArraySimulator::Create(truth, so);
  ASSERT_TRUE(sim.ok());
  GyroRecord rec;
  rec.samples.resize(g, std::int64_t{1} << 17);
  rec.sample_period_s = truth.sample_period_s();
  rec.gyro_names = truth.gyro_names();
  sim->Generate(rec.samples);
  CalibrationOptions opt;
  opt.require_identified_q = false;
  opt.joint.q_structure = QStructure::kFactor;
  opt.joint.factor_rank = 1;
  auto cal = CalibrateRecord(rec, opt);
  ASSERT_TRUE(cal.ok()) << cal.status().message();
  const auto& fi = cal->model.fit_info();
  EXPECT_EQ(fi.q_structure, "factor");
  ASSERT_EQ(fi.q_factors.rows(), g);
  ASSERT_EQ(fi.q_factors.cols(), 1);
  // Q [rad^2/s^3] = F F' + diag(D) in SI units, as the model's Q (before any SE inflation: Q itself is
  // not rescaled by the adequacy check).
  Eigen::MatrixXd q = fi.q_factors * fi.q_factors.transpose();
  q.diagonal() += fi.q_specific;
  EXPECT_LE((q - cal->model.Q_rad2_per_s3()).norm(), 1e-9 * q.norm());
}

}  // namespace
}  // namespace vgyro
