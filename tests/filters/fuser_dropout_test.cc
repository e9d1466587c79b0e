// Dropouts mid-stream (MATH.md §6 last paragraph, §7): when gyros go missing (NaN) the stream continues,
// every output records the gyros used, and the output noise changes to the subset's prediction.
//
// Measured noise level: the variance of the first differences of the output, Var(y_k - y_{k-1}) =
// 2 R_out / T + Q_out T for a white + random-walk output (Q_out T is 1e-7 of it here). For n
// differences of such an MA(1) sequence (lag-1 correlation -1/2) the sample variance has relative
// standard error sqrt((2/n)(1 + 2 (1/2)^2)) = sqrt(3/n); the checks use 4 of those. The Kalman output is
// white at its Nyquist level only above its slowest time constant (2.6e3 s here); below, the
// difference filter |1 - e^{-jw}|^2 ~ w^2 suppresses it, so the same check applies.
#include <cmath>
#include <iostream>
#include <limits>
#include <memory>

#include <gtest/gtest.h>

#include "vgyro/filters/fuser.h"
#include "vgyro/filters/static_fuser.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double DiffVarianceArw(const Eigen::VectorXd& y, Eigen::Index from, Eigen::Index to, double T) {
  const Eigen::VectorXd d = y.segment(from + 1, to - from - 1) - y.segment(from, to - from - 1);
  const double mean = d.mean();
  return (d.array() - mean).square().sum() / static_cast<double>(d.size() - 1) * T / 2.0;
}

TEST(FuserDropoutTest, SubsetNoiseAfterDropoutAndStreamContinues) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  const double T = model.sample_period_s();
  const Eigen::Index n = Eigen::Index{1} << 18, half = n / 2, gap = 16;
  Eigen::MatrixXd y(6, n);
  SimulatorOptions so;
  so.seed = 77;
  auto sim = ArraySimulator::Create(model, so);
  ASSERT_TRUE(sim.ok());
  sim->Generate(y);
  // Gyro 0 (OLC weight 0.56) and gyro 4 vanish at the half; a block of epochs has no gyro at all.
  y.block(0, half, 1, n - half).setConstant(kNaN);
  y.block(4, half, 1, n - half).setConstant(kNaN);
  y.block(0, half + 1000, 6, gap).setConstant(kNaN);
  const std::uint64_t subset = 0b101110;
  const Eigen::Index m = n - half - 1000 - gap;  // clean epochs after the gap
  const double rel_se = std::sqrt(3.0 / static_cast<double>(half));
  for (FuserKind kind : {FuserKind::kAverage, FuserKind::kDiagonal, FuserKind::kOlc, FuserKind::kOlcPinv,
                         FuserKind::kOlcRegularized, FuserKind::kKalman}) {
    for (bool batch : {true, false}) {
      FuserOptions opt;
      opt.kind = kind;
      auto f = MakeFuser(opt, model);
      ASSERT_TRUE(f.ok()) << f.status().ToString();
      FuseBatch out;
      if (batch) {
        ASSERT_TRUE((*f)->UpdateBatch(0.0, y, &out).ok());
      } else {
        out.Resize(n);
        for (Eigen::Index k = 0; k < n; ++k) {
          auto r = (*f)->Update(static_cast<double>(k) * T, y.col(k));
          ASSERT_TRUE(r.ok()) << r.status().ToString();
          out.rate_rad_s(k) = r->rate_rad_s;
          out.variance_rad2_per_s2(k) = r->variance_rad2_per_s2;
          out.gyros_used_mask[static_cast<size_t>(k)] = r->gyros_used_mask;
          out.status[static_cast<size_t>(k)] = r->status;
        }
      }
      SCOPED_TRACE(std::string((*f)->name()) + (batch ? " batch" : " streaming"));
      EXPECT_EQ((*f)->epochs(), n);
      EXPECT_EQ((*f)->epochs_without_gyros(), gap);
      EXPECT_EQ(out.At(0).status, FuseStatus::kAllGyros);
      EXPECT_EQ(out.At(half).status, FuseStatus::kSubset);
      EXPECT_EQ(out.At(half).gyros_used_mask, subset);
      EXPECT_EQ(out.At(half).gyros_used, 4);
      EXPECT_EQ(out.At(half + 1000).status, FuseStatus::kNoGyros);
      EXPECT_TRUE(std::isnan(out.At(half + 1000).rate_rad_s));
      EXPECT_EQ(out.At(n - 1).gyros_used_mask, subset);
      EXPECT_TRUE(out.rate_rad_s.head(half + 1000).allFinite());
      EXPECT_TRUE(out.rate_rad_s.tail(m).allFinite());

      auto full = (*f)->Predicted();
      auto sub = (*f)->PredictedForSubset(subset);
      ASSERT_TRUE(sub.ok()) << sub.status().ToString();
      const double before = DiffVarianceArw(out.rate_rad_s, 0, half, T);
      const double after = DiffVarianceArw(out.rate_rad_s, n - m, n, T);
      if (batch) {
        std::cout << (*f)->name() << ": ARW full " << before << " (predicted " << full.arw_psd_rad2_per_s
                  << "), without gyros 0 and 4 " << after << " (predicted " << sub->arw_psd_rad2_per_s << ")\n";
      }
      EXPECT_NEAR(before, full.arw_psd_rad2_per_s, 4 * rel_se * full.arw_psd_rad2_per_s);
      EXPECT_NEAR(after, sub->arw_psd_rad2_per_s, 4 * rel_se * sub->arw_psd_rad2_per_s);
      // The predicted per-epoch variance follows the subset too (static: c_S'(R_S/T + t Q_S)c_S).
      if (kind != FuserKind::kKalman) {
        const double t = static_cast<double>(n - 1) * T;
        EXPECT_NEAR(out.variance_rad2_per_s2(n - 1), sub->arw_psd_rad2_per_s / T + t * sub->rrw_psd_rad2_per_s3,
                    1e-9 * out.variance_rad2_per_s2(n - 1));
      }
    }
  }
}

}  // namespace
}  // namespace vgyro
