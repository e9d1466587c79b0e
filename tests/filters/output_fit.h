// Test helper: the noise of one fused output as a virtual gyro, measured by an Allan analysis.
//
// The overlapping Allan variance of the output at octave scales is fitted by generalized least squares
// to AV(m) = R_d/m + Q_d m/3 (MATH.md §2), with the exact covariance of the estimates across scales
// (AllanEstimateCovariance, Isserlis) evaluated at the current fit and iterated to convergence: the Allan
// layer's FitWhiteAndRandomWalk (vgyro/allan/white_random_walk_fit.h), the same fit `vgyro compare` and
// `vgyro validate` use. The standard errors are the GLS ones, sqrt(diag((H'C^-1 H)^-1)): exact for an
// output that is white noise plus a random walk (every static combiner), approximate for the Kalman
// filter's output.
#ifndef VGYRO_TESTS_FILTERS_OUTPUT_FIT_H_
#define VGYRO_TESTS_FILTERS_OUTPUT_FIT_H_

#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>
#include <gtest/gtest.h>

#include "vgyro/allan/allan.h"
#include "vgyro/allan/white_random_walk_fit.h"

namespace vgyro::testing {

struct OutputFit {
  double R = 0, Q = 0;          // PSD, rad^2/s and rad^2/s^3
  double R_se = 0, Q_se = 0;    // standard errors
};

class OutputFitter {
 public:
  // For records of n samples at period T.
  OutputFitter(std::int64_t n, double T) : n_(n), T_(T) {
    auto m = MakeScales("octave", n, AllanEstimator::kOverlapping);
    EXPECT_TRUE(m.ok());
    m_ = *m;
    table_ = ComputeKernelTable(AllanEstimator::kOverlapping, n, m_);
  }

  // rows: k outputs (k x n); returns one fit per row, using the scales m >= min_m only.
  std::vector<OutputFit> Fit(const Eigen::MatrixXd& rows, std::int64_t min_m = 1) const {
    size_t j0 = 0;
    while (j0 < m_.size() && m_[j0] < min_m) ++j0;
    EXPECT_GE(m_.size() - j0, 3u) << "too few scales above m = " << min_m;
    std::vector<OutputFit> fits;
    auto set = ComputeAllanCovariance(rows, T_, InputKind::kRate, AllanEstimator::kOverlapping, m_, false);
    EXPECT_TRUE(set.ok()) << set.status().ToString();
    if (!set.ok()) return fits;
    for (Eigen::Index r = 0; r < rows.rows(); ++r) {
      WhiteRandomWalkFitOptions options;
      options.gyro = static_cast<int>(r);
      options.first_scale = j0;
      const StatusOr<WhiteRandomWalkFit> fit = FitWhiteAndRandomWalk(*set, table_, options);
      EXPECT_TRUE(fit.ok()) << fit.status().ToString();
      OutputFit f;
      if (!fit.ok()) {  // NaN: one fit per row still, and every check on it fails
        f.R = f.Q = f.R_se = f.Q_se = std::numeric_limits<double>::quiet_NaN();
        fits.push_back(f);
        continue;
      }
      f.R = fit->r_rad2_per_s;
      f.Q = fit->q_rad2_per_s3;
      f.R_se = fit->r_stderr_rad2_per_s;
      f.Q_se = fit->q_stderr_rad2_per_s3;
      fits.push_back(f);
    }
    return fits;
  }

 private:
  std::int64_t n_;
  double T_;
  std::vector<std::int64_t> m_;
  AllanKernelTable table_;
};

}  // namespace vgyro::testing

#endif  // VGYRO_TESTS_FILTERS_OUTPUT_FIT_H_
