// Allan estimators: scale grids, bad input, streaming accumulator == batch, confidence bounds.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/allan/allan.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/simulator.h"

namespace vgyro {
namespace {

using ::testing::HasSubstr;

Eigen::MatrixXd Simulate(int g, std::int64_t n, std::uint64_t seed) {
  Eigen::MatrixXd R = Eigen::MatrixXd::Identity(g, g), Q = Eigen::MatrixXd::Identity(g, g) * 1e-3;
  for (int i = 0; i + 1 < g; ++i) {
    R(i, i + 1) = R(i + 1, i) = 0.3;
    Q(i, i + 1) = Q(i + 1, i) = -0.4e-3;
  }
  auto model = ArrayNoiseModel::FromPerSample(1.0, R, Q);
  EXPECT_TRUE(model.ok());
  SimulatorOptions opt;
  opt.seed = seed;
  auto sim = ArraySimulator::Create(*model, opt);
  EXPECT_TRUE(sim.ok());
  Eigen::MatrixXd y(g, n);
  sim->Generate(y);
  return y;
}

TEST(AllanEstimator, ScaleGrids) {
  auto octave = MakeScales("octave", 1000, AllanEstimator::kNonOverlapping);  // floor(log2 1000) = 9, J = 6
  ASSERT_TRUE(octave.ok());
  EXPECT_EQ(*octave, (std::vector<std::int64_t>{2, 4, 8, 16, 32, 64}));
  auto ov = MakeScales("octave", 1000, AllanEstimator::kOverlapping);
  ASSERT_TRUE(ov.ok());
  EXPECT_EQ(ov->back(), 256);
  auto decade = MakeScales("decade", 1000, AllanEstimator::kOverlapping);
  EXPECT_EQ(*decade, (std::vector<std::int64_t>{1, 10, 100}));
  auto per = MakeScales("4/decade", 1000, AllanEstimator::kOverlapping);
  EXPECT_EQ(*per, (std::vector<std::int64_t>{1, 2, 3, 6, 10, 18, 32, 56, 100, 178, 316}));
  auto list = MakeScales("7, 3,3", 100, AllanEstimator::kNonOverlapping);
  EXPECT_EQ(*list, (std::vector<std::int64_t>{3, 7}));
  EXPECT_EQ(MakeScales("x", 100, AllanEstimator::kNonOverlapping).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MakeScales("all", 100, AllanEstimator::kNonOverlapping)->size(), 12u);
}

TEST(AllanEstimator, FewerThanTwoClustersIsOutOfRange) {
  const Eigen::MatrixXd y = Simulate(2, 100, 1);
  auto r = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kNonOverlapping, {10, 51});
  ASSERT_EQ(r.status().code(), StatusCode::kOutOfRange);
  EXPECT_THAT(r.status().message(), HasSubstr("102 rate samples"));
  EXPECT_THAT(r.status().message(), HasSubstr("has 100"));
  auto s = MakeScales("octave", 10, AllanEstimator::kNonOverlapping);
  ASSERT_EQ(s.status().code(), StatusCode::kOutOfRange);
  EXPECT_THAT(s.status().message(), HasSubstr("needs at least 16"));
  // Angle input: N = 100 angles are 99 rate samples.
  auto a = ComputeAllanCovariance(y, 1.0, InputKind::kAngle, AllanEstimator::kOverlapping, {50});
  ASSERT_EQ(a.status().code(), StatusCode::kOutOfRange);
  EXPECT_THAT(a.status().message(), HasSubstr("has 99"));
}

TEST(AllanEstimator, NonFiniteSampleNamesTheEpoch) {
  Eigen::MatrixXd y = Simulate(3, 200, 2);
  y(2, 137) = std::numeric_limits<double>::quiet_NaN();
  for (AllanEstimator est : {AllanEstimator::kNonOverlapping, AllanEstimator::kOverlapping}) {
    auto r = ComputeAllanCovariance(y, 1.0, InputKind::kRate, est, {2, 4});
    ASSERT_EQ(r.status().code(), StatusCode::kInvalidArgument);
    EXPECT_THAT(r.status().message(), HasSubstr("epoch 137"));
    EXPECT_THAT(r.status().message(), HasSubstr("gyro 2"));
  }
  NonOverlappingOctaveAccumulator acc(3, 1.0);
  ASSERT_TRUE(acc.Push(y.leftCols(100)).ok());
  const Status st = acc.Push(y.rightCols(100));
  EXPECT_THAT(st.message(), HasSubstr("epoch 137"));
  EXPECT_EQ(acc.num_samples(), 100);  // state kept
  // A long chunk is checked block by block while it is fed; an error late in it restores the state,
  // so pushing the clean data afterwards gives exactly the batch result.
  const std::int64_t n = 20000;
  Eigen::MatrixXd z = Simulate(3, n, 5);
  NonOverlappingOctaveAccumulator big(3, 1.0, InputKind::kRate, false);
  ASSERT_TRUE(big.Push(z.leftCols(5000)).ok());
  Eigen::MatrixXd bad = z.rightCols(n - 5000);
  bad(1, 14000) = std::numeric_limits<double>::infinity();
  const Status st_big = big.Push(bad);
  EXPECT_EQ(st_big.code(), StatusCode::kInvalidArgument);
  EXPECT_THAT(st_big.message(), HasSubstr("epoch 19000"));
  EXPECT_THAT(st_big.message(), HasSubstr("gyro 1"));
  EXPECT_EQ(big.num_samples(), 5000);
  ASSERT_TRUE(big.Push(z.rightCols(n - 5000)).ok());
  auto streamed = big.Finish();
  auto m = MakeScales("octave", n, AllanEstimator::kNonOverlapping);
  auto batch = ComputeAllanCovariance(z, 1.0, InputKind::kRate, AllanEstimator::kNonOverlapping, *m);
  ASSERT_TRUE(streamed.ok() && batch.ok());
  for (size_t s = 0; s < batch->m.size(); ++s) {
    EXPECT_TRUE((streamed->ac[s].array() == batch->ac[s].array()).all()) << "m = " << batch->m[s];
  }
}

// Without m = 1 the accumulator forms level 1 straight from the samples for runs of 8 or more and takes
// the general path for shorter ones and for the columns that align its state (an unpaired sample, an
// unpaired level-1 sum, the first level-1 sum). Irregular chunk sizes reach every combination of these
// states at every offset within the rank-update blocks; 6 gyros leave a scalar row tail. All must give
// the same bits as one chunk of 1 sample at a time (general path only) and as the batch call.
TEST(AllanEstimator, StreamingIrregularChunksEqualOneSampleAtATimeExactly) {
  const std::int64_t n = 20011;
  const Eigen::MatrixXd y = Simulate(6, n, 5);
  NonOverlappingOctaveAccumulator one(6, 0.01, InputKind::kRate, false);
  for (Eigen::Index k = 0; k < n; ++k) ASSERT_TRUE(one.Push(y.middleCols(k, 1)).ok());
  auto ref = one.Finish();
  ASSERT_TRUE(ref.ok());
  auto batch = ComputeAllanCovariance(y, 0.01, InputKind::kRate, AllanEstimator::kNonOverlapping, ref->m);
  ASSERT_TRUE(batch.ok());
  for (size_t s = 0; s < ref->m.size(); ++s) {
    EXPECT_TRUE((batch->ac[s].array() == ref->ac[s].array()).all()) << "batch, m = " << ref->m[s];
  }
  const std::vector<std::vector<Eigen::Index>> patterns = {{9}, {1, 9}, {8, 3, 17, 130, 2}, {129}, {255, 1}, {5000, 7}};
  for (const auto& pattern : patterns) {
    NonOverlappingOctaveAccumulator acc(6, 0.01, InputKind::kRate, false);
    size_t i = 0;
    for (Eigen::Index k = 0; k < n;) {
      const Eigen::Index c = std::min<Eigen::Index>(pattern[i++ % pattern.size()], n - k);
      ASSERT_TRUE(acc.Push(y.middleCols(k, c)).ok());
      k += c;
    }
    auto set = acc.Finish();
    ASSERT_TRUE(set.ok());
    ASSERT_EQ(set->m, ref->m);
    for (size_t s = 0; s < set->m.size(); ++s) {
      EXPECT_EQ(set->count[s], ref->count[s]);
      EXPECT_TRUE((set->ac[s].array() == ref->ac[s].array()).all())
          << "pattern starting " << pattern[0] << ", m = " << set->m[s];
    }
  }
}

TEST(AllanEstimator, StreamingAccumulatorEqualsBatchExactly) {
  const std::int64_t n = 100003;
  const Eigen::MatrixXd y = Simulate(4, n, 3);
  auto m = MakeScales("octave", n, AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(m.ok());
  auto batch = ComputeAllanCovariance(y, 0.01, InputKind::kRate, AllanEstimator::kNonOverlapping, *m);
  ASSERT_TRUE(batch.ok());
  for (Eigen::Index chunk : {1, 7, 256, 4096, 65536}) {
    NonOverlappingOctaveAccumulator acc(4, 0.01, InputKind::kRate, false);
    for (Eigen::Index k = 0; k < n; k += chunk) ASSERT_TRUE(acc.Push(y.middleCols(k, std::min(chunk, n - k))).ok());
    auto set = acc.Finish();
    ASSERT_TRUE(set.ok());
    ASSERT_EQ(set->m, batch->m);
    for (size_t s = 0; s < set->m.size(); ++s) {
      EXPECT_EQ(set->count[s], batch->count[s]);
      EXPECT_TRUE((set->ac[s].array() == batch->ac[s].array()).all()) << "chunk " << chunk << " m = " << set->m[s];
    }
  }
  // Angle input (cumulative sum of the same rates) through both paths.
  Eigen::MatrixXd theta(4, n + 1);
  theta.col(0).setZero();
  for (std::int64_t k = 0; k < n; ++k) theta.col(k + 1) = theta.col(k) + 0.01 * y.col(k);
  auto batch_a = ComputeAllanCovariance(theta, 0.01, InputKind::kAngle, AllanEstimator::kNonOverlapping, *m);
  ASSERT_TRUE(batch_a.ok());
  NonOverlappingOctaveAccumulator acc(4, 0.01, InputKind::kAngle, false);
  for (Eigen::Index k = 0; k <= n; k += 1000) ASSERT_TRUE(acc.Push(theta.middleCols(k, std::min<Eigen::Index>(1000, n + 1 - k))).ok());
  auto set_a = acc.Finish();
  ASSERT_TRUE(set_a.ok());
  for (size_t s = 0; s < set_a->m.size(); ++s) {
    EXPECT_TRUE((set_a->ac[s].array() == batch_a->ac[s].array()).all()) << "angle, m = " << set_a->m[s];
    EXPECT_EIGEN_NEAR(set_a->ac[s], batch->ac[s], 1e-9, 1e-15);  // same rates, other rounding
  }
}

TEST(AllanEstimator, OverlappingAndNonOverlappingAgreeAtM1AndDiagonalOnly) {
  const Eigen::MatrixXd y = Simulate(3, 5000, 4);
  auto a = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kNonOverlapping, {1, 3, 8});
  auto b = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, {1, 3, 8});
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EIGEN_NEAR(a->ac[0], b->ac[0], 1e-12, 0.0);  // m = 1: the same terms
  EXPECT_EQ(a->count, (std::vector<std::int64_t>{4999, 1665, 624}));
  EXPECT_EQ(b->count, (std::vector<std::int64_t>{4999, 4995, 4985}));
  auto d = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, {1, 3, 8}, false);
  ASSERT_TRUE(d.ok());
  EXPECT_TRUE(d->diagonal_only);
  for (size_t s = 0; s < 3; ++s) {
    EXPECT_EIGEN_NEAR(Eigen::MatrixXd(d->ac[s].diagonal()), Eigen::MatrixXd(b->ac[s].diagonal()), 1e-12, 0.0);
    EXPECT_EQ(d->ac[s](0, 1), 0.0);
  }
  // Virtual gyro identity: AV of c'y equals c' AC c for the estimates.
  Eigen::Vector3d c(0.5, 0.3, 0.2);
  const Eigen::MatrixXd v = c.transpose() * y;
  auto av = ComputeAllanCovariance(v, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, {1, 3, 8});
  for (size_t s = 0; s < 3; ++s) EXPECT_NEAR(av->ac[s](0, 0), c.dot(b->ac[s] * c), 1e-12 * av->ac[s](0, 0));
}

TEST(AllanEstimator, BoundsEdfAndCoverage) {
  // White noise, non-overlapping: Var(AV) / AV^2 = (3M - 4)/(M - 1)^2 (Lesage & Audoin 1973),
  // so edf = 2 (M - 1)^2 / (3M - 4).
  const std::int64_t n = 4096;
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kNonOverlapping;
  set.sample_period_s = 1.0;
  set.num_samples = n;
  set.m = {1, 16, 256};
  for (std::int64_t m : set.m) {
    set.ac.push_back(Eigen::MatrixXd::Constant(1, 1, 1.0 / static_cast<double>(m)));
    set.count.push_back(n / m - 1);
  }
  const Eigen::MatrixXd R = Eigen::MatrixXd::Identity(1, 1), Q = Eigen::MatrixXd::Zero(1, 1);
  auto b = AllanConfidenceBounds(set, R, Q);
  ASSERT_TRUE(b.ok());
  for (size_t s = 0; s < 3; ++s) {
    const double M = static_cast<double>(n / set.m[s]);
    EXPECT_NEAR(b->edf(static_cast<Eigen::Index>(s), 0), 2.0 * (M - 1) * (M - 1) / (3 * M - 4), 1e-9 * M);
    EXPECT_LT(b->adev_lo(static_cast<Eigen::Index>(s), 0), b->adev(static_cast<Eigen::Index>(s), 0));
    EXPECT_GT(b->adev_hi(static_cast<Eigen::Index>(s), 0), b->adev(static_cast<Eigen::Index>(s), 0));
  }
  // Coverage of the true ADEV by the 68.3 % interval on simulated records (true model given). Every
  // interval comes from its own record (K = 2400 records; record r uses estimator r mod 2 and scale
  // (r / 2) mod 3), so the K hits are independent Bernoulli trials and the coverage has binomial SE
  // sqrt(0.683 x 0.317 / 2400) = 0.0095; checked within 4 SE (0.038), overall and per estimator
  // (n = 1200, SE 0.0134, 4 SE = 0.054). (It was 400 records x 3 scales x 2 estimators on the same
  // records, correlated, at an underived +-0.06.)
  const Eigen::MatrixXd Qd = Eigen::MatrixXd::Constant(1, 1, 1e-3);
  auto model = ArrayNoiseModel::FromPerSample(1.0, R, Qd);
  ASSERT_TRUE(model.ok());
  constexpr int kRecords = 2400;
  int inside = 0, inside_est[2] = {0, 0}, total_est[2] = {0, 0};
  std::vector<double> r_fit, q_fit;
  Eigen::MatrixXd y(1, n);
  const std::int64_t scales[3] = {4, 64, 256};
  for (int r = 0; r < kRecords; ++r) {
    SimulatorOptions opt;
    opt.seed = 500 + static_cast<std::uint64_t>(r);
    auto sim = ArraySimulator::Create(*model, opt);
    sim->Generate(y);
    const int e = r % 2;
    const AllanEstimator est = e == 0 ? AllanEstimator::kNonOverlapping : AllanEstimator::kOverlapping;
    const std::int64_t m = scales[(r / 2) % 3];
    auto s = ComputeAllanCovariance(y, 1.0, InputKind::kRate, est, {m});
    ASSERT_TRUE(s.ok());
    auto bb = AllanConfidenceBounds(*s, R, Qd);
    ASSERT_TRUE(bb.ok());
    const double truth = std::sqrt(AllanCovarianceMean(R, Qd, m)(0, 0));
    const bool hit = bb->adev_lo(0, 0) <= truth && truth <= bb->adev_hi(0, 0);
    inside += hit ? 1 : 0;
    inside_est[e] += hit ? 1 : 0;
    ++total_est[e];
  }
  const double coverage = static_cast<double>(inside) / kRecords;
  std::cout << "68.3 % bound coverage: " << coverage << " over " << kRecords << " independent intervals (non-overlapping "
            << static_cast<double>(inside_est[0]) / total_est[0] << ", overlapping "
            << static_cast<double>(inside_est[1]) / total_est[1] << ")\n";
  EXPECT_NEAR(coverage, 0.683, 4 * std::sqrt(0.683 * 0.317 / kRecords));
  for (int e = 0; e < 2; ++e) {
    EXPECT_NEAR(static_cast<double>(inside_est[e]) / total_est[e], 0.683, 4 * std::sqrt(0.683 * 0.317 / total_est[e])) << e;
  }
  // Bounds without a model: the simple fit recovers a white + random-walk curve.
  auto fit_set = ComputeAllanCovariance(y, 1.0, InputKind::kRate, AllanEstimator::kOverlapping, {1, 4, 16, 64, 256, 1024});
  const SimpleAllanFit fit = FitSimpleAllanModel(*fit_set);
  EXPECT_NEAR(fit.R_d(0), 1.0, 0.1);
  EXPECT_GT(fit.Q_d(0), 0.0);
  auto auto_bounds = AllanConfidenceBounds(*fit_set);
  ASSERT_TRUE(auto_bounds.ok());
  EXPECT_TRUE(auto_bounds->edf.allFinite());
}

// FitSimpleAllanModel on exact curves (no noise): a relative least-squares fit of R_d/m + Q_d m/3 must
// return the curve's own coefficients to rounding, clamp a negative coefficient to 0 (the one-term
// alternative), and fit each gyro of a set separately.
TEST(AllanEstimator, SimpleFitRecoversExactCurves) {
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kOverlapping;
  set.sample_period_s = 0.01;
  set.num_samples = 1 << 20;
  set.m = {1, 2, 4, 16, 64, 256, 1024, 4096, 16384};
  const double r_d[3] = {2.5e-3, 1e-4, 4e-2}, q_d[3] = {3e-9, 0.0, 1e-5};
  for (std::int64_t m : set.m) {
    Eigen::MatrixXd ac = Eigen::MatrixXd::Zero(3, 3);
    const double md = static_cast<double>(m);
    for (int i = 0; i < 3; ++i) ac(i, i) = r_d[i] / md + q_d[i] * md / 3.0;
    ac(0, 1) = ac(1, 0) = 1e-5 / md;   // off-diagonal entries are not used
    set.ac.push_back(ac);
    set.count.push_back(set.num_samples - 2 * m + 1);
  }
  const SimpleAllanFit fit = FitSimpleAllanModel(set);
  ASSERT_EQ(fit.R_d.size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(fit.R_d(i), r_d[i], 1e-10 * r_d[i]) << i;
    EXPECT_NEAR(fit.Q_d(i), q_d[i], 1e-10 * q_d[i] + 1e-22) << i;
  }
  // A curve that falls faster than 1/m at large m would need Q_d < 0: the fit keeps Q_d = 0.
  AllanCovarianceSet falling = set;
  for (size_t k = 0; k < falling.m.size(); ++k) {
    const double md = static_cast<double>(falling.m[k]);
    falling.ac[k] = Eigen::MatrixXd::Constant(1, 1, 1e-2 / md - 1e-9 * md);
    if (falling.ac[k](0, 0) <= 0) falling.ac[k](0, 0) = 1e-2 / md * 0.5;
  }
  const SimpleAllanFit f2 = FitSimpleAllanModel(falling);
  EXPECT_EQ(f2.Q_d(0), 0.0);
  EXPECT_GT(f2.R_d(0), 0.0);
}

}  // namespace
}  // namespace vgyro
