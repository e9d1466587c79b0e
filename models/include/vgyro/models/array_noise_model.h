// vgyro/models/array_noise_model.h: the noise model of an array of g gyros on one axis.
//
//   y_k = w_k 1 + b_k + v_k,   b_{k+1} = b_k + u_k,   v_k ~ N(0, R/T),   u_k ~ N(0, Q T)
// R: g x g two-sided PSD of the white rate noise (angle random walk), rad^2/s.
// Q: g x g PSD of the bias-rate noise (rate random walk, "drift"), rad^2/s^3.
// Both are symmetric positive semidefinite (MATH.md §1). Per-sample forms: R_d = R/T, Q_d = Q T.
//
// Example:
//   auto model = vgyro::ArrayNoiseModel::Create(1.0, R, Q, {"g0", "g1"});
//   if (!model.ok()) ...;   // kInvalidArgument (size, non-finite, asymmetric) or kFailedPrecondition (not PSD)
//   Eigen::MatrixXd q_d = model->Q_per_sample();
#ifndef VGYRO_MODELS_ARRAY_NOISE_MODEL_H_
#define VGYRO_MODELS_ARRAY_NOISE_MODEL_H_

#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/status.h"

namespace vgyro {

// Extra per-gyro noise terms beyond R and Q (MATH.md §9), all optional (0 = absent).
struct ExtraNoiseTerms {
  double quantization_rad = 0.0;          // angle quantization noise coefficient q: AV = 3 q^2 / tau^2, rad
  double bias_instability_rad_s = 0.0;    // flicker floor B (ADEV floor ~ 0.664 B), rad/s
  double gauss_markov_sigma_rad_s = 0.0;  // first-order Gauss-Markov bias: stationary sigma, rad/s
  double gauss_markov_tau_s = 0.0;        // and its correlation time, s
  double rate_ramp_rad_s2 = 0.0;          // rate ramp K (a slope of the rate): AV = K^2 tau^2 / 2, rad/s^2
  bool any() const {
    return quantization_rad > 0 || bias_instability_rad_s > 0 || gauss_markov_sigma_rad_s > 0 ||
           rate_ramp_rad_s2 > 0;
  }
};

// The goodness-of-fit test of a fitted model (calib/adequacy.h; the model file's "fit.adequacy" block).
struct ModelAdequacyInfo {
  bool computed = false;
  std::string verdict;               // "adequate" | "misfit"
  std::string test;                  // what the statistic is
  std::string covariance;            // which covariance whitens the residuals
  double chi2 = 0.0;
  int dof = 0;
  int num_entries = 0;               // independent Allan entries used
  int num_parameters = 0;
  double p_value = 1.0;
  double significance = 0.01;
  double se_inflation = 1.0;         // factor applied to every standard error (1 when adequate)
  // With extra terms, W's scale calibrated by simulation (calib/adequacy.h): chi2 = chi2_uncalibrated / c.
  double chi2_uncalibrated = 0.0;
  double covariance_scale = 1.0;     // c (1 when not calibrated)
  double covariance_scale_stderr = 0.0;
  int covariance_replicates = 0;     // simulated records (0: not calibrated)
  std::vector<std::string> worst_gyros;
  std::vector<double> worst_tau_s;
  // Standardized residuals z[p][k] of pair pairs[p] = {i, j} at residual_tau_s[k].
  std::vector<double> residual_tau_s;
  std::vector<std::vector<int>> residual_pairs;
  std::vector<std::vector<double>> residual_z;
  // Scales left out of the fit (tau and the reason), e.g. a spectral line or short-tau coloured noise.
  std::vector<double> excluded_tau_s;
  std::vector<std::string> excluded_reasons;
  // Scales the screen found biased (lines, coloured noise) but the fit still used, because too few would have
  // remained: the white-noise figures then carry that bias (0: none). "biased_scales_kept" in the file.
  int biased_scales_kept = 0;
  bool misfit() const { return computed && verdict == "misfit"; }
};

// Whether each quantity of one gyro is identified by the record (the model file's "fit.identified").
struct GyroIdentification {
  std::string gyro;
  bool arw = true;
  bool rrw = true;
  double arw_upper_bound_deg_per_sqrt_h = 0.0;  // when arw is false (2 sigma)
  std::string arw_reason;                       // why not (empty when identified)
  // The ARW is estimated, but from scales the screen found biased by this gyro's lines or coloured noise
  // (kept because too few would remain): it carries that bias. "arw_biased", "arw_bias_reason" in the file.
  bool arw_biased = false;
  std::string arw_bias_reason;
  double rrw_upper_bound_deg_per_h_per_sqrt_h = 0.0;  // when rrw is false
  std::string rrw_reason;                          // why not (empty when identified)
  std::map<std::string, bool> terms;  // extra terms: "quantization", "bias_instability", "gauss_markov", "rate_ramp"
};

// The data's evidence for one extra-term family (the model file's "fit.term_selection").
struct TermSelectionInfo {
  std::string term;               // "quantization" | "bias_instability" | "gauss_markov" | "rate_ramp"
  bool candidate = false;         // considered (false: too few scales, not asked for, ...; see note)
  bool selected = false;
  double chi2_improvement = 0.0;  // likelihood ratio: chi^2 without the family minus with it
  int dof = 0;
  double p_value = 1.0;
  std::string note;
};

// Frequency bands a spectral (whittle) fit left out of its likelihood (calib/whittle_mask.h; the model file's
// "fit.frequency_mask"). computed = false: not a whittle fit, or a file written before the mask existed.
struct FrequencyMaskInfo {
  struct Band {
    std::string kind;                   // "line" | "colour"
    double low_hz = 0.0, high_hz = 0.0;
    int bins = 0;
    long long frequencies = 0;          // Fourier frequencies in the band
    std::string reason;
  };
  bool computed = false;
  bool enabled = false;                 // false: the fit used every bin (--no-frequency-mask)
  int bins_total = 0, bins_kept = 0;
  long long frequencies_total = 0, frequencies_kept = 0;
  double colour_cutoff_hz = 0.0;        // 0: no colour band
  std::vector<Band> bands;
};

// How a model was obtained (written into the model file's "fit" block). Filled by the calib layer.
struct ModelFitInfo {
  std::string method;                      // "paper" | "joint" | "" (not fitted)
  std::string estimator;                   // "overlapping" | "nonoverlapping"
  std::vector<double> scales_m;            // cluster sizes used
  int iterations = 0;
  std::string termination;
  double cost = 0.0;
  double chi2_per_dof = 0.0;
  // Standard errors by parameter name, e.g. "R_rad2_per_s[0][0]", "Q_rad2_per_s3[1][2]".
  std::map<std::string, double> stderr_by_param;
  // Free-form findings for the user (identifiability, PSD flags, ...).
  std::vector<std::string> notes;
  ModelAdequacyInfo adequacy;                 // the goodness-of-fit test (computed = false: not run)
  std::vector<GyroIdentification> identified;  // per gyro (empty: not recorded)
  std::vector<TermSelectionInfo> term_selection;  // extra-term selection (empty: extra terms not fitted)
  // Per gyro, the 2-sigma upper bound of each family that was not selected (SI, as ExtraNoiseTerms).
  std::vector<ExtraNoiseTerms> term_upper_bounds;
  // Why the goodness-of-fit test could not be computed (empty: it was, or it was never attempted).
  std::string adequacy_error;
  // What the data do not support, as flags: "misfit", "adequacy-not-assessed", "arw-not-identified",
  // "rrw-not-identified" (each once, in that order). fuse/compare refuse a model with any by default.
  std::vector<std::string> OverrideFlags() const {
    std::vector<std::string> out;
    if (adequacy.misfit()) out.push_back("misfit");
    if (!adequacy.computed && !adequacy_error.empty()) out.push_back("adequacy-not-assessed");
    for (const auto& g : identified) {
      if (!g.arw) {
        out.push_back("arw-not-identified");
        break;
      }
    }
    for (const auto& g : identified) {
      if (!g.rrw) {
        out.push_back("rrw-not-identified");
        break;
      }
    }
    return out;
  }
  bool NeedsOverride() const { return !OverrideFlags().empty(); }
  // Expected RRW efficiency of the OLC weights from the fit's covariance (0: unknown), for a record of
  // record_duration_s; the loss 1 - E[eff] scales as 1/duration (`vgyro plan`).
  double predicted_efficiency = 0.0;
  double record_duration_s = 0.0;
  // The drift the OLC weights of this Q will have under the true Q [rad^2/s^3] (0: unknown); its SE is
  // stderr_by_param["olc_drift_predicted_rad2_per_s3"]. 1/(1'Q^-1 1) of the model's Q is the in-sample
  // value, biased low (its SE: "olc_drift_Q_rad2_per_s3").
  double olc_drift_predicted_rad2_per_s3 = 0.0;
  // Structure of the fitted Q ("" unknown, "full", "factor"); factor: Q = F F' + diag(D) in SI units,
  // q_factors g x r [rad/s^1.5], q_specific g [rad^2/s^3]. The full Q is always the model's Q.
  std::string q_structure;
  Eigen::MatrixXd q_factors;
  Eigen::VectorXd q_specific;
  FrequencyMaskInfo frequency_mask;
  bool empty() const { return method.empty(); }
};

class ArrayNoiseModel {
 public:
  ArrayNoiseModel() = default;

  // Validates: T finite > 0; R, Q square g x g, finite, symmetric (relative 1e-9), PSD (smallest
  // eigenvalue >= -1e-12 * largest); names size g (empty: g0..g{g-1}). Small asymmetries are symmetrized.
  static StatusOr<ArrayNoiseModel> Create(double sample_period_s, const Eigen::MatrixXd& R_rad2_per_s,
                                          const Eigen::MatrixXd& Q_rad2_per_s3,
                                          std::vector<std::string> gyro_names = {});
  // The same checks except positive semidefiniteness (the paper's Algorithm 2 can return an
  // indefinite Q; it is kept as it is and flagged). is_psd() tells which.
  static StatusOr<ArrayNoiseModel> CreateUnchecked(double sample_period_s, const Eigen::MatrixXd& R_rad2_per_s,
                                                   const Eigen::MatrixXd& Q_rad2_per_s3,
                                                   std::vector<std::string> gyro_names = {});
  // From per-sample variances R_d = R/T and Q_d = Q T.
  static StatusOr<ArrayNoiseModel> FromPerSample(double sample_period_s, const Eigen::MatrixXd& R_d,
                                                 const Eigen::MatrixXd& Q_d, std::vector<std::string> gyro_names = {});

  int num_gyros() const { return static_cast<int>(R_.rows()); }
  double sample_period_s() const { return sample_period_s_; }
  const std::vector<std::string>& gyro_names() const { return names_; }
  const Eigen::MatrixXd& R_rad2_per_s() const { return R_; }
  const Eigen::MatrixXd& Q_rad2_per_s3() const { return Q_; }
  Eigen::MatrixXd R_per_sample() const { return R_ / sample_period_s_; }   // (rad/s)^2
  Eigen::MatrixXd Q_per_sample() const { return Q_ * sample_period_s_; }   // (rad/s)^2
  bool is_psd() const { return is_psd_; }

  const std::vector<ExtraNoiseTerms>& extra_terms() const { return terms_; }  // empty or size g
  void set_extra_terms(std::vector<ExtraNoiseTerms> terms) { terms_ = std::move(terms); }
  const ModelFitInfo& fit_info() const { return fit_; }
  void set_fit_info(ModelFitInfo fit) { fit_ = std::move(fit); }

  // Paper bounds: 1/(1' Q^-1 1) (the OLC drift, rad^2/s^3) and 1/(1' R^-1 1) (the ARW bound, rad^2/s).
  // kFailedPrecondition when the matrix is singular or 1'M^-1 1 <= 0.
  StatusOr<double> DriftBound() const;
  StatusOr<double> ArwBound() const;

  // The sub-model of the given gyro indices (in that order).
  StatusOr<ArrayNoiseModel> Subset(const std::vector<int>& indices) const;

 private:
  static StatusOr<ArrayNoiseModel> Make(double T, const Eigen::MatrixXd& R, const Eigen::MatrixXd& Q,
                                        std::vector<std::string> names, bool require_psd);
  double sample_period_s_ = 0.0;
  Eigen::MatrixXd R_, Q_;
  std::vector<std::string> names_;
  bool is_psd_ = true;
  std::vector<ExtraNoiseTerms> terms_;
  ModelFitInfo fit_;
};

// 1/(1' M^-1 1) for a symmetric M: MinimumDriftWeights (min_drift_weights.h) and its singularity rule
// (singular or indefinite M: kFailedPrecondition).
StatusOr<double> InverseOnesQuadratic(const Eigen::MatrixXd& M);

// The 6-gyro reference array of MATH.md §8 (T = 1 s, R diagonal, full Q), names g0..g5.
ArrayNoiseModel ReferenceSixGyroModel();

// A g-gyro array whose drift is dominated by two common factors (board temperature, stress):
// Q = F F' + diag(D), F g x 2 (the first factor of one sign, 0.8-1.2e-5 rad/s^1.5; the second signed,
// N(0, 1e-5)), D = 0.2-0.5e-10 rad^2/s^3, R diagonal 0.5-1.5e-5 rad^2/s, T = 0.01 s, names g0..; fixed
// draws (the same for every g up to the gyros added). Used by `vgyro demo`'s large-array section, the
// factor-structure tests and the Monte-Carlo benchmarks. F and D are returned when asked for.
ArrayNoiseModel ReferenceFactorArrayModel(int num_gyros, Eigen::MatrixXd* loadings_rad_per_s1_5 = nullptr,
                                          Eigen::VectorXd* specific_rad2_per_s3 = nullptr);

}  // namespace vgyro

#endif  // VGYRO_MODELS_ARRAY_NOISE_MODEL_H_
