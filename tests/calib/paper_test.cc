// Paper mode (Algorithms 1 and 2, MATH.md §4-5) against the independent R implementation (synimu)
// in tests/data/synimu_vz6: same Allan covariances in, same R, Q and OLC weights out to 1e-9.
#include <cstdint>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/calib/paper.h"
#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

struct Reference {
  std::vector<std::int64_t> m;
  std::vector<Eigen::MatrixXd> ac;
  Eigen::VectorXd alg1_r, alg1_q, olc_c;
  Eigen::MatrixXd alg2_q;
};

Eigen::VectorXd ReadVector(std::istringstream& is) {
  std::vector<double> v;
  double x;
  while (is >> x) v.push_back(x);
  return Eigen::Map<Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

Reference LoadReference() {
  Reference ref;
  std::ifstream in(testing::SharedPath("data/synimu_vz6/vz6_synimu.txt"));
  EXPECT_TRUE(in.good());
  std::string line;
  std::vector<Eigen::VectorXd> q_rows;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream is(line);
    std::string key;
    is >> key;
    if (key == "scales") {
      std::int64_t m;
      while (is >> m) ref.m.push_back(m);
    } else if (key == "acov_m") {
      std::int64_t m;
      is >> m;
      Eigen::VectorXd v = ReadVector(is);
      EXPECT_EQ(v.size(), 36);
      ref.ac.push_back(Eigen::Map<Eigen::MatrixXd>(v.data(), 6, 6));  // column-major
    } else if (key == "alg1_R") {
      ref.alg1_r = ReadVector(is);
    } else if (key == "alg1_Q") {
      ref.alg1_q = ReadVector(is);
    } else if (key == "alg2_Q") {
      q_rows.push_back(ReadVector(is));
    } else if (key == "olc_c") {
      ref.olc_c = ReadVector(is);
    }
  }
  ref.alg2_q.resize(static_cast<Eigen::Index>(q_rows.size()), 6);
  for (size_t i = 0; i < q_rows.size(); ++i) ref.alg2_q.row(static_cast<Eigen::Index>(i)) = q_rows[i].transpose();
  return ref;
}

AllanCovarianceSet SetFromReference(const Reference& ref) {
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kNonOverlapping;
  set.sample_period_s = 1.0;
  set.num_samples = 65536;
  set.m = ref.m;
  set.ac = ref.ac;
  for (std::int64_t m : ref.m) set.count.push_back(65536 / m - 1);
  for (int i = 0; i < 6; ++i) set.gyro_names.push_back("g" + std::to_string(i));
  return set;
}

void ExpectMatchesReference(const PaperFitResult& fit, const Reference& ref, double tol) {
  Eigen::VectorXd r1(6), q1(6);
  for (int i = 0; i < 6; ++i) {
    r1(i) = fit.gyros[i].r_d;
    q1(i) = fit.gyros[i].q_d;
  }
  EXPECT_EIGEN_NEAR(r1, ref.alg1_r, tol, 0.0);
  EXPECT_EIGEN_NEAR(q1, ref.alg1_q, tol, 0.0);
  EXPECT_EIGEN_NEAR(Eigen::MatrixXd(fit.r_d.diagonal()), ref.alg1_r, tol, 0.0);
  // Off-diagonal entries near zero: relative to the scale of the matrix.
  EXPECT_EIGEN_NEAR(fit.q_d, ref.alg2_q, tol, tol * ref.alg2_q.cwiseAbs().maxCoeff());
  // This Q is indefinite and 1'Q^-1 1 < 0 (the README's warning); the weights still exist.
  EXPECT_FALSE(OlcWeights(fit.q_d).ok());
  auto c = OlcWeights(fit.q_d, IndefiniteMatrix::kAllow);
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EIGEN_NEAR(*c, ref.olc_c, tol, tol);
}

TEST(PaperFit, ReproducesSynimuFromItsAllanCovariances) {
  const Reference ref = LoadReference();
  ASSERT_EQ(ref.m.size(), 13u);
  ASSERT_EQ(ref.ac.size(), 13u);
  ASSERT_EQ(ref.alg2_q.rows(), 6);
  auto fit = FitPaper(SetFromReference(ref), {});
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  ExpectMatchesReference(*fit, ref, 1e-9);
  for (const auto& a : fit->gyros) EXPECT_TRUE(a.short_rule_applied);
}

TEST(PaperFit, ReproducesSynimuFromTheRecord) {
  const Reference ref = LoadReference();
  ReadOptions ro;
  ro.sample_rate_hz = 1.0;
  auto rec = ReadRecord(testing::SharedPath("data/synimu_vz6/vz6_input.csv.gz"), ro);
  ASSERT_TRUE(rec.ok()) << rec.status().message();
  ASSERT_EQ(rec->num_epochs(), 65536);
  auto m = MakeScales("octave", rec->num_epochs(), AllanEstimator::kNonOverlapping);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(*m, ref.m);
  auto set = ComputeAllanCovariance(*rec, AllanEstimator::kNonOverlapping, *m);
  ASSERT_TRUE(set.ok()) << set.status().message();
  for (size_t k = 0; k < ref.m.size(); ++k) {
    EXPECT_EIGEN_NEAR(set->ac[k], ref.ac[k], 1e-10, 1e-10 * ref.ac[k].cwiseAbs().maxCoeff()) << "m = " << ref.m[k];
  }
  auto fit = FitPaper(*set, {});
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  ExpectMatchesReference(*fit, ref, 1e-9);
}

TEST(PaperFit, NonPsdResultIsReturnedAsIsAndFlagged) {
  // Make the reference Q indefinite by construction: a strongly negative-correlated pair with
  // equal variances (Q_01 = -1.2 sqrt(Q_00 Q_11)) in an otherwise clean two-gyro Allan set.
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kNonOverlapping;
  set.sample_period_s = 1.0;
  set.num_samples = 1 << 16;
  set.gyro_names = {"a", "b"};
  Eigen::MatrixXd R = Eigen::MatrixXd::Identity(2, 2) * 1e-2;
  Eigen::MatrixXd Q(2, 2);
  Q << 1e-6, -1.2e-6, -1.2e-6, 1e-6;
  auto scales = MakeScales("octave", set.num_samples, set.estimator);
  ASSERT_TRUE(scales.ok());
  set.m = *scales;
  for (std::int64_t m : set.m) {
    set.ac.push_back(R / static_cast<double>(m) + Q * (static_cast<double>(m) / 3.0));
    set.count.push_back(set.num_samples / m - 1);
  }
  auto fit = FitPaper(set, {});
  ASSERT_TRUE(fit.ok()) << fit.status().message();
  EXPECT_FALSE(fit->q_is_psd);
  EXPECT_LT(fit->q_min_eigenvalue, 0.0);
  // Noise-free means: the GLS reproduces the (indefinite) Q exactly, unprojected.
  EXPECT_EIGEN_NEAR(fit->q_d, Q, 1e-6, 0.0);
  bool flagged = false;
  for (const auto& n : fit->notes) flagged = flagged || n.find("not positive semidefinite") != std::string::npos;
  EXPECT_TRUE(flagged);
}

TEST(PaperFit, RejectsConstantAndDuplicatedGyros) {
  AllanCovarianceSet set;
  set.estimator = AllanEstimator::kNonOverlapping;
  set.sample_period_s = 1.0;
  set.num_samples = 1 << 14;
  set.gyro_names = {"a", "b", "c"};
  auto scales = MakeScales("octave", set.num_samples, set.estimator);
  ASSERT_TRUE(scales.ok());
  set.m = *scales;
  for (std::int64_t m : set.m) {
    const double md = static_cast<double>(m);
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(3, 3);
    a(0, 0) = a(1, 1) = a(0, 1) = a(1, 0) = 1.0 / md + 1e-4 * md;  // a and b identical
    a(2, 2) = 2.0 / md + 1e-4 * md;
    set.ac.push_back(a);
    set.count.push_back(set.num_samples / m - 1);
  }
  auto fit = FitPaper(set, {});
  ASSERT_FALSE(fit.ok());
  EXPECT_NE(fit.status().message().find("perfectly correlated"), std::string::npos) << fit.status().message();
  for (auto& a : set.ac) {
    a.row(1).setZero();
    a.col(1).setZero();
  }
  fit = FitPaper(set, {});
  ASSERT_FALSE(fit.ok());
  EXPECT_NE(fit.status().message().find("constant"), std::string::npos) << fit.status().message();
}

}  // namespace
}  // namespace vgyro
