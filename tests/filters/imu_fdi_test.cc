// Parity-space fault detection and isolation (imu_fdi.h): calibration of the false-alarm rate, and the
// detection delay / isolation rate on simulated step, ramp and stuck faults at 1e-6 false alarms per epoch.
#include "vgyro/filters/imu_fdi.h"

#include <cmath>
#include <iostream>

#include <gtest/gtest.h>

#include "filters/imu_array_util.h"
#include "vgyro/filters/imu_fuser.h"

namespace vgyro {
namespace {

using testing::ImuArrayModel;
using testing::RandomImuArrayH;

TEST(ParityFdi, ParityMatrixAnnihilatesTheRate) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 1);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-8, 2);
  auto f = ParityFdi::Create(model, H, {});
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->dof(), 21);
  EXPECT_LT((f->parity() * H).norm(), 1e-12);
  EXPECT_LT((f->parity() * f->parity().transpose() - Eigen::MatrixXd::Identity(21, 21)).norm(), 1e-12);
  EXPECT_TRUE(f->can_isolate());
  // No redundancy: refused.
  EXPECT_FALSE(ParityFdi::Create(*model.Subset({0, 1, 2}), H.topRows(3), {}).ok());
}

// Alarm count on fault-free data with L = 1, alpha = 0.01: the innovations are white, so the count is
// Binomial(n, alpha): mean n alpha, SE sqrt(n alpha (1 - alpha)); accept within 4 SE.
TEST(ParityFdi, FalseAlarmRateMatchesAlphaWithDrift) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 3);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-6, 4);   // strong drift: 1e-6 rad^2/s^3
  const Eigen::Index n = 100000;
  SimulatorOptions so;
  so.seed = 5;
  so.sampling = RandomWalkSampling::kPoint;
  auto sim = ArraySimulator::Create(model, so);
  Eigen::MatrixXd y(24, n);
  sim->Generate(y);
  for (bool track : {true, false}) {
    FdiOptions fo;
    fo.false_alarm_per_epoch = 0.01;
    fo.window_epochs = 1;
    fo.track_bias = track;
    auto f = ParityFdi::Create(model, H, fo);
    ASSERT_TRUE(f.ok());
    std::int64_t alarms = 0;
    for (Eigen::Index k = 0; k < n; ++k) alarms += f->Update(y.col(k))->alarm ? 1 : 0;
    const double expect = 0.01 * static_cast<double>(n - 1), se = std::sqrt(expect * 0.99);
    if (track) {
      EXPECT_LT(std::abs(static_cast<double>(alarms) - expect), 4.0 * se) << alarms;
      // Window L = 16: each epoch's test still has false-alarm probability alpha, but neighbouring tests
      // are correlated; the variance of the count is at most n alpha (1 - alpha)(2L - 1) (|rho| <= 1 for
      // the 2L - 2 neighbours within a window, 0 beyond), so accept within 4 of that SE.
      fo.window_epochs = 16;
      auto f16 = ParityFdi::Create(model, H, fo);
      std::int64_t a16 = 0;
      for (Eigen::Index k = 0; k < n; ++k) a16 += f16->Update(y.col(k))->alarm ? 1 : 0;
      EXPECT_LT(std::abs(static_cast<double>(a16) - expect), 4.0 * se * std::sqrt(31.0)) << a16;
      std::cout << "fdi false alarms at alpha 0.01: L = 1 " << alarms << ", L = 16 " << a16 << " (expected " << expect << ")\n";
    } else {
      // Whitening by R alone: the drifting parity bias inflates the false alarms far beyond alpha.
      EXPECT_GT(static_cast<double>(alarms), 3.0 * expect) << alarms;
    }
  }
}

enum class Fault { kStep, kRamp, kStuck };

struct FaultFigures {
  double mean_delay_epochs = 0.0;
  double max_delay_epochs = 0.0;
  double isolation_rate = 0.0;
  int detected = 0, trials = 0;
};

FaultFigures RunFaults(const ArrayNoiseModel& model, const Eigen::MatrixXd& H, Fault fault, double size, int trials) {
  const int m = model.num_gyros();
  const Eigen::Index onset = 1000, horizon = 1000;
  FaultFigures fig;
  fig.trials = trials;
  double delay_sum = 0.0;
  int isolated_ok = 0;
  for (int t = 0; t < trials; ++t) {
    SimulatorOptions so;
    so.seed = 100 + static_cast<std::uint64_t>(t);
    so.sampling = RandomWalkSampling::kPoint;
    auto sim = ArraySimulator::Create(model, so);
    Eigen::MatrixXd y(m, onset + horizon);
    sim->Generate(y);
    // A moving rate (0.5 rad/s sinusoids on three axes): a stuck gyro is only visible when the rate moves.
    for (Eigen::Index k = 0; k < y.cols(); ++k) {
      const double s = 0.01 * static_cast<double>(k);
      const Eigen::Vector3d w(0.5 * std::sin(2.0 * s), 0.5 * std::cos(1.3 * s), 0.3 * std::sin(0.7 * s));
      y.col(k) += H * w;
    }
    const int j = t % m;
    for (Eigen::Index k = onset; k < y.cols(); ++k) {
      const double dk = static_cast<double>(k - onset);
      if (fault == Fault::kStep) y(j, k) += size;
      if (fault == Fault::kRamp) y(j, k) += size * dk;
      if (fault == Fault::kStuck) y(j, k) = y(j, onset);
    }
    auto f = ParityFdi::Create(model, H, {});   // alpha 1e-6, L 16, bias tracking
    for (Eigen::Index k = 0; k < y.cols(); ++k) {
      const FdiResult r = *f->Update(y.col(k));
      if (k < onset) continue;
      if (r.alarm) {
        ++fig.detected;
        const double d = static_cast<double>(k - onset);
        delay_sum += d;
        fig.max_delay_epochs = std::max(fig.max_delay_epochs, d);
        isolated_ok += r.isolated_gyro == j ? 1 : 0;
        break;
      }
    }
  }
  fig.mean_delay_epochs = fig.detected ? delay_sum / fig.detected : NAN;
  fig.isolation_rate = fig.detected ? static_cast<double>(isolated_ok) / fig.detected : 0.0;
  return fig;
}

// Figures for the closing note (printed), with loose floors that a broken detector or isolator fails:
// an 8 x 3 array, white noise ~0.01 rad/s per sample, faults of 3 sigma (step), 0.03 sigma per epoch
// (ramp), and a stuck output on a moving rate.
TEST(ParityFdi, DetectsAndIsolatesStepRampAndStuckFaults) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 9);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-8, 10);
  const double sigma = std::sqrt(model.R_per_sample().diagonal().mean());
  struct Case {
    Fault fault;
    double size;
    const char* name;
  };
  for (const Case& c : {Case{Fault::kStep, 3.0 * sigma, "step 3 sigma"}, Case{Fault::kRamp, 0.03 * sigma, "ramp 0.03 sigma/epoch"},
                        Case{Fault::kStuck, 0.0, "stuck"}}) {
    const FaultFigures fig = RunFaults(model, H, c.fault, c.size, 48);
    std::cout << "fdi " << c.name << ": detected " << fig.detected << "/" << fig.trials << ", delay mean "
              << fig.mean_delay_epochs << " max " << fig.max_delay_epochs << " epochs, isolation rate "
              << fig.isolation_rate << "\n";
    EXPECT_EQ(fig.detected, fig.trials) << c.name;
    EXPECT_GE(fig.isolation_rate, 0.9) << c.name;
  }
}

TEST(ParityFdi, FuserExcludesTheIsolatedGyroAndContinues) {
  const Eigen::MatrixXd H = RandomImuArrayH(8, 11);
  const ArrayNoiseModel model = ImuArrayModel(24, 1e-6, 1e-8, 12);
  SimulatorOptions so;
  so.sampling = RandomWalkSampling::kPoint;
  auto sim = ArraySimulator::Create(model, so);
  Eigen::MatrixXd y(24, 3000);
  sim->Generate(y);
  y.row(5).tail(2000).array() += 0.2;   // 20 sigma step on gyro 5
  auto f = ParityFdi::Create(model, H, {});
  FuserOptions fo;
  auto fuser = MakeImuFuser(fo, model, H);
  auto plain = MakeImuFuser(fo, model, H);
  double err_excl = 0.0, err_plain = 0.0;
  for (Eigen::Index k = 0; k < y.cols(); ++k) {
    const FdiResult r = *f->Update(y.col(k));
    if (r.isolated_gyro >= 0) (*fuser)->SetExcluded((*fuser)->excluded() | (std::uint64_t{1} << r.isolated_gyro));
    const double t = 0.01 * static_cast<double>(k);
    const Eigen::Vector3d a = (*fuser)->Update(t, y.col(k))->rate_rad_s, b = (*plain)->Update(t, y.col(k))->rate_rad_s;
    if (k >= 2000) {
      err_excl += a.squaredNorm();
      err_plain += b.squaredNorm();
    }
  }
  EXPECT_EQ((*fuser)->excluded(), std::uint64_t{1} << 5);
  EXPECT_LT(err_excl, 0.1 * err_plain);
}

TEST(ParityFdi, SingleAxisArrayUsesTheSameTest) {
  // H = 1: P y is an orthonormal transform of y - 1 mean(y).
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const Eigen::MatrixXd H = Eigen::MatrixXd::Ones(6, 1);
  auto f = ParityFdi::Create(model, H, {});
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_EQ(f->dof(), 5);
  const Eigen::VectorXd y = Eigen::VectorXd::LinSpaced(6, 0.0, 1.0);
  const Eigen::VectorXd centred = y.array() - y.mean();
  EXPECT_NEAR((f->parity() * y).norm(), centred.norm(), 1e-12);
  SimulatorOptions so;
  so.sampling = RandomWalkSampling::kPoint;
  auto sim = ArraySimulator::Create(model, so);
  Eigen::MatrixXd Y(6, 2000);
  sim->Generate(Y);
  const double sigma = std::sqrt(model.R_per_sample()(2, 2));
  Y.row(2).tail(1000).array() += 5.0 * sigma;
  int first = -1, who = -2;
  for (Eigen::Index k = 0; k < Y.cols(); ++k) {
    const FdiResult r = *f->Update(Y.col(k));
    if (r.alarm && first < 0) {
      first = static_cast<int>(k);
      who = r.isolated_gyro;
    }
  }
  EXPECT_GE(first, 1000);
  EXPECT_EQ(who, 2);
}

}  // namespace
}  // namespace vgyro
