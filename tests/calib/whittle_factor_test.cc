// Whittle fit of factor-structured Q on the factor arrays of tests/factor_array.h: rank selection,
// nested fits, Heywood safety (vgyro/calib/whittle.h, docs/calibration.md section 9). Label slow
// (~5 s CPU in Release, records of 2^21 x 10 and 2^18 x 28 samples).
#include <algorithm>
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "simulate_record.h"
#include "factor_array.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using testing::SimulateRecord;

// Two-factor 10-gyro array (tests/factor_array.h), N = 2^21, fixed seed 22.
// - Ranks 0 and 1 are rejected: the evidence for the second factor is large. This record gives
//   AIC(r1) - AIC(r2) = 172 (AIC(r0) - AIC(r2) = 375); the likelihood-ratio statistic
//   2 (NLL_1 - NLL_2) / kappa = 190 is a noncentral chi^2 with 9 dof, noncentrality ~ 180, sd
//   sqrt(2 (9 + 2 * 180)) ~ 27, so the margin of 20 (AIC difference = LR - 18) is > 5 sd below it.
// - The selected rank is 2 or 3: the rank is chosen by BIC (8 ln K = 116 for rank 3 over rank 2 here);
//   the earlier AIC added a spurious factor when the statistic of rank 3 against rank 2 exceeded 16
//   (probability 0.04 per record if it were chi^2_8; an extra factor's statistic is larger, see
//   FactorRankByBicFactorAgainstFullByAic). The assertion allows 3 so that the test checks the method,
//   not the seed.
// - Nested fits: rank r + 1 contains rank r, so its NLL at the optimum is not above rank r's (the
//   first version's fits did end above each other: Heywood cases and stalled scoring). Slack 1e-3.
// - Every specific variance is at or above its resolution floor and Q is positive definite with OLC
//   weights (the Heywood case D_i -> 0 made Q singular).
// - F is lower triangular and Q = F F' + diag(D).
TEST(WhittleFactor, SelectsTheFactorRankOfATwoFactorArray) {
  const TwoFactorArray fa(10);
  const ArrayNoiseModel model = fa.Model();
  const GyroRecord rec = SimulateRecord(model, 1 << 21, 22);
  WhittleOptions o;
  o.q_structure = QStructure::kAuto;
  auto sp = ComputeWhittleSpectrum(rec, o);
  ASSERT_TRUE(sp.ok());
  auto fit = FitWhittle(*sp, o);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_EQ(fit->q_structure, "factor");
  EXPECT_GE(fit->factor_rank, 2);
  EXPECT_LE(fit->factor_rank, 3);
  const WhittleCandidate* by_rank[8] = {nullptr};
  for (const auto& c : fit->candidates) {
    if (c.structure == "factor" && c.rank < 8) by_rank[c.rank] = &c;
  }
  ASSERT_NE(by_rank[0], nullptr);
  ASSERT_NE(by_rank[1], nullptr);
  ASSERT_NE(by_rank[2], nullptr);
  ASSERT_NE(by_rank[3], nullptr);
  EXPECT_GT(by_rank[1]->aic - by_rank[2]->aic, 20.0);
  EXPECT_GT(by_rank[0]->aic - by_rank[2]->aic, 20.0);
  for (int r = 0; r + 1 < 8 && by_rank[r + 1] != nullptr; ++r) {
    EXPECT_LE(by_rank[r + 1]->nll, by_rank[r]->nll + 1e-3) << "rank " << r + 1 << " ends above rank " << r;
    EXPECT_TRUE(by_rank[r]->q_positive_definite) << "rank " << r;
  }
  ASSERT_EQ(fit->factor_loadings_d.cols(), fit->factor_rank);
  // Lower-triangular loadings (rotation fixed).
  for (int j = 1; j < fit->factor_rank; ++j) {
    for (int i = 0; i < j; ++i) EXPECT_EQ(fit->factor_loadings_d(i, j), 0.0);
  }
  const Eigen::MatrixXd qf = fit->factor_loadings_d * fit->factor_loadings_d.transpose() +
                             Eigen::MatrixXd(fit->specific_d.asDiagonal());
  EXPECT_LT((qf - fit->q_d).norm(), 1e-12 * fit->q_d.norm());
  const double a_min = *std::min_element(sp->a.begin(), sp->a.end());
  for (int i = 0; i < 10; ++i) {
    // The floor uses the start's R; the fitted R_ii is within a few per cent of it.
    EXPECT_GE(fit->specific_d(i), 0.9 * o.specific_floor * a_min * fit->r_d(i, i)) << "gyro " << i;
  }
  EXPECT_TRUE(OlcWeights(fit->q_d).ok());
}

// Heywood safety on a record too short for the individual drifts (factor array g = 28, N = 2^18: the
// first version's factor fits put half the D_i at 1e-296 of the truth, Q singular, no weights). Every
// factor candidate must keep D_i above its floor and give a positive-definite Q with OLC weights.
TEST(WhittleFactor, FactorFitsOnAShortLargeArrayStayPositiveDefinite) {
  const TwoFactorArray fa(28);
  const GyroRecord rec = SimulateRecord(fa.Model(), 1 << 18, 5);
  WhittleOptions o;
  o.q_structure = QStructure::kFactor;
  auto sp = ComputeWhittleSpectrum(rec, o);
  ASSERT_TRUE(sp.ok());
  auto fit = FitWhittle(*sp, o);
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  for (const auto& c : fit->candidates) EXPECT_TRUE(c.q_positive_definite) << "rank " << c.rank;
  EXPECT_EQ(fit->q_structure, "factor");
  EXPECT_GT(fit->specific_d.minCoeff(), 0.0);
  auto c = OlcWeights(fit->q_d);
  EXPECT_TRUE(c.ok()) << c.status().message();
  auto e = DriftEfficiency(fit->q_d, fa.Model().Q_per_sample());
  EXPECT_TRUE(e.ok()) << e.status().message();
}

// The selection rule (fit_whittle.cc, docs/calibration.md section 7): the factor rank is the smallest BIC
// (2 NLL / kappa + p ln K) among the positive-definite factor candidates, and with kAuto that model against
// the unstructured Q by AIC; RankCriterion::kAic keeps the earlier rule (smallest AIC). On this record (the
// short 28-gyro array of the test above, seed 5) the two rank criteria disagree, so the BIC pass fails with
// the earlier rule (measured: BIC rank 0, AIC rank 2 = the truth; efficiency 0.517 against 0.533: on a
// record this short, 0.7 h, BIC's ln K underfits the factors, docs/calibration.md section 7).
TEST(WhittleFactor, FactorRankByBicFactorAgainstFullByAic) {
  const TwoFactorArray fa(28);
  const GyroRecord rec = SimulateRecord(fa.Model(), 1 << 18, 5);
  WhittleOptions o;
  auto sp = ComputeWhittleSpectrum(rec, o);
  ASSERT_TRUE(sp.ok());
  int chosen[2] = {-1, -1};
  for (const auto crit : {WhittleOptions::RankCriterion::kBic, WhittleOptions::RankCriterion::kAic}) {
    o.rank_criterion = crit;
    const bool by_bic = crit == WhittleOptions::RankCriterion::kBic;
    auto fit = FitWhittle(*sp, o);
    ASSERT_TRUE(fit.ok()) << fit.status().message();
    const WhittleCandidate* best_factor = nullptr;
    const WhittleCandidate* full = nullptr;
    for (const auto& c : fit->candidates) {
      if (!c.q_positive_definite) continue;
      if (c.structure == "full") {
        full = &c;
      } else if (best_factor == nullptr || (by_bic ? c.bic < best_factor->bic : c.aic < best_factor->aic)) {
        best_factor = &c;
      }
    }
    ASSERT_NE(best_factor, nullptr);
    if (full != nullptr && full->aic < best_factor->aic) {
      EXPECT_EQ(fit->q_structure, "full") << (by_bic ? "BIC" : "AIC");
    } else {
      EXPECT_EQ(fit->q_structure, "factor") << (by_bic ? "BIC" : "AIC");
      EXPECT_EQ(fit->factor_rank, best_factor->rank) << (by_bic ? "BIC" : "AIC");
    }
    chosen[by_bic ? 0 : 1] = fit->q_structure == "full" ? -2 : fit->factor_rank;
  }
  std::printf("selected: BIC rank %d, AIC rank %d (-2: full Q)\n", chosen[0], chosen[1]);
}

}  // namespace
}  // namespace vgyro
