// Static combiners (MATH.md §6): weights and predicted noise against the §8 reference table, the
// subset/dropout behaviour and input validation.
#include "vgyro/filters/static_fuser.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::unique_ptr<Fuser> Make(FuserKind kind, const ArrayNoiseModel& model) {
  FuserOptions opt;
  opt.kind = kind;
  auto f = MakeFuser(opt, model);
  EXPECT_TRUE(f.ok()) << f.status().ToString();
  return f.ok() ? std::move(*f) : nullptr;
}

// MATH.md §8 table (T = 1 s, so per-sample and PSD values coincide): c'Q_d c and c'R_d c, 7 digits.
TEST(StaticFuserTest, ReproducesSixGyroTable) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  struct Row { FuserKind kind; double q, r; };
  const Row rows[] = {{FuserKind::kAverage, 2.465444e-14, 3.004630e-08},
                      {FuserKind::kDiagonal, 8.238758e-15, 6.933611e-08},
                      {FuserKind::kOlc, 5.793185e-15, 1.038312e-07}};
  for (const Row& row : rows) {
    auto f = Make(row.kind, model);
    ASSERT_NE(f, nullptr);
    EXPECT_NEAR(f->Predicted().rrw_psd_rad2_per_s3, row.q, 1e-6 * row.q) << f->name();
    EXPECT_NEAR(f->Predicted().arw_psd_rad2_per_s, row.r, 1e-6 * row.r) << f->name();
    EXPECT_NEAR(f->weights().sum(), 1.0, 1e-12);
  }
  auto olc = Make(FuserKind::kOlc, model);
  const Eigen::VectorXd c_ref = (Eigen::VectorXd(6) << 0.5600, 0.1196, -0.0145, -0.0039, 0.3480, -0.0092).finished();
  EXPECT_EIGEN_NEAR(olc->weights(), c_ref, 0.0, 5e-5);
  EXPECT_NEAR(olc->Predicted().rrw_psd_rad2_per_s3, *model.DriftBound(), 1e-12 * *model.DriftBound());
  auto avg = Make(FuserKind::kAverage, model);
  EXPECT_NEAR(avg->Predicted().rrw_psd_rad2_per_s3 / olc->Predicted().rrw_psd_rad2_per_s3, 4.26, 0.005);
}

TEST(StaticFuserTest, DropoutUsesSubsetOptimalWeights) {
  const ArrayNoiseModel model = ReferenceSixGyroModel();
  auto f = Make(FuserKind::kOlc, model);
  Eigen::VectorXd y = Eigen::VectorXd::LinSpaced(6, 1.0, 6.0);
  y(0) = kNaN;
  auto r = f->Update(0.0, y);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, FuseStatus::kSubset);
  EXPECT_EQ(r->gyros_used_mask, 0b111110u);
  EXPECT_EQ(r->gyros_used, 5);
  auto sub = model.Subset({1, 2, 3, 4, 5});
  ASSERT_TRUE(sub.ok());
  auto c = StaticCombinerWeights(FuserKind::kOlc, sub->Q_rad2_per_s3(), {});
  ASSERT_TRUE(c.ok());
  EXPECT_NEAR(r->rate_rad_s, c->dot(y.tail(5)), 1e-12);
  y.setConstant(kNaN);
  r = f->Update(1.0, y);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->status, FuseStatus::kNoGyros);
  EXPECT_TRUE(std::isnan(r->rate_rad_s));
  EXPECT_EQ(f->epochs_without_gyros(), 1);
}

TEST(StaticFuserTest, RejectsBadInput) {
  auto f = Make(FuserKind::kAverage, ReferenceSixGyroModel());
  EXPECT_FALSE(f->Update(0.0, Eigen::VectorXd::Zero(5)).ok());
  Eigen::VectorXd y = Eigen::VectorXd::Zero(6);
  y(2) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(f->Update(0.0, y).ok());
  y(2) = 0;
  EXPECT_TRUE(f->Update(0.0, y).ok());
  EXPECT_FALSE(f->Update(0.0, y).ok());   // time must increase
  EXPECT_EQ(f->epochs(), 1);
}

// An indefinite Q with 1'Q^-1 1 > 0: Eq. 43 still has a solution, but it is a stationary point of c'Qc
// on 1'c = 1, not a minimum (c'Qc is unbounded below there). The OLC rule must refuse it and name the
// ways out (the regularized rule, the truncated pseudo-inverse).
TEST(StaticFuserTest, OlcRefusesAnIndefiniteQ) {
  Eigen::MatrixXd q(2, 2);
  q << 2.0, 0.0, 0.0, -1.0;  // 1'Q^-1 1 = 0.5 - 1 < 0: refused by the sign test as well
  Eigen::MatrixXd q2(3, 3);
  q2 << 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -4.0;  // 1'Q^-1 1 = 1 + 1 - 0.25 = 1.75 > 0, indefinite
  FuserOptions opt;
  opt.kind = FuserKind::kOlc;
  auto c = StaticCombinerWeights(FuserKind::kOlc, q2, opt);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(c.status().message().find("indefinite"), std::string::npos) << c.status().message();
  EXPECT_NE(c.status().message().find("olc-reg"), std::string::npos) << c.status().message();
  EXPECT_FALSE(StaticCombinerWeights(FuserKind::kOlc, q, opt).ok());
  // A positive definite Q of the same shape works and gives the textbook weights.
  q2(2, 2) = 4.0;
  auto ok = StaticCombinerWeights(FuserKind::kOlc, q2, opt);
  ASSERT_TRUE(ok.ok()) << ok.status().message();
  EXPECT_NEAR((*ok)(0), 1.0 / 2.25, 1e-15);
  EXPECT_NEAR((*ok)(2), 0.25 / 2.25, 1e-15);
}

}  // namespace
}  // namespace vgyro
