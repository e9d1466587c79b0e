// Fault injection (issue 7): a stuck gyro, spikes, and a gyro that drops out and returns, on the 6-gyro
// reference array (MATH.md §8, T = 1 s). The fusers have no fault detector of their own: a NaN sample
// means "no measurement" (fuser.h), so a caller flags what its detector finds. These tests check that
//   1. with faults flagged, every fuser keeps running through them, uses exactly the healthy gyros at
//      every epoch, and its output stays within the predicted variance of that healthy subset
//      (Monte Carlo over independent replicates; tolerance from the standard error, below);
//   2. with faults not flagged, nothing breaks: a spike leaves the static combiners' other epochs
//      untouched (they are memoryless) and its effect on the Kalman filter dies out (slowly: see 2a); a
//      stuck gyro gives the static combiners exactly c_i * (stuck value) in place of c_i * y_i. Without
//      a detector the output is then of course not within the model's variance: flag faults.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/filters/static_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct Named {
  std::string label;
  FuserOptions options;
};

std::vector<Named> AllFusers() {
  std::vector<Named> v;
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc}) {
    FuserOptions o;
    o.kind = k;
    v.push_back({FuserKindName(k), o});
  }
  FuserOptions kf;
  kf.kind = FuserKind::kKalman;
  v.push_back({"kalman", kf});
  kf.kalman_steady_state = true;
  v.push_back({"kalman-ss", kf});
  return v;
}

bool IsKalman(const Named& n) { return n.options.kind == FuserKind::kKalman; }

// The faults, on N = 1500 epochs: gyro 4 (OLC weight 0.35) sticks at epoch 200 and stays stuck; gyro 0
// (weight 0.56) drops out for [400, 900) and returns; gyro 1 has spikes at 300, 600 and 1200.
constexpr Eigen::Index kN = 1500;
constexpr Eigen::Index kStuckAt = 200, kDropFrom = 400, kDropTo = 900;
const Eigen::Index kSpikes[] = {300, 600, 1200};

// Applies the faults to y (6 x N) and flags them, as a caller's detector would (a stuck gyro repeats
// its value exactly; the spikes are 1e4 standard deviations): every faulty sample becomes NaN.
void InjectFlaggedFaults(Eigen::MatrixXd* y) {
  for (Eigen::Index k = kStuckAt + 1; k < y->cols(); ++k) (*y)(4, k) = kNaN;
  for (Eigen::Index k = kDropFrom; k < kDropTo; ++k) (*y)(0, k) = kNaN;
  for (Eigen::Index k : kSpikes) (*y)(1, k) = kNaN;
}

std::uint64_t HealthyMask(Eigen::Index k) {
  std::uint64_t m = FullGyroMask(6);
  if (k > kStuckAt) m &= ~(std::uint64_t{1} << 4);
  if (k >= kDropFrom && k < kDropTo) m &= ~std::uint64_t{1};
  for (Eigen::Index s : kSpikes) {
    if (k == s) m &= ~(std::uint64_t{1} << 1);
  }
  return m;
}

Eigen::MatrixXd Simulate(const ArrayNoiseModel& model, std::uint64_t seed) {
  SimulatorOptions so;
  so.seed = seed;
  so.sampling = RandomWalkSampling::kPoint;  // b_0 = 0, Var(b_k) = k Q_d: the fusers' own model
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok());
  Eigen::MatrixXd y(model.num_gyros(), kN);
  sim->Generate(y);
  return y;
}

// 1. Flagged faults. Epochs where the z-scores are collected (one per fault state): all healthy but 4's
// stuck start, stuck, spike, dropout, dropout + spike, return, return + spike, end.
TEST(FaultInjection, FlaggedFaultsKeepOutputWithinHealthySubsetVariance) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const std::vector<Named> fusers = AllFusers();
  const Eigen::Index checks[] = {150, 250, 300, 500, 600, 899, 1000, 1200, 1499};
  constexpr int kChecks = sizeof(checks) / sizeof(checks[0]);
  // M independent replicates; at each check epoch z = output / sqrt(predicted variance) (the true rate is
  // 0) is N(0, 1) when the predicted variance is the true one, so mean(z^2) over M replicates has mean 1
  // and standard error sqrt(2 / M) = 0.088 for M = 256. Static combiners: |mean z^2 - 1| <= 4 SE.
  // The Kalman filter's variance includes its random-walk model of the true rate (q_w), which the
  // static truth does not have, so it only bounds the error: mean z^2 <= 1 + 4 SE.
  constexpr int kM = 256;
  const double tol = 4.0 * std::sqrt(2.0 / kM);
  std::vector<std::vector<double>> sum_z2(fusers.size(), std::vector<double>(kChecks, 0.0));
  for (int rep = 0; rep < kM; ++rep) {
    Eigen::MatrixXd y = Simulate(model, 1000 + static_cast<std::uint64_t>(rep));
    const Eigen::MatrixXd clean = y;
    InjectFlaggedFaults(&y);
    for (size_t f = 0; f < fusers.size(); ++f) {
      auto fuser = MakeFuser(fusers[f].options, model);
      ASSERT_TRUE(fuser.ok()) << fuser.status().ToString();
      FuseBatch out;
      ASSERT_TRUE((*fuser)->UpdateBatch(0.0, y, &out).ok());
      ASSERT_EQ(out.size(), kN);
      if (rep == 0) {
        for (Eigen::Index k = 0; k < kN; ++k) {
          ASSERT_EQ(out.gyros_used_mask[static_cast<size_t>(k)], HealthyMask(k)) << fusers[f].label << " epoch " << k;
          ASSERT_TRUE(std::isfinite(out.rate_rad_s(k)) && out.variance_rad2_per_s2(k) > 0)
              << fusers[f].label << " epoch " << k;
          ASSERT_EQ(out.status[static_cast<size_t>(k)],
                    HealthyMask(k) == FullGyroMask(6) ? FuseStatus::kAllGyros : FuseStatus::kSubset);
        }
        if (!IsKalman(fusers[f])) {
          // Exactly the healthy subset's combination and variance c_S'(R_d + k Q_d) c_S.
          for (Eigen::Index k : checks) {
            std::vector<int> idx;
            for (int i = 0; i < 6; ++i) {
              if (HealthyMask(k) >> i & 1u) idx.push_back(i);
            }
            auto sub = model.Subset(idx);
            ASSERT_TRUE(sub.ok());
            auto c = StaticCombinerWeights(fusers[f].options.kind, sub->Q_rad2_per_s3(), {});
            ASSERT_TRUE(c.ok());
            double rate = 0.0;
            for (size_t j = 0; j < idx.size(); ++j) rate += (*c)(static_cast<Eigen::Index>(j)) * clean(idx[j], k);
            const double var = c->dot((sub->R_per_sample() + static_cast<double>(k) * sub->Q_per_sample()) * *c);
            EXPECT_NEAR(out.rate_rad_s(k), rate, 1e-12 * std::abs(rate) + 1e-18) << fusers[f].label << " epoch " << k;
            EXPECT_NEAR(out.variance_rad2_per_s2(k), var, 1e-9 * var) << fusers[f].label << " epoch " << k;
          }
        }
      }
      for (int j = 0; j < kChecks; ++j) {
        const double z = out.rate_rad_s(checks[j]) / std::sqrt(out.variance_rad2_per_s2(checks[j]));
        sum_z2[f][static_cast<size_t>(j)] += z * z;
      }
    }
  }
  for (size_t f = 0; f < fusers.size(); ++f) {
    for (int j = 0; j < kChecks; ++j) {
      const double mz2 = sum_z2[f][static_cast<size_t>(j)] / kM;
      if (IsKalman(fusers[f])) {
        EXPECT_LE(mz2, 1.0 + tol) << fusers[f].label << " epoch " << checks[j];
      } else {
        EXPECT_NEAR(mz2, 1.0, tol) << fusers[f].label << " epoch " << checks[j];
      }
    }
  }
}

// 2a. Unflagged spikes (1e4 standard deviations of gyro 1). Static combiners are memoryless: only the
// spike epochs change, by exactly c_1 * spike. The Kalman filter is linear, so the difference to the
// clean run is its impulse response times the spike, the same for any noise: checked against the
// response of a fresh filter to the spike alone, whose value at the spike epoch is the filter's gain
// from gyro 1 to w at that epoch (0.13) and which, from 1000 epochs on, stays under the exponential
// envelope of the filter's slowest time constant (2.6e3 s). (The earlier bounds, 1e-4 of the spike and
// 0.02 sd after 10000 epochs, were read off one run; the response does not depend on the seed, so
// they are replaced by these derived ones.)
TEST(FaultInjection, UnflaggedSpikesDoNotLinger) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double spike = 1e4 * std::sqrt(model.R_per_sample()(1, 1));
  const Eigen::MatrixXd clean = Simulate(model, 77);
  Eigen::MatrixXd spiky = clean;
  for (Eigen::Index k : kSpikes) spiky(1, k) += spike;
  for (const Named& n : AllFusers()) {
    if (IsKalman(n)) continue;
    auto a = MakeFuser(n.options, model);
    auto b = MakeFuser(n.options, model);
    ASSERT_TRUE(a.ok() && b.ok());
    FuseBatch oa, ob;
    ASSERT_TRUE((*a)->UpdateBatch(0.0, clean, &oa).ok());
    ASSERT_TRUE((*b)->UpdateBatch(0.0, spiky, &ob).ok());
    for (Eigen::Index k = 0; k < kN; ++k) {
      const bool at_spike = k == kSpikes[0] || k == kSpikes[1] || k == kSpikes[2];
      const double want = at_spike ? (*a)->weights()(1) * spike : 0.0;
      ASSERT_NEAR(ob.rate_rad_s(k) - oa.rate_rad_s(k), want, 1e-9 * spike) << n.label << " epoch " << k;
    }
  }
  // Kalman filter: one spike at epoch 300 of a 12000-epoch record.
  SimulatorOptions so;
  so.seed = 78;
  auto sim = ArraySimulator::Create(model, so);
  ASSERT_TRUE(sim.ok());
  Eigen::MatrixXd y(6, 12000);
  sim->Generate(y);
  Eigen::MatrixXd ys = y;
  const Eigen::Index s0 = 300;
  ys(1, s0) += spike;
  for (const Named& n : AllFusers()) {
    if (!IsKalman(n)) continue;
    auto a = MakeFuser(n.options, model);
    auto b = MakeFuser(n.options, model);
    ASSERT_TRUE(a.ok() && b.ok());
    FuseBatch oa, ob;
    ASSERT_TRUE((*a)->UpdateBatch(0.0, y, &oa).ok());
    ASSERT_TRUE((*b)->UpdateBatch(0.0, ys, &ob).ok());
    ASSERT_TRUE(ob.rate_rad_s.allFinite()) << n.label;
    // The impulse response itself: a fresh filter fed the spike alone (zero data otherwise). By
    // linearity the spiky-minus-clean difference equals it for any noise (checked to rounding), so the
    // bounds below are deterministic properties of the filter, not of a seed.
    Eigen::MatrixXd impulse_in = Eigen::MatrixXd::Zero(6, y.cols());
    impulse_in(1, s0) = spike;
    auto h = MakeFuser(n.options, model);
    ASSERT_TRUE(h.ok());
    auto* kf = static_cast<KalmanFuser*>(h->get());
    FuseBatch oh;
    ASSERT_TRUE((*h)->UpdateBatch(0.0, impulse_in.leftCols(s0 + 1), &oh).ok());
    // At the spike epoch: the filter's gain from gyro 1 to w at that epoch, times the spike.
    const double k_w1 = kf->LastGain()(0, 1);
    EXPECT_NEAR(oh.rate_rad_s(s0), k_w1 * spike, 1e-12 * spike) << n.label;
    FuseBatch rest;
    ASSERT_TRUE((*h)->UpdateBatch(static_cast<double>(s0 + 1), impulse_in.rightCols(y.cols() - s0 - 1), &rest).ok());
    Eigen::VectorXd resp(y.cols());
    resp << oh.rate_rad_s, rest.rate_rad_s;
    const double tau_s = kf->full_steady_state().slowest_time_constant_s;
    const Eigen::Index k1 = s0 + 1000;
    std::printf("%s: impulse response / spike at +0 %.3g, +1 %.3g, +1000 %.3g, +5000 %.3g, +10000 %.3g\n",
                n.label.c_str(), resp(s0) / spike, resp(s0 + 1) / spike, resp(k1) / spike, resp(s0 + 5000) / spike,
                resp(s0 + 10000) / spike);
    for (Eigen::Index k = 0; k < y.cols(); ++k) {
      const double d = ob.rate_rad_s(k) - oa.rate_rad_s(k);
      ASSERT_NEAR(d, resp(k), 1e-12 * spike) << n.label << " epoch " << k;
      if (k < s0) {
        ASSERT_EQ(d, 0.0) << n.label << " epoch " << k;
      }
      // After the filter's fast modes have gone (1000 epochs = 0.4 of its slowest time constant
      // tau = T / min(d), kalman_fuser.h), what is left decays at least as fast as that slowest mode:
      // |h(k)| <= |h(k1)| exp(-(k - k1) T / tau).
      if (k >= k1) {
        ASSERT_LE(std::abs(resp(k)), std::abs(resp(k1)) * std::exp(-static_cast<double>(k - k1) / tau_s) * (1 + 1e-9))
            << n.label << " epoch " << k;
      }
    }
    // So the spike's trace falls below the output's own noise: below 1 predicted sd by 1000 epochs and,
    // by the envelope, below 0.05 sd by 10000 (checked on the responses themselves).
    EXPECT_LT(std::abs(resp(k1)), std::sqrt(oa.variance_rad2_per_s2(k1))) << n.label;
    EXPECT_LT(std::abs(resp(s0 + 10000)), 0.05 * std::sqrt(oa.variance_rad2_per_s2(s0 + 10000))) << n.label;
  }
}

// 2b. An unflagged stuck gyro: static combiners give exactly sum_{i != 4} c_i y_i + c_4 * stuck value,
// and every fuser keeps producing finite output with a finite variance.
TEST(FaultInjection, UnflaggedStuckGyroKeepsRunning) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const Eigen::MatrixXd clean = Simulate(model, 99);
  Eigen::MatrixXd stuck = clean;
  for (Eigen::Index k = kStuckAt + 1; k < kN; ++k) stuck(4, k) = stuck(4, kStuckAt);
  for (const Named& n : AllFusers()) {
    auto f = MakeFuser(n.options, model);
    ASSERT_TRUE(f.ok());
    FuseBatch out;
    ASSERT_TRUE((*f)->UpdateBatch(0.0, stuck, &out).ok());
    ASSERT_TRUE(out.rate_rad_s.allFinite() && out.variance_rad2_per_s2.allFinite()) << n.label;
    if (IsKalman(n)) continue;
    const Eigen::VectorXd& c = (*f)->weights();
    for (Eigen::Index k = 0; k < kN; ++k) {
      const double want = c.dot(stuck.col(k));
      ASSERT_NEAR(out.rate_rad_s(k), want, 1e-12 * stuck.col(k).cwiseAbs().maxCoeff()) << n.label << " epoch " << k;
    }
  }
}

}  // namespace
}  // namespace vgyro
