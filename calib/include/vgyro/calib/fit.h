// vgyro/calib/fit.h: the joint fit of an array noise model to all Allan-covariance curves
// (docs/calibration.md; MATH.md §2-3, §9).
//
// Model, per-sample units, every pair i <= j and scale m of the set:
//   E[AC_ij(m)] = R_d,ij / m + Q_d,ij m / 3 + delta_ij (3 q_i^2 / (m T)^2 + 2 ln2/pi B_i^2)
// (the last two only with extra_terms: quantization q_i [rad], bias instability B_i [rad/s]).
// Q_d = s_Q L L' (L lower triangular: PSD by construction); R_d diagonal with R_d,ii = s_R exp(rho_i),
// or full R_d = s_R L_R L_R' (full_r). s_R, s_Q normalize the parameters to the initial estimate.
// Residuals are whitened with the exact covariance of all g(g+1)/2 x K estimates under the current
// model (Isserlis/Wishart structure of MATH.md §3, across pairs and scales, cross term included).
// The whitening is exact and cheap for any g: in the basis G with G R_d G' = I, G Q_d G' = diag(lambda)
// the covariance of the transformed estimates G AC(m) G' is block diagonal, one K x K block per pair.
// Iteratively reweighted: the covariance is recomputed at the new estimate until the model changes by
// less than reweight_tolerance (relative) or max_reweightings is reached. Initialized from the paper's
// Algorithms 1-2 projected onto the PSD cone (eigenvalues clipped to a floor).
// Standard errors: ceres::Covariance on the parameters, propagated by the delta method to R_ij, Q_ij
// and to the OLC drift 1/(1'Q^-1 1) (gradient c c', c the OLC weights).
// Reported Q (JointFitResult::q_d): the GLS estimate with its unresolved eigen-directions at their
// posterior mean on the PSD cone, then its correlations shrunk toward 0 by the Ledoit-Wolf /
// Schaefer-Strimmer intensity (docs/calibration.md §2); the plain cone fit is q_d_fit.
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::JointFitResult fit, vgyro::FitJoint(set, {}));
//   std::cout << fit.summary.BriefReport() << "\n";
//   Eigen::MatrixXd Q = fit.q_d / set.sample_period_s;   // rad^2/s^3
#ifndef VGYRO_CALIB_FIT_H_
#define VGYRO_CALIB_FIT_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/allan_types.h"
#include "vgyro/calib/paper.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/min_drift_weights.h"

namespace vgyro {

// The extra per-gyro noise terms the joint fit can add to R and Q (JointFitOptions::extra_terms).
// Per-sample parameters phi (the diagonal of the Allan covariance they add at cluster size m):
//   quantization      phi = 3 q^2 / T^2   AV = phi / m^2
//   bias_instability  phi = 2ln2/pi B^2   AV = phi (the flicker floor)
//   gauss_markov      phi = sigma^2       AV = phi (2x - 3 + 4e^-x - e^-2x) / x^2, x = m T / Tc, one Tc for the
//                                         array, profiled over a log grid
//   rate_ramp         phi = K^2 T^2 / 2   AV = phi m^2
enum class ExtraTermFamily { kQuantization = 0, kBiasInstability = 1, kGaussMarkov = 2, kRateRamp = 3 };
inline constexpr int kNumExtraTermFamilies = 4;
// "quantization", "bias_instability", "gauss_markov", "rate_ramp".
const char* ExtraTermFamilyName(ExtraTermFamily f);
// Parses one of those names (also "bi", "gm", "ramp", "q").
StatusOr<ExtraTermFamily> ParseExtraTermFamily(const std::string& name);

// Structure of Q: unstructured (vech), a factor model F F' + diag(D) of a given or selected rank, or
// the better of the two (the joint fit: by BIC; whittle: by AIC, vgyro/calib/whittle.h).
enum class QStructure { kFull, kFactor, kAuto };
StatusOr<QStructure> ParseQStructure(const std::string& text);  // "full" | "factor" | "auto"
const char* QStructureName(QStructure s);

struct JointFitOptions {
  bool full_r = false;             // full (Cholesky) white-noise matrix instead of a diagonal one
  // Also fit extra per-gyro noise terms, chosen from extra_term_candidates by backward elimination:
  // starting from all candidates, the family whose removal raises chi^2 least is removed while that
  // likelihood-ratio statistic is below the chi-square upper term_selection_alpha quantile with g
  // degrees of freedom (g + 1 for gauss_markov, whose Tc is profiled). The chi-square reference is
  // conservative on the boundary phi >= 0 (the exact null is a chi-bar-square mixture).
  bool extra_terms = false;
  std::vector<ExtraTermFamily> extra_term_candidates = {ExtraTermFamily::kQuantization,
                                                        ExtraTermFamily::kBiasInstability,
                                                        ExtraTermFamily::kGaussMarkov, ExtraTermFamily::kRateRamp};
  std::vector<ExtraTermFamily> required_terms;  // terms the user asks for: not selected -> CalibrateArray exit 4
  double term_selection_alpha = 0.01;
  // Q = F F' + diag(D) (docs/calibration.md §2b): F g x r lower trapezoidal (F_ik = 0 for k > i; fixes
  // the rotation), D = s_Q exp(delta) > 0, so Q is positive definite by construction. kFactor: the rank
  // 0..max_factor_rank (and the Ledermann bound (g - r)^2 >= g + r) with the least BIC; kAuto: the full
  // Q is a candidate too; factor_rank >= 0 (kFactor) fixes it. BIC = chi^2 + p ln(n_eff) on the whitened
  // chi^2 of every candidate under the same weights (those of the full fit), n_eff = the number of
  // whitened residuals g(g+1)/2 x K; the likelihood ratio against the full Q is reported beside it.
  // The chosen factor model is then reweighted under its own weights.
  // Rank criterion: kBic as above; kSequentialLrt: from the lowest rank up, rank r + 1 is taken while
  // the likelihood ratio chi^2_r - chi^2_{r+1} exceeds the chi-square (g - r dof) upper
  // q_rank_alpha quantile; with kAuto the full Q replaces the result when its LR against the full Q is
  // significant at q_rank_alpha.
  enum class QRankCriterion { kBic, kSequentialLrt };
  QRankCriterion q_rank_criterion = QRankCriterion::kBic;
  double q_rank_alpha = 0.01;
  QStructure q_structure = QStructure::kFull;
  int factor_rank = -1;
  int max_factor_rank = 6;
  bool factor_reweight = false;  // also reweight the chosen factor model under its own weights (default: the full fit's)
  int max_reweightings = 20;       // outer iterations (covariance recomputed at each)
  double reweight_tolerance = 1e-4;  // relative change of the model Allan covariances that stops them
  int max_solver_iterations = 100;   // Ceres iterations of the final solve (under the final weights)
  int reweighting_solver_iterations = 10;  // Ceres iterations per intermediate reweighting
  // Anderson acceleration of the reweighting (memory: the last reweighting_acceleration_memory steps;
  // 0 = off, the plain damped iteration). The reweighting is a fixed-point iteration that converges
  // only linearly where Q is poorly resolved; the acceleration extrapolates from the last steps and is
  // used whenever the proposal keeps R and Q admissible (docs/calibration.md, "Reweighting").
  int reweighting_acceleration_memory = 3;
  // A Ceres solve also stops once a step lowers chi^2 by less than this: on the boundary of the PSD
  // cone (a rank-deficient Cholesky factor) the solver converges only sublinearly, and chi^2 changes
  // far below 1 do not matter statistically.
  double chi2_tolerance = 1e-3;
  // Report Q as the posterior mean under a flat prior on the PSD cone, eigen-direction by
  // eigen-direction (see JointFitResult::q_d), rather than the least-squares point on the cone.
  bool lift_unresolved = true;
  bool lifted_weights = true;
  double lifted_weights_damping = 0.5;
  // Shrink the reported Q's cross-correlations toward 0 (target diag Q) by the Ledoit-Wolf /
  // Schaefer-Strimmer intensity computed from the GLS covariance (see JointFitResult::q_d).
  bool shrink_correlations = true;
  // Initial Q: eigenvalues of the paper's Q clipped below at this fraction of its mean diagonal.
  double psd_floor_fraction = 1e-3;
  bool compute_standard_errors = true;
  // A term is "supported" when its estimate exceeds this many standard errors.
  double support_sigmas = 2.0;
  PaperOptions paper;               // the initialization
  Status Validate() const;
};

enum class FitTermination { kConverged, kMaxReweightings, kSolverFailure };
const char* FitTerminationName(FitTermination t);

struct FitSummary {
  std::string method;              // "paper" | "joint"
  FitTermination termination = FitTermination::kConverged;
  std::string message;
  int reweightings = 0;            // outer iterations
  int solver_iterations = 0;       // Ceres iterations over all reweightings
  double initial_cost = 0.0;       // Ceres cost 1/2 chi^2 at the start of the last reweighting
  double final_cost = 0.0;         // 1/2 chi^2 at the end
  double chi2 = 0.0;               // whitened residual sum of squares at the solution
  int num_residuals = 0;           // g(g+1)/2 x K
  int num_parameters = 0;
  double chi2_per_dof = 0.0;
  double last_relative_change = 0.0;
  double fit_time_s = 0.0;
  bool q_is_psd = true;            // false only in paper mode
  std::string BriefReport() const;
  bool IsSolutionUsable() const;
};

// Which extra terms the data supports per gyro (extra_terms only): estimate / standard error of phi,
// and whether it exceeds support_sigmas. Families not selected have z = 0, supported = false.
struct ExtraTermSupport {
  double quantization_z = 0.0;
  double bias_instability_z = 0.0;
  double gauss_markov_z = 0.0;
  double rate_ramp_z = 0.0;
  bool quantization_supported = false;
  bool bias_instability_supported = false;
  bool gauss_markov_supported = false;
  bool rate_ramp_supported = false;
};

// The selection evidence of one extra-term family (array-wide).
struct ExtraTermSelection {
  ExtraTermFamily family = ExtraTermFamily::kQuantization;
  bool candidate = false;          // it was considered (false: too few scales, or not asked for)
  bool selected = false;
  double chi2_improvement = 0.0;   // chi^2 without the family minus chi^2 with it (its last test)
  int dof = 0;                     // g, or g + 1 for gauss_markov
  double p_value = 1.0;            // chi-square survival of chi2_improvement at dof
  std::string note;                // why it is not a candidate, when it is not
};

// One candidate of the Q-structure selection (q_structure factor or auto), all under the same weights.
struct JointQCandidate {
  std::string structure;     // "full" | "factor"
  int rank = 0;              // factor rank (full: g)
  bool ok = false;           // the solve succeeded
  double chi2 = 0.0;         // whitened residual sum of squares
  int num_parameters = 0;    // parameters of Q (factor: g r - r(r-1)/2 + g; full: g(g+1)/2)
  double bic = 0.0;          // chi2 + num_parameters ln(n_eff): the criterion
  double lrt_statistic = 0.0;  // chi2 - chi2(full) (factor only), chi-square with lrt_dof under H0
  int lrt_dof = 0;
  double lrt_p_value = 1.0;
  // Factor rank r against rank r + 1 (the sequential test): chi2_r - chi2_{r+1}, its p-value at g - r dof.
  double step_lrt_statistic = 0.0;
  double step_lrt_p_value = 1.0;
};

struct JointFitResult {
  // g x g, (rad/s)^2 per sample. q_d is positive definite: with lift_unresolved, in the basis X with
  // X' R X = I, X' Q_gls X = diag(l) (Q_gls the unconstrained GLS estimate under the final weights),
  // each eigenvalue l_k is replaced by E[l | l >= 0] for l ~ N(l_k, se_k^2): resolved directions
  // (l_k >> se_k) keep l_k, unresolved ones get about 0.8 se_k rather than 0. A Q that is singular in
  // an unresolved direction would put the OLC weights on a combination whose drift the data does not
  // show (on a 28-gyro array that cost two orders of magnitude of efficiency).
  // With shrink_correlations, q_d is then (1 - a) q_d + a diag(q_d), a = q_correlation_shrinkage =
  // sum Var(r_ij) / sum r_ij^2 over i < j (r the correlations of Q, Var from the GLS covariance),
  // clipped to [0, 1]: the estimated variance share of the off-diagonal entries. It lowers the OLC
  // weights' error where the record does not resolve the correlations (docs/calibration.md §2).
  Eigen::MatrixXd r_d, q_d;
  Eigen::MatrixXd q_d_fit;                       // the Ceres least-squares fit on the PSD cone (PSD)
  int q_unresolved_directions = 0;               // eigen-directions with l_k < 2 se_k
  double q_correlation_shrinkage = 0.0;          // the intensity a applied to q_d (0: none)
  Eigen::MatrixXd r_d_stderr, q_d_stderr;        // standard error of each entry (0 when not computed)
  std::vector<ExtraNoiseTerms> terms;            // size g with extra_terms, else empty (SI units)
  std::vector<ExtraNoiseTerms> terms_stderr;     // their standard errors (same fields)
  std::vector<ExtraTermSupport> term_support;
  double extra_terms_chi2_improvement = 0.0;     // chi^2 without the selected terms minus chi^2 with them
  int extra_terms_dof = 0;                       // number of selected extra parameters
  std::vector<ExtraTermSelection> term_selection;  // one per family (extra_terms only)
  // Per gyro, for families not selected: phi_gls + 2 SE of the last fit that contained the family,
  // in the terms' SI units (gauss_markov_tau_s = the profiled Tc). Empty without extra_terms.
  std::vector<ExtraNoiseTerms> terms_upper_bound;
  // The profiled Gauss-Markov correlation time and its 95 % profile interval (chi^2 within 3.84 of
  // the minimum over the grid), s; 0 when gauss_markov was not a candidate.
  double gauss_markov_tau_s = 0.0, gauss_markov_tau_low_s = 0.0, gauss_markov_tau_high_s = 0.0;
  double olc_drift_d = 0.0;                      // 1/(1'Q_d^-1 1), (rad/s)^2 per sample
  double olc_drift_d_stderr = 0.0;
  Eigen::MatrixXd q_d_cov;                       // covariance of vech(Q_d) (GLS, empty without SEs)
  double predicted_efficiency = 0.0;             // E[eff] of the OLC weights from q_d_cov (0: unknown)
  // The drift the OLC weights will have under the true Q (PredictOlcDrift from q_d_cov; 0: unknown) and its
  // SE. olc_drift_d is the in-sample minimum, biased low; olc_drift_d_stderr its first-order SE.
  double olc_drift_predicted_d = 0.0, olc_drift_predicted_d_stderr = 0.0;
  bool standard_errors_available = false;
  std::vector<bool> q_identified;                // per gyro: Q_ii > 2 standard errors and the AV turns up
  std::vector<double> q_d_upper_bound;           // per gyro: Q_ii + 2 SE (or the paper bound)
  // The Q structure: "full", or "factor" with q_d = F F' + diag(D) exactly (no lift, no shrinkage:
  // the structure is the regularization, and D > 0 keeps Q positive definite).
  std::string q_structure = "full";
  int factor_rank = 0;
  Eigen::MatrixXd factor_loadings_d;             // g x r, F in rad/s (per-sample units, Q_d = F F' + diag(D))
  Eigen::VectorXd specific_d;                    // D, (rad/s)^2 per sample
  std::vector<JointQCandidate> q_candidates;     // the selection evidence (empty for QStructure::kFull)
  double q_selection_n_eff = 0.0;                // n_eff of the BIC
  FitSummary summary;
  PaperFitResult initial;                        // the paper-mode fit used to start
  std::vector<std::string> notes;
};

// Joint fit. init: the paper fit to start from (computed from the set when null).
StatusOr<JointFitResult> FitJoint(const AllanCovarianceSet& set, const JointFitOptions& options = {},
                                  const PaperFitResult* init = nullptr);

// RRW efficiency of weights c_hat under the true Q: [1/(1'Q^-1 1)] / (c_hat' Q c_hat), in (0, 1].
// c_hat = Eq. 43 weights of q_hat, also when q_hat is indefinite (IndefiniteMatrix::kAllow: what the
// paper's method would use); q_true must be positive definite. kFailedPrecondition when either gives no weights.
StatusOr<double> DriftEfficiency(const Eigen::MatrixXd& q_hat, const Eigen::MatrixXd& q_true);
// OLC weights Q^-1 1 / (1'Q^-1 1): MinimumDriftWeights (vgyro/models/min_drift_weights.h) and its one
// singularity rule: kFailedPrecondition when Q is singular, indefinite (a negative LDLT pivot) or
// 1'Q^-1 1 <= 0. IndefiniteMatrix::kAllow: also for an indefinite Q (the paper's Algorithm 2 can give one;
// the formula is then a stationary point, not a minimum, of c'Qc), failing only when 1'Q^-1 1 is 0 or not finite.
StatusOr<Eigen::VectorXd> OlcWeights(const Eigen::MatrixXd& q, IndefiniteMatrix indefinite = IndefiniteMatrix::kRefuse);
// Deprecated: the positional bool of the old signature (true = IndefiniteMatrix::kAllow).
inline StatusOr<Eigen::VectorXd> OlcWeights(const Eigen::MatrixXd& q, bool allow_indefinite) {
  return OlcWeights(q, allow_indefinite ? IndefiniteMatrix::kAllow : IndefiniteMatrix::kRefuse);
}

// Index of entry (i, j) of a symmetric g x g matrix in vech order (column-wise lower triangle).
int VechIndex(int i, int j, int g);

// Expected RRW efficiency of the OLC weights of an estimate Q_hat with covariance vech_cov of
// vech(Q_hat), s = 1'Q^-1 1, M = Q^-1 - Q^-1 1 1'Q^-1 / s, c = Q^-1 1 / s, evaluated at q
// (docs/calibration.md §8). Derivation: c_hat - c = -M dQ c to first order, and c_hat' Q c_hat = 1/s +
// (dQ c)' M (dQ c) exactly (1'(c_hat - c) = 0, M Q M = M), so eff = 1 / (1 + x), x = s (dQ c)' M (dQ c).
// Returned: E[1 / (1 + x)] for Gaussian dQ c (x a weighted sum of chi^2_1 variables, the weights the
// eigenvalues of s C^1/2 M C^1/2, C = Cov(dQ c)), by its Laplace transform. Its first-order form
// 1 - E[x] = 1 - s tr(M C) is a lower bound (1/(1+x) >= 1 - x) that falls short by ~E[x]^2 (0.03 at a loss
// of 0.2, measured on the 28-gyro factor array).
// It is in (0, 1]; below kPredictedEfficiencyReliable it is rough (PredictedEfficiencyNote).
StatusOr<double> PredictedDriftEfficiency(const Eigen::MatrixXd& q, const Eigen::MatrixXd& vech_cov);
// Below this predicted efficiency the expansion in dQ (the weights' linearization c_hat - c = -M dQ c) errs by
// several hundredths (docs/calibration.md §10).
inline constexpr double kPredictedEfficiencyReliable = 0.9;
// The calibration note for a predicted efficiency below kPredictedEfficiencyReliable; for a negative one (a
// model file written by the first-order form) that there is none (empty otherwise, or when 0 = unknown or not
// finite): why the figure is rough, and the record duration that reaches 0.95.
std::string PredictedEfficiencyNote(double predicted_efficiency, double record_duration_s);
// The drift c_hat' Q c_hat that the OLC weights c_hat of an estimate Q_hat will have under the true Q, and its
// standard error, to second order in dQ = Q_hat - Q (docs/calibration.md §10, "The OLC drift the weights
// will have"), from the covariance vech_cov of vech(Q_hat), everything evaluated at q = Q_hat. With x = dQ c
// (covariance C = Cov(dQ c)), c_hat' Q_hat c_hat = 1/s + c'x - x'Mx and c_hat' Q c_hat = 1/s + x'Mx: the
// in-sample minimum is biased low by tr(MC), the realized drift high by tr(MC). Units those of q.
struct OlcDriftPrediction {
  double in_sample = 0.0;         // c_hat' Q_hat c_hat = 1/(1'Q_hat^-1 1): optimistic
  double in_sample_stderr = 0.0;  // sqrt(c'Cc): first order only, ignores the bias (the SE reported before)
  double excess = 0.0;            // tr(MC) = E[c_hat' Q c_hat] - 1/(1'Q^-1 1) (= in_sample E[x]; 1 - E[eff] to first order)
  double predicted = 0.0;         // in_sample + 2 tr(MC): the drift the weights will have
  double predicted_stderr = 0.0;  // sd of predicted - c_hat' Q c_hat: sqrt(c'Cc + 8 tr((MC)^2)) (x Gaussian)
};
StatusOr<OlcDriftPrediction> PredictOlcDrift(const Eigen::MatrixXd& q, const Eigen::MatrixXd& vech_cov);
// E[x] (eff = 1 / (1 + x), above) falls as 1/duration: the record duration that reaches target_efficiency,
// from a record of duration_s whose predicted efficiency is predicted_efficiency, with E[eff] ~ 1 / (1 + E[x])
// at both durations: T_needed = duration_s (1/predicted - 1) / (1/target - 1). 0 for a target outside (0, 1).
double RecordDurationForEfficiency(double duration_s, double predicted_efficiency, double target_efficiency);

}  // namespace vgyro

#endif  // VGYRO_CALIB_FIT_H_
