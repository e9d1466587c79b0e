// vgyro/calib/paper.h: the paper's calibration (Vaccaro & Zaki 2017, Algorithms 1 and 2; MATH.md §4-5).
//
// Algorithm 1 (one gyro, per-sample units, AV(m) = R_d/m + Q_d m/3):
//   m0 = argmin AV;  S1 = {m < m0/8};  R0 = GLS of AV ~ R_d/m on S1 with covariance c_R(S1, S1);
//   Q0 = 3 R0 / m0^2;  C = R0^2 c_R + Q0^2 c_Q (+ R0 Q0 c_X with exact_weights);
//   [R_d, Q_d] = (H' C^-1 H)^-1 H' C^-1 AV,  H_k = [1/m_k, m_k/3]   (all scales, full covariance).
// Algorithm 2 (array): Algorithm 1 on every gyro gives R_d,ii and Q_d,ii (R diagonal); for each pair
//   i < j, Q_d,ij = GLS of AC_ij(m) ~ Q_d,ij m/3 with covariance c_R/2 R_i R_j + c_Q/2 Q_ii Q_jj
//   (+ c_X/4 (R_i Q_jj + R_j Q_ii) with exact_weights), i.e. the pair formula of MATH.md §3 at Q_ij = 0.
// The kernels are the paper's closed forms (PaperOctaveKernel) for the non-overlapping estimator on
// octave scales, else the exact kernels of the set's estimator (EstimatorKernel). The result is not
// forced to be positive semidefinite: q_is_psd says whether it is.
// Solves use LLT (LDLT when C is only semidefinite), never an explicit inverse.
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::PaperFitResult fit, vgyro::FitPaper(set, {}));
//   Eigen::MatrixXd Q = fit.q_d / set.sample_period_s;   // rad^2/s^3
#ifndef VGYRO_CALIB_PAPER_H_
#define VGYRO_CALIB_PAPER_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan_types.h"
#include "vgyro/core/status.h"

namespace vgyro {

struct PaperOptions {
  // false: the paper's weights (c_R, c_Q only); true: the exact covariance (adds the c_X cross term).
  bool exact_weights = false;
  // false: the paper's closed-form kernels when the set is non-overlapping on octaves (exact kernels
  // otherwise); true: always the exact kernels of the set's estimator.
  bool exact_kernels = false;
  Status Validate() const { return OkStatus(); }
};

// Algorithm 1 on one Allan-variance curve.
struct Algorithm1Result {
  double r_d = 0.0;              // white-noise variance per sample, (rad/s)^2
  double q_d = 0.0;              // random-walk increment variance per sample, (rad/s)^2 (may be <= 0: see q_identified)
  double r_d_stderr = 0.0;       // GLS standard errors ((H'C^-1 H)^-1 under the weights used)
  double q_d_stderr = 0.0;
  double r0_d = 0.0, q0_d = 0.0; // preliminary values (steps 4-5)
  std::int64_t m0 = 0;           // scale of the smallest AV
  bool short_rule_applied = true;  // false: S1 = {m < m0/8} was empty, the smallest scale was used
  // false when the AV never turns upward (minimum at the longest scale) or Q_d is not > 0:
  // the record is too short to show rate random walk.
  bool q_identified = true;
  // Largest Q_d consistent at 2 sigma with the points at and beyond m0: min_k 3 (AV_k + 2 sd_k) / m_k,
  // sd_k the white-noise standard deviation of AV_k. Always finite and >= 0.
  double q_d_upper_bound = 0.0;
};

struct PaperFitResult {
  std::vector<Algorithm1Result> gyros;  // Algorithm 1 per gyro
  Eigen::MatrixXd r_d;                  // g x g diagonal, (rad/s)^2 per sample
  Eigen::MatrixXd q_d;                  // g x g symmetric, maybe indefinite
  Eigen::MatrixXd q_d_stderr;           // GLS standard errors of each entry (weights as used)
  bool q_is_psd = true;
  double q_min_eigenvalue = 0.0;
  std::vector<std::string> notes;       // findings for the user (S1 empty, Q not identified, not PSD, ...)
};

// Algorithm 1 on scales m (increasing) with estimates av, for a set with the given estimator and N.
StatusOr<Algorithm1Result> PaperAlgorithm1(const std::vector<std::int64_t>& m, const Eigen::VectorXd& av,
                                           AllanEstimator estimator, std::int64_t num_samples,
                                           const PaperOptions& options = {});

// Algorithms 1 and 2 on a whole set. kOutOfRange with fewer than 2 scales; kInvalidArgument for an
// inconsistent set.
StatusOr<PaperFitResult> FitPaper(const AllanCovarianceSet& set, const PaperOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_CALIB_PAPER_H_
