// Test helper: the noise of one fused output as a virtual gyro, measured by an Allan analysis.
//
// The overlapping Allan variance of the output at octave scales is fitted by generalized least squares
// to AV(m) = R_d/m + Q_d m/3 (MATH.md §2), with the exact covariance of the estimates across scales
// (calib: AllanEstimateCovariance, Isserlis) evaluated at the current fit and iterated. The standard
// errors are the GLS ones, sqrt(diag((H'C^-1 H)^-1)): exact for an output that is white noise plus a
// random walk (every static combiner), approximate for the Kalman filter's output.
#ifndef VGYRO_TESTS_FILTERS_OUTPUT_FIT_H_
#define VGYRO_TESTS_FILTERS_OUTPUT_FIT_H_

#include <algorithm>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <gtest/gtest.h>

#include "vgyro/calib/allan.h"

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
    std::vector<AllanEntry> entries;
    for (size_t j = j0; j < m_.size(); ++j) entries.push_back(AllanEntry{static_cast<int>(j), 0, 0});
    std::vector<OutputFit> fits;
    auto set = ComputeAllanCovariance(rows, T_, InputKind::kRate, AllanEstimator::kOverlapping, m_, false);
    EXPECT_TRUE(set.ok()) << set.status().ToString();
    if (!set.ok()) return fits;
    const SimpleAllanFit start = FitSimpleAllanModel(*set);
    const Eigen::Index s = static_cast<Eigen::Index>(entries.size());
    Eigen::MatrixXd H(s, 2);
    for (Eigen::Index j = 0; j < s; ++j) {
      H(j, 0) = 1.0 / static_cast<double>(m_[j0 + j]);
      H(j, 1) = static_cast<double>(m_[j0 + j]) / 3.0;
    }
    for (Eigen::Index r = 0; r < rows.rows(); ++r) {
      Eigen::VectorXd av(s);
      for (Eigen::Index j = 0; j < s; ++j) av(j) = set->ac[j0 + j](r, r);
      double rd = std::max(start.R_d(r), 1e-6 * set->ac[0](r, r));
      double qd = std::max(start.Q_d(r), 1e-12 * rd);
      Eigen::Matrix2d cov;
      Eigen::Vector2d beta;
      for (int it = 0; it < 4; ++it) {
        const Eigen::MatrixXd C = AllanEstimateCovariance(table_, Eigen::MatrixXd::Constant(1, 1, rd),
                                                          Eigen::MatrixXd::Constant(1, 1, qd), entries);
        Eigen::LLT<Eigen::MatrixXd> llt(C);
        const Eigen::MatrixXd CiH = llt.solve(H);
        const Eigen::Matrix2d info = H.transpose() * CiH;
        Eigen::LLT<Eigen::Matrix2d> il(info);
        beta = il.solve(CiH.transpose() * av);
        cov = il.solve(Eigen::Matrix2d::Identity());
        rd = std::max(beta(0), 1e-6 * set->ac[0](r, r));
        qd = std::max(beta(1), 1e-12 * rd);
      }
      OutputFit f;
      f.R = beta(0) * T_;
      f.Q = beta(1) / T_;
      f.R_se = std::sqrt(cov(0, 0)) * T_;
      f.Q_se = std::sqrt(cov(1, 1)) / T_;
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
