// Simulator tests: the normal generator, determinism and streaming, and the second moments of the
// generated parts. Fixed seeds; every tolerance is a multiple of the estimator's standard error,
// derived in the comment next to it. The Allan-variance check is tests/allan/simulator_allan_test.cc.
#include "vgyro/models/simulator.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {
namespace {

double NormalCdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

// A full (correlated) 6 x 6 PSD matrix: MATH.md §8's Qm pattern.
Eigen::MatrixXd FullSixBySix() {
  Eigen::MatrixXd m(6, 6);
  m << 1.19, -0.04, 0.48, -0.76, -1.12, -0.26,  //
      -0.04, 2.20, 0.93, 0.05, 0.15, 0.97,      //
      0.48, 0.93, 16.28, -5.98, 0.26, -1.41,    //
      -0.76, 0.05, -5.98, 9.76, 1.91, 2.54,     //
      -1.12, 0.15, 0.26, 1.91, 2.59, 1.14,      //
      -0.26, 0.97, -1.41, 2.54, 1.14, 11.67;
  return m;
}

// Sample covariance S = (1/n) sum x x' of n zero-mean columns, compared with Sigma entry by entry.
// For iid N(0, Sigma) vectors, Var(S_ij) = (Sigma_ij^2 + Sigma_ii Sigma_jj) / n (Isserlis), so the
// tolerance is 4.5 of these standard errors (two-sided p = 7e-6 per entry for a correct generator).
void ExpectCovarianceWithinSe(const Eigen::MatrixXd& x, const Eigen::MatrixXd& sigma, const char* what) {
  const double n = static_cast<double>(x.cols());
  const Eigen::MatrixXd s = x * x.transpose() / n;
  for (Eigen::Index i = 0; i < sigma.rows(); ++i) {
    for (Eigen::Index j = 0; j <= i; ++j) {
      const double se = std::sqrt((sigma(i, j) * sigma(i, j) + sigma(i, i) * sigma(j, j)) / n);
      EXPECT_NEAR(s(i, j), sigma(i, j), 4.5 * se) << what << " entry (" << i << "," << j << "), SE " << se;
    }
  }
}

TEST(NormalRng, SameSeedSameStreamAndFillMatchesSingleCalls) {
  NormalRng a(123), b(123), c(124);
  std::vector<double> fa(1000);
  a.FillNormal(fa.data(), 1000);
  bool differs = false;
  for (int k = 0; k < 1000; ++k) {
    const double vb = b.Normal();
    EXPECT_EQ(fa[static_cast<size_t>(k)], vb) << k;
    differs = differs || c.Normal() != vb;
  }
  EXPECT_TRUE(differs);
}

TEST(NormalRng, ZigguratIsStandardNormal) {
  // n = 2^22 draws. Each check compares an empirical frequency or moment with its exact value:
  //  P(X <= x): SE = sqrt(p (1 - p) / n); checked at points on both sides of the ziggurat's layer
  //    boundaries near the centre, the shoulder and the tail start r = 3.654 (wedges and tail are the
  //    parts that an inexact table or rejection step would distort). Tolerance 4.5 SE.
  //  mean: SE = 1/sqrt(n); variance: SE = sqrt(2/n); 4th moment 3: SE = sqrt((105 - 9)/n).
  const Eigen::Index n = Eigen::Index{1} << 22;
  NormalRng rng(20260101);
  Eigen::VectorXd x(n);
  rng.FillNormal(x.data(), n);
  const double dn = static_cast<double>(n);
  EXPECT_NEAR(x.mean(), 0.0, 4.5 / std::sqrt(dn));
  EXPECT_NEAR(x.squaredNorm() / dn, 1.0, 4.5 * std::sqrt(2.0 / dn));
  EXPECT_NEAR(x.array().pow(4).mean(), 3.0, 4.5 * std::sqrt(96.0 / dn));
  for (double q : {-4.5, -3.7, -3.6, -3.0, -2.2, -1.5, -1.0, -0.5, -0.1, 0.0, 0.05, 0.3, 0.8, 1.2, 1.9, 2.6, 3.3,
                   3.6541528853610088, 3.9, 4.3}) {
    const double p = NormalCdf(q);
    const double freq = static_cast<double>((x.array() <= q).count()) / dn;
    EXPECT_NEAR(freq, p, 4.5 * std::sqrt(p * (1 - p) / dn)) << "P(X <= " << q << ")";
  }
  // Tail beyond r (drawn by the rejection step of layer 0): P(|X| > r) = 2.5865e-4, expect ~1085 draws.
  const double r = 3.6541528853610088;
  const double p_tail = 2.0 * NormalCdf(-r);
  const double tail_freq = static_cast<double>((x.array().abs() > r).count()) / dn;
  EXPECT_NEAR(tail_freq, p_tail, 4.5 * std::sqrt(p_tail / dn));
}

TEST(ArraySimulator, DeterministicPerSeedWhateverTheChunks) {
  const ArrayNoiseModel m = ReferenceSixGyroModel();
  SimulatorOptions opt;
  opt.seed = 9;
  auto one = ArraySimulator::Create(m, opt);
  auto two = ArraySimulator::Create(m, opt);
  ASSERT_TRUE(one.ok() && two.ok());
  Eigen::MatrixXd whole(6, 1000);
  one->Generate(whole);
  Eigen::MatrixXd parts(6, 1000);
  two->Generate(parts.leftCols(1));
  two->Generate(parts.middleCols(1, 377));
  two->Generate(parts.rightCols(622));
  EXPECT_EQ(whole, parts);
  EXPECT_EQ(two->epochs_generated(), 1000);
  opt.seed = 10;
  auto other = ArraySimulator::Create(m, opt);
  Eigen::MatrixXd diff(6, 1000);
  other->Generate(diff);
  EXPECT_NE(diff, whole);
}

TEST(ArraySimulator, RandomWalkIncrementsHaveCovarianceQd) {
  // R = 0 and point sampling: y_k = b_k, so y_{k+1} - y_k = u_k, iid N(0, Q_d) with the reference
  // (full, correlated) Q_d of MATH.md §8.
  const ArrayNoiseModel ref = ReferenceSixGyroModel();
  auto m = ArrayNoiseModel::Create(1.0, Eigen::MatrixXd::Zero(6, 6), ref.Q_rad2_per_s3());
  ASSERT_TRUE(m.ok());
  SimulatorOptions opt;
  opt.seed = 31;
  opt.sampling = RandomWalkSampling::kPoint;
  auto sim = ArraySimulator::Create(*m, opt);
  ASSERT_TRUE(sim.ok());
  const Eigen::Index n = Eigen::Index{1} << 18;
  Eigen::MatrixXd y(6, n + 1);
  sim->Generate(y);
  EXPECT_TRUE(y.col(0).isZero());  // b_0 = 0
  const Eigen::MatrixXd inc = y.rightCols(n) - y.leftCols(n);
  ExpectCovarianceWithinSe(inc, ref.Q_per_sample(), "increments vs Q_d");
}

TEST(ArraySimulator, WhitePartHasCovarianceRd) {
  // Q = 0: y_k = v_k, iid N(0, R_d) with a full correlated R_d (T = 0.01 s, so R_d = R / T).
  const Eigen::MatrixXd r = FullSixBySix() * 1e-6;
  auto m = ArrayNoiseModel::Create(0.01, r, Eigen::MatrixXd::Zero(6, 6));
  ASSERT_TRUE(m.ok());
  for (RandomWalkSampling s : {RandomWalkSampling::kIntervalAverage, RandomWalkSampling::kPoint}) {
    SimulatorOptions opt;
    opt.seed = 77;
    opt.sampling = s;
    auto sim = ArraySimulator::Create(*m, opt);
    Eigen::MatrixXd y(6, Eigen::Index{1} << 18);
    sim->Generate(y);
    ExpectCovarianceWithinSe(y, r / 0.01, "white samples vs R_d");
  }
}

TEST(ArraySimulator, SingularCovariancesUseTheEigenSquareRoot) {
  // R_d of rank 1 (two identical gyros): the generated white parts are equal, variance R_d(0,0).
  Eigen::MatrixXd r(2, 2);
  r << 1.0, 1.0, 1.0, 1.0;
  auto m = ArrayNoiseModel::Create(1.0, r, Eigen::MatrixXd::Zero(2, 2));
  ASSERT_TRUE(m.ok());
  auto sim = ArraySimulator::Create(*m, {});
  Eigen::MatrixXd y(2, 1 << 16);
  sim->Generate(y);
  EXPECT_LT((y.row(0) - y.row(1)).cwiseAbs().maxCoeff(), 1e-12);
  ExpectCovarianceWithinSe(y, r, "rank-1 white");
}

// Both parts together, both sampling modes. With d_k = y_{k+1} - y_k:
//   point:    d_k = u_k + v_{k+1} - v_k;  Cov(d) = Q_d + 2 R_d,  Cov(d_k, d_{k+1}) = -R_d
//   average:  d_k = u_k/2 + u_{k+1}/2 + w_{k+1} - w_k,  w = v + e, Cov(w) = R_d + Q_d/12;
//             Cov(d) = Q_d/2 + 2 R_d + Q_d/6,  Cov(d_k, d_{k+1}) = Q_d/4 - R_d - Q_d/12 = Q_d/6 - R_d
// so in both modes Q_d = C0 + 2 C1 (C1 symmetrised), and R_d = -C1 (point) or Q_d/6 - C1 (average).
// The estimates are means of a stationary sequence of products that are independent beyond lag 2,
// so their standard error is estimated by batch means: B = 64 batches of 2^13 epochs, each batch's
// estimate nearly independent of the others (dependence only across 2 epochs at each boundary);
// SE = sd(batch estimates) / sqrt(B). Tolerance 5 SE (the SE itself is known to ~9 %, sqrt(1/(2B))).
TEST(ArraySimulator, BothPartsTogetherMatchQdAndRd) {
  const Eigen::MatrixXd r = FullSixBySix() * 1e-4;                    // R (rad^2/s), T = 0.1 s
  const Eigen::MatrixXd q = FullSixBySix().reverse() * 1e-3 + 0.02 * Eigen::MatrixXd::Identity(6, 6);
  const double t = 0.1;
  auto m = ArrayNoiseModel::Create(t, r, q);
  ASSERT_TRUE(m.ok()) << m.status().ToString();
  const Eigen::MatrixXd r_d = m->R_per_sample(), q_d = m->Q_per_sample();
  for (RandomWalkSampling s : {RandomWalkSampling::kIntervalAverage, RandomWalkSampling::kPoint}) {
    SimulatorOptions opt;
    opt.seed = 5;
    opt.sampling = s;
    auto sim = ArraySimulator::Create(*m, opt);
    const int batches = 64;
    const Eigen::Index len = 1 << 13;
    std::vector<Eigen::MatrixXd> qe, re;
    Eigen::MatrixXd y(6, len + 2);
    Eigen::MatrixXd carry;
    for (int b = 0; b < batches; ++b) {
      if (b == 0) {
        sim->Generate(y);
      } else {  // batches continue the same record: the last 2 epochs of the previous batch come first
        y.leftCols(2) = carry;
        sim->Generate(y.rightCols(len));
      }
      carry = y.rightCols(2);
      const Eigen::MatrixXd d = y.rightCols(len + 1) - y.leftCols(len + 1);
      const Eigen::MatrixXd c0 = d.leftCols(len) * d.leftCols(len).transpose() / static_cast<double>(len);
      Eigen::MatrixXd c1 = d.leftCols(len) * d.rightCols(len).transpose() / static_cast<double>(len);
      c1 = 0.5 * (c1 + c1.transpose()).eval();
      const Eigen::MatrixXd qhat = c0 + 2.0 * c1;
      qe.push_back(qhat);
      re.push_back(s == RandomWalkSampling::kPoint ? Eigen::MatrixXd(-c1) : Eigen::MatrixXd(qhat / 6.0 - c1));
    }
    auto check = [&](const std::vector<Eigen::MatrixXd>& est, const Eigen::MatrixXd& truth, const char* what) {
      Eigen::MatrixXd mean = Eigen::MatrixXd::Zero(6, 6), sq = Eigen::MatrixXd::Zero(6, 6);
      for (const auto& e : est) {
        mean += e / batches;
        sq += e.cwiseProduct(e) / batches;
      }
      const Eigen::MatrixXd se = ((sq - mean.cwiseProduct(mean)) * batches / (batches - 1.0) / batches).cwiseSqrt();
      for (int i = 0; i < 6; ++i) {
        for (int j = 0; j <= i; ++j) {
          EXPECT_NEAR(mean(i, j), truth(i, j), 5.0 * se(i, j))
              << what << " (" << i << "," << j << ") sampling " << static_cast<int>(s);
        }
      }
    };
    check(qe, q_d, "Q_d");
    check(re, r_d, "R_d");
  }
}

TEST(ArraySimulator, RateProfileIsAddedToEveryGyro) {
  auto m = ArrayNoiseModel::Create(0.5, Eigen::MatrixXd::Zero(2, 2), Eigen::MatrixXd::Zero(2, 2));
  SimulatorOptions opt;
  auto p = RateProfile::Parse("steps:0.25:1");
  ASSERT_TRUE(p.ok());
  opt.profile = *p;
  auto sim = ArraySimulator::Create(*m, opt);
  Eigen::MatrixXd y(2, 6);
  Eigen::VectorXd w;
  sim->Generate(y, &w);
  Eigen::VectorXd expect(6);
  expect << 0, 0, 0.25, 0.25, 0, 0;  // t = 0, 0.5 | 1, 1.5 | 2, 2.5
  EXPECT_EIGEN_NEAR(w, expect, 0.0, 0.0);
  EXPECT_EIGEN_NEAR(Eigen::MatrixXd(y.row(1)), Eigen::MatrixXd(expect.transpose()), 0.0, 0.0);
  EXPECT_EQ(RateProfile::Parse("sin:1").status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(RateProfile::Parse("const:x").status().message().find("'x' is not a finite number"), std::string::npos);
}

}  // namespace
}  // namespace vgyro
