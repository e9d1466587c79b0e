// Issue 12 item 4, last bullet: on a simulated array with white noise, random walk, bias instability and a
// tone, target-tau weights built from the calibrated model (public API: CalibrateRecord, joint fit with
// extra terms, the default scale screen for the tone) reach at least 0.9 of the drift reduction that the
// true model's target-tau weights give. Drift reduction = Allan variance of the plain average at the
// target tau / Allan variance of the weighted output there, both under the TRUE model (R, Q and its
// bias-instability terms; the tone is not part of any model: the screen leaves its scales out of the fit).
// The 0.9 is the requirement, not a statistical tolerance; three fixed seeds are checked and each
// must pass (the figures are printed).
#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "adequacy_sim.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/filters/target_tau_weights.h"
#include "vgyro/models/theory.h"

namespace vgyro {
namespace {

TEST(FusedDrift, CalibratedTargetTauWeightsReachNinetyPercentOfTrue) {
  // 6 gyros at 100 Hz, tau0 = sqrt(3R/Q) = 30 s, drift correlation 0.5 between neighbours, plus a flicker
  // floor on gyros 1 and 3 of the order of the Allan minimum (AV(30 s) ~ 5e-10 (rad/s)^2).
  ArrayNoiseModel truth = testing::AdequacyTestModel(6);
  std::vector<ExtraNoiseTerms> terms(6);
  terms[1].bias_instability_rad_s = 5e-5;
  terms[3].bias_instability_rad_s = 3e-5;
  truth.set_extra_terms(terms);
  const double tau = 30.0;
  const double m = tau / truth.sample_period_s();
  auto w_true = TargetTauWeights(truth, tau);
  ASSERT_TRUE(w_true.ok()) << w_true.status().ToString();
  const Eigen::VectorXd avg = Eigen::VectorXd::Constant(6, 1.0 / 6.0);
  const double av_avg = TheoreticalVirtualAllanVariance(truth, avg, m);
  const double gain_true = av_avg / TheoreticalVirtualAllanVariance(truth, w_true->weights, m);
  // Sanity: the design matters (otherwise any weights would pass).
  ASSERT_GT(gain_true, 1.2);  // 1.28: 0.9 of it (1.15) is out of reach of the plain average
  for (std::uint64_t seed : {11u, 12u, 13u}) {
    // The tone: 1 Hz on gyro 0, doubling its Allan variance at the most affected octave scale.
    testing::OutsideTermSpec tone;
    tone.kind = testing::OutsideTerm::kTone;
    tone.relative_change = 1.0;
    tone.freq_hz = 1.0;
    const GyroRecord rec = testing::SimulateWithOutsideTerm(truth, std::int64_t{1} << 18, seed, tone);
    CalibrationOptions opt;
    opt.method = CalibrationMethod::kJoint;
    opt.joint.extra_terms = true;
    opt.require_identified_q = false;  // reported below; the flicker floor makes the RRW hard to separate
    auto cal = CalibrateRecord(rec, opt);
    ASSERT_TRUE(cal.ok()) << cal.status().ToString();
    auto w_cal = TargetTauWeights(cal->model, tau);
    ASSERT_TRUE(w_cal.ok()) << w_cal.status().ToString();
    const double gain_cal = av_avg / TheoreticalVirtualAllanVariance(truth, w_cal->weights, m);
    // The OLC weights of the calibrated model, for the record.
    auto olc = MinimumDriftWeights(cal->model.Q_rad2_per_s3());
    const double gain_olc = olc.ok() ? av_avg / TheoreticalVirtualAllanVariance(truth, olc->weights, m) : NAN;
    std::printf("seed %llu: drift reduction at %g s under the true model: true-model weights %.4f, calibrated %.4f "
                "(%.1f %%), calibrated OLC %.4f; scales left out %zu\n",
                static_cast<unsigned long long>(seed), tau, gain_true, gain_cal, 100.0 * gain_cal / gain_true, gain_olc,
                cal->excluded_tau_s.size());
    for (const auto& gc : cal->gyros) std::printf("  %s q_identified %d\n", gc.name.c_str(), gc.q_identified ? 1 : 0);
    EXPECT_GE(gain_cal, 0.9 * gain_true) << "seed " << seed;
  }
}

}  // namespace
}  // namespace vgyro
