// vgyro/calib/adequacy.h: does a fitted array noise model explain the record's Allan covariances?
// (docs/calibration.md §7; issue 12 item 1.)
//
// The test. Residuals e = AC_ij(m) - E[AC_ij(m)] over every pair i <= j and scale m of the set,
// E[.] the fitted model's mean (R_d/m + Q_d m/3, plus the fitted extra terms). Their covariance W is
// the exact estimator covariance (Isserlis/Wishart, MATH.md §3, kernels c_R, c_Q, c_X of the set's
// estimator) evaluated AT THE FITTED MODEL (R_d, Q_d; Q_d clipped to the PSD cone for the covariance).
// That is the covariance the estimates would have if the model were true, which is the hypothesis
// being tested; it is also the covariance the joint fit's last reweighting whitens with, so for the
// joint fit chi2 is (up to one reweighting step) the fit's own whitened residual sum of squares.
//   chi2 = e' W^+ e   computed exactly and cheaply in the basis G (G R_d G' = I, G Q_d G' = Lambda),
// where W is block diagonal: one K x K block per pair (docs/calibration.md §2).
// A segment-pooled set (set.segment_lengths non-empty) uses the kernels of the pooled estimate
// (vgyro/allan/segmented_allan.h), so the test holds for records pooled over static segments as well.
// Degrees of freedom: dof = (number of independent Allan entries) - (number of fitted parameters),
// where the independent entries are the numerical rank of W (sum of the blocks' ranks, eigenvalues above
// 1e-10 of the block's largest: equal to P K for both estimators on the usual grids). Under the model, a
// GLS fit leaves chi2 ~ chi-square(dof) asymptotically (Gaussian estimates, linear mean in the parameters).
// The paper's fit does not minimize this chi2 (it uses its own weights), so its chi2 is stochastically
// larger and the test errs toward "misfit" there.
// Verdict: "misfit" when p = P(chi2_dof > chi2) < significance (default 0.01; the false-alarm rate
// measured on simulated records is in docs/calibration.md §7: the estimates at the longest scales are
// skewed, so the nominal level is kept below the 5 % target).
// Standardized residuals: z_ij(m) = e_ij(m) / sqrt(W_(ij,m),(ij,m)), marginal (not decorrelated),
// so that each one reads as "this many standard deviations off" at its pair and scale.
// Worst gyros: mean z^2 over the scales of each gyro's Allan variance (diagonal entries); worst scales:
// mean z^2 over all pairs at that scale; both ranked, the top few named.
// Extra terms (quantization, bias instability, Gauss-Markov, rate ramp): the kernels know R and Q only,
// so each pair's block is scaled by sqrt(rho_i rho_j), rho = the terms' level (an approximation with the
// white/random-walk shape). Its overall scale is then calibrated by simulation (parametric bootstrap):
// B records are simulated from the fitted model with its terms (same N, scales and estimator), the
// statistic e' W^+ e is computed on each at the fitted model, and c = mean / rank(W) (its nominal mean
// when no parameter is fitted). The test uses chi2 = e' W^+ e / c, the z's are divided by sqrt(c) and
// the RRW bounds' sd multiplied by it (docs/calibration.md §7). Not done for segment-pooled sets.
// Standard-error inflation (quasi-likelihood / Birge-ratio rule): when misfit, every standard error of
// the fit is multiplied by sqrt(c chi2/dof) (> 1); when adequate, by sqrt(c) when c > 1 (the fit's
// weights share W's approximation), else 1.
// RRW bound from the longest scales: Q_d,ii m/3 cannot exceed AV_ii(m) + 2 sd(AV_ii(m)) at any scale m
// at or beyond the gyro's Allan minimum (sd from W); q_d_longest_tau_bound is the smallest such
// 3 (AV + 2 sd)/m, and rrw_exceeds_bound says the fitted Q_d,ii is above it.
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::AdequacyResult a,
//                          vgyro::AssessAdequacy(set, fit.r_d, fit.q_d_fit, fit.terms, fit.summary.num_parameters));
//   if (!a.adequate) std::cerr << a.Summary(set.gyro_names) << "\n";
#ifndef VGYRO_CALIB_ADEQUACY_H_
#define VGYRO_CALIB_ADEQUACY_H_

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan_types.h"
#include "vgyro/core/chi_square.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/theory.h"  // ExtraTermsAllanVariance

namespace vgyro {

struct AdequacyOptions {
  double significance = 0.01;  // misfit when p < significance
  int worst_count = 3;         // how many gyros and scales are named
  // Replicates of the simulation that calibrates W's scale when extra terms are fitted: -1 automatic
  // (ceil(2000 / rank W), clamped to [6, 40]), 0 off, else that many.
  int term_replicates = -1;
  std::uint64_t replicate_seed = 20261222;  // replicate b uses seed replicate_seed + b
  // The replicates are skipped (and `covariance` says so) when one simulated record (g x N doubles)
  // would exceed this many bytes.
  std::int64_t max_replicate_bytes = std::int64_t{4} << 30;
  Status Validate() const;
};

struct AdequacyResult {
  double chi2 = 0.0;            // the statistic tested: e' W^+ e / covariance_scale
  double chi2_uncalibrated = 0.0;  // e' W^+ e
  double covariance_scale = 1.0;   // c (1 when not calibrated)
  double covariance_scale_stderr = 0.0;
  int covariance_replicates = 0;   // B (0: not calibrated)
  int num_entries = 0;          // independent Allan entries (rank of W)
  int num_parameters = 0;
  int dof = 0;                  // num_entries - num_parameters (>= 1)
  double p_value = 1.0;         // upper tail of chi-square(dof) at chi2
  double significance = 0.01;
  bool adequate = true;
  double se_inflation = 1.0;    // sqrt(c chi2/dof) when misfit, else max(1, sqrt(c))
  std::vector<double> tau_s;                 // K scales
  std::vector<std::pair<int, int>> pairs;    // P pairs (i <= j), row order
  Eigen::MatrixXd z;                         // P x K standardized residuals
  Eigen::VectorXd gyro_mean_z2;              // g: mean z^2 of each gyro's Allan variance over the scales
  Eigen::VectorXd scale_mean_z2;             // K: mean z^2 over all pairs at each scale
  std::vector<int> worst_gyros;              // indices, worst first (at most worst_count)
  std::vector<int> worst_scales;             // scale indices, worst first
  // Per gyro, the RRW bound from the scales at and beyond the Allan minimum (per-sample units) and
  // whether the fitted Q_d,ii exceeds it.
  std::vector<double> q_d_longest_tau_bound;
  std::vector<bool> rrw_exceeds_bound;
  // The same bound with z from a Bonferroni correction over those scales (one-sided 2.5 % / count)
  // instead of 2: the minimum over scales of per-scale 2-sigma bounds is below the truth more often
  // than 2.5 %. Calibration tests the reported (lifted) Q against it (calibrate.cc).
  std::vector<double> q_d_simultaneous_bound;
  std::string covariance;                    // what W is (for the model file)

  const char* verdict() const { return adequate ? "adequate" : "misfit"; }
  // One line: verdict, chi2, dof, p, the worst gyros and scales.
  std::string Summary(const std::vector<std::string>& gyro_names) const;
};

// mean_q_d: the fitted Q_d whose mean is tested (the joint fit's cone point q_d_fit, or the paper's Q).
// terms: the fitted extra terms (SI, as JointFitResult::terms; empty for none), added to the mean of the
// Allan variances. num_parameters: the fitted parameters (subtracted from the dof).
// kInvalidArgument for an inconsistent set or model sizes; kFailedPrecondition when R_d is not positive
// definite (no whitening basis); never a crash.
StatusOr<AdequacyResult> AssessAdequacy(const AllanCovarianceSet& set, const Eigen::MatrixXd& r_d,
                                        const Eigen::MatrixXd& mean_q_d, const std::vector<ExtraNoiseTerms>& terms,
                                        int num_parameters, const AdequacyOptions& options = {});

// The same test for a model fitted to other statistics than these Allan covariances (the whittle fit: its
// spectrum), on each gyro's Allan variances alone (`set` may be diagonal_only): gyro i's variances against
// their exact estimator covariance at R_ii, Q_ii, with params_per_gyro subtracted from its dof. The gyros'
// estimates are correlated (through R's and Q's off-diagonals), so their chi2 do not add up to a chi-square;
// the verdict is a Bonferroni combination: misfit when some gyro's p < significance / g. The result's
// p_value = min(1, g min_i p_i), chi2 and dof are the sums over gyros (informative), pairs = (i, i) with z
// the per-gyro standardized residuals, se_inflation = sqrt(chi2/dof) of the sums when misfit (else 1), and
// the RRW bounds are the per-gyro ones. Errors as AssessAdequacy (naming the gyro).
StatusOr<AdequacyResult> AssessAdequacyPerGyro(const AllanCovarianceSet& set, const Eigen::MatrixXd& r_d,
                                               const Eigen::MatrixXd& q_d, int params_per_gyro,
                                               const AdequacyOptions& options = {});

}  // namespace vgyro

#endif  // VGYRO_CALIB_ADEQUACY_H_
