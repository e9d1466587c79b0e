// Shared test helpers: Eigen comparisons that print both matrices, and paths to the reference data in tests/data/.
#ifndef VGYRO_TESTS_TEST_UTIL_H_
#define VGYRO_TESTS_TEST_UTIL_H_

#include <cmath>
#include <sstream>
#include <string>

#include <Eigen/Core>
#include <gtest/gtest.h>

namespace vgyro::testing {

// A reference file of tests/data/ (provenance and licences: tests/data/README.md). The suite reads no file
// outside the repository (tests/self_contained_check.sh checks it).
inline std::string TestDataPath(const std::string& rel) { return std::string(VGYRO_SOURCE_DIR) + "/tests/data/" + rel; }

// Deprecated (kept for compatibility with code written when the data lived outside the repository): "data/X"
// is tests/data/X.
inline std::string SharedPath(const std::string& rel) {
  return rel.rfind("data/", 0) == 0 ? TestDataPath(rel.substr(5)) : TestDataPath(rel);
}

// |a - b| <= abs_tol + rel_tol * |b| elementwise.
inline ::testing::AssertionResult EigenNear(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double rel_tol,
                                            double abs_tol = 0.0) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return ::testing::AssertionFailure() << "size " << a.rows() << "x" << a.cols() << " vs " << b.rows() << "x"
                                         << b.cols();
  }
  for (Eigen::Index i = 0; i < a.rows(); ++i) {
    for (Eigen::Index j = 0; j < a.cols(); ++j) {
      const double d = std::abs(a(i, j) - b(i, j));
      if (!(d <= abs_tol + rel_tol * std::abs(b(i, j)))) {
        std::ostringstream os;
        os.precision(17);
        os << "entry (" << i << "," << j << "): " << a(i, j) << " vs " << b(i, j) << " (diff " << d << ")\n a =\n"
           << a << "\n b =\n" << b << "\n a - b =\n" << (a - b);
        return ::testing::AssertionFailure() << os.str();
      }
    }
  }
  return ::testing::AssertionSuccess();
}

}  // namespace vgyro::testing

#define EXPECT_EIGEN_NEAR(a, b, rel, abs) EXPECT_TRUE(::vgyro::testing::EigenNear((a), (b), (rel), (abs)))

#endif  // VGYRO_TESTS_TEST_UTIL_H_
