// MinimumDriftWeights: the one implementation of c = M^-1 1 / (1'M^-1 1) (paper Eq. 43) and its one
// singularity rule (min_drift_weights.h). Expected values are closed forms for diagonal matrices,
// c_i = (1/d_i) / sum_k (1/d_k), exact up to a few roundings (tolerance 1e-15 relative).
#include <limits>

#include <gtest/gtest.h>

#include <Eigen/Core>

#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/min_drift_weights.h"

namespace vgyro {
namespace {

Eigen::MatrixXd Diag(std::initializer_list<double> d) {
  Eigen::VectorXd v(static_cast<Eigen::Index>(d.size()));
  Eigen::Index i = 0;
  for (double x : d) v(i++) = x;
  return v.asDiagonal();
}

TEST(MinimumDriftWeights, PositiveDefiniteGivesTheClosedForm) {
  auto md = MinimumDriftWeights(Diag({1.0, 2.0, 4.0}));
  ASSERT_TRUE(md.ok()) << md.status().ToString();
  const double s = 1.0 + 0.5 + 0.25;
  EXPECT_NEAR(md->ones_inv_ones, s, 1e-15 * s);
  EXPECT_NEAR(md->weights(0), 1.0 / s, 1e-15);
  EXPECT_NEAR(md->weights(1), 0.5 / s, 1e-15);
  EXPECT_NEAR(md->weights(2), 0.25 / s, 1e-15);
  // The same number through the model's bound.
  auto b = InverseOnesQuadratic(Diag({1.0, 2.0, 4.0}));
  ASSERT_TRUE(b.ok());
  EXPECT_NEAR(*b, 1.0 / s, 1e-15);
}

TEST(MinimumDriftWeights, ReferenceArrayWeightsSolveTheSystem) {
  const Eigen::MatrixXd Q = ReferenceSixGyroModel().Q_per_sample();
  auto md = MinimumDriftWeights(Q);
  ASSERT_TRUE(md.ok());
  // Q c = (1 / s) 1 and 1'c = 1 (residuals at the rounding level of a 6 x 6 solve: 1e-12 relative).
  const Eigen::VectorXd r = Q * md->weights - Eigen::VectorXd::Constant(6, 1.0 / md->ones_inv_ones);
  EXPECT_LE(r.cwiseAbs().maxCoeff(), 1e-12 / md->ones_inv_ones);
  EXPECT_NEAR(md->weights.sum(), 1.0, 1e-14);
}

TEST(MinimumDriftWeights, OneSingularityRule) {
  // Singular.
  auto sing = MinimumDriftWeights(Diag({1.0, 0.0}));
  ASSERT_FALSE(sing.ok());
  EXPECT_EQ(sing.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(sing.status().message().find("Q is singular"), std::string::npos) << sing.status().message();
  // Indefinite with 1'Q^-1 1 = 1 + 1 - 0.25 = 1.75 > 0: refused by default (a stationary point, not a
  // minimum), given on request.
  const Eigen::MatrixXd ind = Diag({1.0, 1.0, -4.0});
  auto refused = MinimumDriftWeights(ind);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("indefinite"), std::string::npos) << refused.status().message();
  MinimumDriftOptions allow;
  allow.indefinite = IndefiniteMatrix::kAllow;
  auto allowed = MinimumDriftWeights(ind, allow);
  ASSERT_TRUE(allowed.ok()) << allowed.status().ToString();
  EXPECT_NEAR(allowed->ones_inv_ones, 1.75, 1e-15);
  EXPECT_NEAR(allowed->weights(2), -0.25 / 1.75, 1e-15);
  // Indefinite with 1'Q^-1 1 = 0.5 - 1 < 0: refused; allowed gives c = (0.5, -1) / (-0.5) = (-1, 2).
  auto neg = MinimumDriftWeights(Diag({2.0, -1.0}), allow);
  ASSERT_TRUE(neg.ok());
  EXPECT_NEAR(neg->weights(0), -1.0, 1e-15);
  EXPECT_NEAR(neg->weights(1), 2.0, 1e-15);
  EXPECT_FALSE(MinimumDriftWeights(Diag({2.0, -1.0})).ok());
  // 1'Q^-1 1 = 0: no weights even when allowed.
  EXPECT_FALSE(MinimumDriftWeights(Diag({1.0, -1.0}), allow).ok());
  // Not finite, not square, empty.
  Eigen::MatrixXd nan = Diag({1.0, 1.0});
  nan(0, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(MinimumDriftWeights(nan).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MinimumDriftWeights(Eigen::MatrixXd(2, 3)).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MinimumDriftWeights(Eigen::MatrixXd()).status().code(), StatusCode::kInvalidArgument);
  // The model's bound follows the same rule.
  EXPECT_FALSE(InverseOnesQuadratic(ind).ok());
}

}  // namespace
}  // namespace vgyro
