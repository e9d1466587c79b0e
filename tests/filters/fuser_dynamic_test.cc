// A moving true rate (sinusoids, steps). Every fuser is linear in the data, so output(noise + w 1) -
// output(noise) is its deterministic response to w: the same seed with and without a rate profile
// isolates it exactly (the simulator adds w after the noise).
//   static combiners: 1'c = 1, so the response is w itself (to rounding): unbiased for any w(t);
//   Kalman filter: the response lags; its lag and gain versus q_w are measured here (the table in
//   docs/fusion.md comes from this test's output).
#include <cmath>
#include <iostream>
#include <memory>

#include <Eigen/QR>
#include <gtest/gtest.h>

#include "vgyro/filters/fuser.h"
#include "vgyro/filters/kalman_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::MatrixXd Simulate(const ArrayNoiseModel& model, const RateProfile& profile, Eigen::Index n,
                         Eigen::VectorXd* truth) {
  SimulatorOptions so;
  so.seed = 5;
  so.profile = profile;
  auto sim = ArraySimulator::Create(model, so);
  EXPECT_TRUE(sim.ok());
  Eigen::MatrixXd y(model.num_gyros(), n);
  sim->Generate(y, truth);
  return y;
}

Eigen::VectorXd Fuse(const FuserOptions& opt, const ArrayNoiseModel& model, const Eigen::MatrixXd& y) {
  auto f = MakeFuser(opt, model);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  FuseBatch out;
  EXPECT_TRUE((*f)->UpdateBatch(0.0, y, &out).ok());
  return out.rate_rad_s;
}

TEST(FuserDynamicTest, EveryFuserIsUnbiasedForAMovingRate) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const Eigen::Index n = 1 << 16;
  RateProfile zero;
  RateProfile sine;
  sine.kind = RateProfile::Kind::kSinusoid;
  sine.amplitude_rad_s = 1.0;
  sine.frequency_hz = 0.01;
  RateProfile steps;
  steps.kind = RateProfile::Kind::kSteps;
  steps.value_rad_s = 0.5;
  steps.period_s = 500;
  Eigen::VectorXd truth;
  const Eigen::MatrixXd y0 = Simulate(model, zero, n, nullptr);
  for (const RateProfile& p : {sine, steps}) {
    const Eigen::MatrixXd y = Simulate(model, p, n, &truth);
    for (FuserKind kind : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kOlcPinv,
                           FuserKind::kOlcRegularized, FuserKind::kKalman}) {
      for (bool steady : {false, true}) {
        if (steady && kind != FuserKind::kKalman) continue;
        FuserOptions opt;
        opt.kind = kind;
        opt.kalman_steady_state = steady;
        const Eigen::VectorXd response = Fuse(opt, model, y) - Fuse(opt, model, y0);
        const double err = (response - truth).cwiseAbs().maxCoeff();
        SCOPED_TRACE(std::string(FuserKindName(kind)) + (steady ? " steady" : ""));
        if (kind != FuserKind::kKalman) {
          EXPECT_LT(err, 1e-12);  // exactly w (rounding of O(1) numbers)
        } else {
          // Default q_w: the filter passes a 0.01 Hz sinusoid and 0.5 rad/s steps within one sample.
          // Steps: the error is confined to the epoch of the step (the gain on w is ~1 per epoch).
          Eigen::Index bad = 0;
          for (Eigen::Index k = 1; k < n; ++k) bad += std::abs(response(k) - truth(k)) > 1e-6 ? 1 : 0;
          std::cout << FuserKindName(kind) << (steady ? " (steady)" : "") << ": max |response - w| " << err
                    << " rad/s, epochs off by > 1e-6: " << bad << "\n";
          EXPECT_LT(err, (p.kind == RateProfile::Kind::kSinusoid ? 1e-4 : 0.5e-2));
        }
      }
    }
  }
}

// Lag and gain of the Kalman filter versus q_w, for a sinusoid 0.01 rad/s at f = 1 mHz (period 1000 T)
// on the reference array: fit response = A sin + B cos; gain = hypot(A, B), lag = atan2(-B, A)/(2 pi f).
// Noise-free input (the response is deterministic, see above).
TEST(FuserDynamicTest, KalmanLagVersusQw) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double f_hz = 1e-3, T = model.sample_period_s();
  const Eigen::Index n = 1 << 16, skip = 1 << 15;  // after the start-up transient
  Eigen::MatrixXd y(6, n);
  Eigen::VectorXd s(n), c(n);
  for (Eigen::Index k = 0; k < n; ++k) {
    s(k) = std::sin(2 * kPi * f_hz * static_cast<double>(k) * T);
    c(k) = std::cos(2 * kPi * f_hz * static_cast<double>(k) * T);
    y.col(k).setConstant(0.01 * s(k));
  }
  const double q0 = DefaultKalmanQw(model);
  double last_lag = 1e300;
  std::cout << "q_w / default, q_w (rad^2/s^3), gain at 1 mHz, lag (s), predicted ARW (rad^2/s), drift (rad^2/s^3)\n";
  for (double factor : {1e-10, 1e-8, 1e-6, 1e-4, 1e-2, 1.0}) {
    FuserOptions opt;
    opt.kind = FuserKind::kKalman;
    opt.kalman_q_w_rad2_per_s3 = factor * q0;
    auto f = MakeFuser(opt, model);
    ASSERT_TRUE(f.ok());
    FuseBatch out;
    ASSERT_TRUE((*f)->UpdateBatch(0.0, y, &out).ok());
    Eigen::MatrixXd X(n - skip, 2);
    X << s.tail(n - skip), c.tail(n - skip);
    const Eigen::Vector2d ab = X.colPivHouseholderQr().solve(out.rate_rad_s.tail(n - skip) / 0.01);
    const double gain = std::hypot(ab(0), ab(1));
    const double lag = std::atan2(-ab(1), ab(0)) / (2 * kPi * f_hz);
    std::cout << factor << ", " << opt.kalman_q_w_rad2_per_s3 << ", " << gain << ", " << lag << ", "
              << (*f)->Predicted().arw_psd_rad2_per_s << ", " << (*f)->Predicted().rrw_psd_rad2_per_s3 << "\n";
    EXPECT_LE(lag, last_lag * (1 + 1e-9) + 1e-9) << "lag must not grow with q_w";
    last_lag = lag;
  }
  EXPECT_LT(last_lag, 0.01 * T);  // default q_w: negligible lag
}

}  // namespace
}  // namespace vgyro
