// A moving true rate (sinusoids, steps). Every fuser is linear in the data, so output(noise + w 1) -
// output(noise) is its deterministic response to w: the same seed with and without a rate profile
// isolates it exactly (the simulator adds w after the noise).
//   static combiners: 1'c = 1, so the response is w itself (to rounding): unbiased for any w(t);
//   Kalman filter: the response lags; its lag and gain versus q_w are measured here and compared with
//   the closed-form transfer function of the steady-state filter (and the table in docs/fusion.md).
#include <cmath>
#include <complex>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include <iostream>
#include <memory>

#include <Eigen/LU>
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

// The steady-state filter x_k = (I - K H) x_{k-1} + K y_k (F = I): from a common input y_k = w_k 1 to
// w_hat_k, G(z) = e_0' (I - (I - K H) z^-1)^-1 K 1 at z = exp(j 2 pi f T). Closed form, complex LU.
std::complex<double> RateTransfer(const Eigen::MatrixXd& gain, double f_hz, double T) {
  using Cd = std::complex<double>;
  const Eigen::Index n = gain.rows(), s = gain.cols();
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(s, n);
  H.col(0).setOnes();
  H.rightCols(n - 1) = Eigen::MatrixXd::Identity(s, n - 1);
  const Eigen::MatrixXd A = Eigen::MatrixXd::Identity(n, n) - gain * H;
  const Cd zinv = std::exp(Cd(0.0, -2.0 * kPi * f_hz * T));
  const Eigen::MatrixXcd M = Eigen::MatrixXcd::Identity(n, n) - A.cast<Cd>() * zinv;
  const Eigen::VectorXcd k1 = (gain * Eigen::VectorXd::Ones(s)).cast<Cd>();
  return M.fullPivLu().solve(k1)(0);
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
          if (p.kind == RateProfile::Kind::kSteps) {
            // Off by > 1e-6 only at the epochs where the rate steps: at most one per step.
            const Eigen::Index steps_in_record = (n - 1) / static_cast<Eigen::Index>(p.period_s / model.sample_period_s());
            EXPECT_LE(bad, steps_in_record);
          } else {
            // The sinusoid's error is the steady-state filter's |G(f) - 1| (closed form, see
            // KalmanLagVersusQw) times the amplitude; the response to a rate is the same for both modes.
            auto kf = KalmanFuser::Create(opt, model);
            ASSERT_TRUE(kf.ok());
            const std::complex<double> G =
                RateTransfer((*kf)->full_steady_state().gain, sine.frequency_hz, model.sample_period_s());
            const double expect = std::abs(G - 1.0) * sine.amplitude_rad_s;
            std::cout << "  closed-form |G - 1| A = " << expect << " rad/s\n";
            // The max over a record of a steady sinusoid of that amplitude, to 1 %.
            EXPECT_NEAR(err, expect, 0.01 * expect);
          }
        }
      }
    }
  }
}

// Lag and gain of the Kalman filter versus q_w, for a sinusoid 0.01 rad/s at f = 1 mHz (period 1000 T)
// on the reference array: fit response = A sin + B cos; gain = hypot(A, B), lag = atan2(-B, A)/(2 pi f).
// Noise-free input (the response is deterministic, see above). The measured gain and lag are compared
// with the closed-form transfer function of the steady-state filter, and so is the table in
// docs/fusion.md (to its printed precision), so neither the table nor the filter can drift unnoticed.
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
  struct Row { double factor, gain, lag; };
  std::vector<Row> closed_form;
  std::cout << "q_w / default, q_w (rad^2/s^3), gain at 1 mHz, lag (s), predicted ARW (rad^2/s), drift (rad^2/s^3)\n";
  for (double factor : {1e-10, 1e-8, 1e-6, 1e-4, 1e-2, 1.0}) {
    FuserOptions opt;
    opt.kind = FuserKind::kKalman;
    opt.kalman_q_w_rad2_per_s3 = factor * q0;
    auto f = MakeFuser(opt, model);
    ASSERT_TRUE(f.ok());
    FuseBatch out;
    ASSERT_TRUE((*f)->UpdateBatch(0.0, y, &out).ok());
    // A constant column too: the unobservable common mode keeps the offset picked up in the start-up
    // transient (docs/fusion.md), which is not part of the response to the sinusoid.
    Eigen::MatrixXd X(n - skip, 3);
    X << s.tail(n - skip), c.tail(n - skip), Eigen::VectorXd::Ones(n - skip);
    const Eigen::Vector3d ab = X.colPivHouseholderQr().solve(out.rate_rad_s.tail(n - skip) / 0.01);
    const double gain = std::hypot(ab(0), ab(1));
    const double lag = std::atan2(-ab(1), ab(0)) / (2 * kPi * f_hz);
    auto* kf = static_cast<KalmanFuser*>(f->get());
    const std::complex<double> G = RateTransfer(kf->full_steady_state().gain, f_hz, T);
    const double gain_cf = std::abs(G), lag_cf = -std::arg(G) / (2 * kPi * f_hz);
    std::cout << factor << ", " << opt.kalman_q_w_rad2_per_s3 << ", " << gain << ", " << lag << ", "
              << (*f)->Predicted().arw_psd_rad2_per_s << ", " << (*f)->Predicted().rrw_psd_rad2_per_s3
              << "   closed form: gain " << gain_cf << ", lag " << lag_cf << " s\n";
    closed_form.push_back({factor, gain_cf, lag_cf});
    // Measured (time-varying filter from the first epoch, fitted after 2^15 epochs) against the closed
    // form of its converged gain. The fit starts 12.5 slowest time constants (2.6e3 s) in, so what is
    // left of the transient is e^-12.5 = 4e-6 of the start-up offset (<= 1.6 of the 0.01 amplitude
    // at the smallest q_w), spread over 32 periods; observed agreement is better than 1e-6 in gain.
    EXPECT_NEAR(gain, gain_cf, 1e-6) << factor;
    EXPECT_NEAR(lag, lag_cf, 1e-3 + 1e-4 * lag_cf) << factor;
    EXPECT_LE(lag, last_lag * (1 + 1e-9) + 1e-9) << "lag must not grow with q_w";
    last_lag = lag;
  }
  EXPECT_LT(last_lag, 0.01 * T);  // default q_w: negligible lag
  // The table in docs/fusion.md, to the precision it is printed with (half a unit in its last digit).
  std::ifstream doc(std::string(VGYRO_SOURCE_DIR) + "/docs/fusion.md");
  ASSERT_TRUE(doc.good());
  std::string line;
  size_t rows = 0;
  while (std::getline(doc, line)) {
    if (line.rfind("| 1e-", 0) != 0 && line.rfind("| 1 (default)", 0) != 0) continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, '|')) {
      const size_t a = cell.find_first_not_of(' '), b = cell.find_last_not_of(' ');
      if (a != std::string::npos) cells.push_back(cell.substr(a, b - a + 1));
    }
    ASSERT_GE(cells.size(), 4u) << line;
    const double factor = cells[0].rfind("1 (default)", 0) == 0 ? 1.0 : std::stod(cells[0]);
    const auto half_ulp = [](const std::string& text) {
      // Half a unit in the last printed digit of a decimal or e-notation number.
      const size_t e = text.find_first_of("eE");
      const std::string mant = text.substr(0, e);
      const int exp10 = e == std::string::npos ? 0 : std::stoi(text.substr(e + 1));
      const size_t dot = mant.find('.');
      const int decimals = dot == std::string::npos ? 0 : static_cast<int>(mant.size() - dot - 1);
      return 0.5 * std::pow(10.0, exp10 - decimals);
    };
    for (const auto& [fac, gain_cf, lag_cf] : closed_form) {
      if (std::abs(fac / factor - 1.0) > 1e-9) continue;
      ++rows;
      EXPECT_NEAR(std::stod(cells[2]), gain_cf, half_ulp(cells[2]) * (1 + 1e-9)) << line;
      EXPECT_NEAR(std::stod(cells[3]), lag_cf, half_ulp(cells[3]) * (1 + 1e-9)) << line;
    }
  }
  EXPECT_EQ(rows, closed_form.size()) << "every q_w of this test has its row in docs/fusion.md";
}

}  // namespace
}  // namespace vgyro
