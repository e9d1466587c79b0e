// vgyro/calib/whittle.h: spectral maximum-likelihood (Whittle) fit of the array noise model
// (docs/calibration.md §7).
//
// Data: the first-differenced rate record z_t = y_t - y_{t-1} (per-sample units), a stationary MA(1)
// process with autocovariances gamma(0) = Q_d + 2 R_d, gamma(+-1) = -R_d. Under a taper h (Tukey,
// fraction taper_fraction) the expected periodogram is exactly
//   E[I(w)] = Q_d + a(w) R_d,   a(w) = 2 (1 - rho1) + 4 rho1 sin^2(w/2),
// rho1 = sum h_t h_{t+1} / sum h_t^2, 1 - rho1 = sum (h_{t+1} - h_t)^2 / (2 sum h_t^2) (cancellation
// free). The Fourier frequencies 0 < w < pi are averaged in log-spaced bins (frequency_bins); the
// negative log-likelihood is sum_b n_b [log det S_b + tr(S_b^-1 I_b)], S_b = Q_d + a_b R_d.
// Q_d is full (vech) or a factor model F F' + diag(D) (F lower triangular, g x r, D at or above a
// resolution floor, WhittleOptions::specific_floor: no Heywood case D_i -> 0); R_d is
// diagonal (positive) or full. Fisher scoring with step halving; every iteration works in the basis
// G with G R_d G' = I, G Q_d G' = diag(lambda), where each S_b is diagonal. The factor rank is chosen
// by BIC = 2 NLL / kappa + p ln K (K Fourier frequencies; WhittleOptions::rank_criterion), and with
// QStructure::kAuto that factor model against the unstructured Q by AIC = 2 NLL / kappa + 2 p; both
// criteria and a likelihood-ratio test against the unstructured Q are reported with each candidate (the
// evidence; docs/calibration.md section 7 says why). Standard errors from the Fisher
// information times the taper's variance
// inflation N sum h^4 / (sum h^2)^2.
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::WhittleSpectrum sp, vgyro::ComputeWhittleSpectrum(record, {}));
//   VGYRO_ASSIGN_OR_RETURN(vgyro::WhittleFitResult fit, vgyro::FitWhittle(sp, {}));
//   Eigen::MatrixXd Q = fit.q_d / record.sample_period_s;   // rad^2/s^3
#ifndef VGYRO_CALIB_WHITTLE_H_
#define VGYRO_CALIB_WHITTLE_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/allan/segmented_allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"

namespace vgyro {

// QStructure (full | factor | auto) and its parser are in vgyro/calib/fit.h (shared with the joint fit).

// Frequency bands left out of the Whittle likelihood (vgyro/calib/whittle_mask.h, docs/calibration.md §9):
// the bins around each spectral line the scale screen finds, and the band above a cutoff where the
// first-difference spectrum departs from Q_d + a(w) R_d (short-tau colour: anti-aliasing filters).
struct WhittleMaskOptions {
  bool enabled = true;
  // A line's band reaches past the Welch line's extent until the line's leakage through the Tukey taper is
  // below this fraction of the broadband level.
  double line_leakage = 0.01;
  // Short-tau colour: a bin departs when |I_b,ii / S_b,ii - 1| > colour_z sd (sd = sqrt(kappa / n_b)); the
  // band left out is the run of departing bins from the top, for any gyro.
  double colour_z = 4.0;
  int max_colour_iterations = 6;   // fit, test, refit without the band, until the band stops growing
  double min_kept_bins = 0.5;      // the colour band never takes the bins below this fraction of them
};

struct WhittleOptions {
  double taper_fraction = 0.03;  // Tukey (split cosine bell): this fraction of the record is tapered
  int frequency_bins = 300;      // log-spaced bins of the Fourier frequencies (fewer at the low end)
  int threads = 2;               // FFTs and cross-periodograms (std::thread)
  QStructure q_structure = QStructure::kAuto;
  int factor_rank = -1;          // kFactor: this rank; < 0: selected by rank_criterion over 0..max_factor_rank
  // The factor rank's criterion: kBic, 2 NLL / kappa + p ln K (K the Fourier frequencies); kAic, 2 NLL / kappa
  // + 2 p (the rule before session 14: it overfits factors, see fit_whittle.cc). Factor against unstructured
  // (QStructure::kAuto) is decided by AIC either way.
  enum class RankCriterion { kBic, kAic };
  RankCriterion rank_criterion = RankCriterion::kBic;
  int max_factor_rank = 6;
  // Factor models: D_i >= specific_floor * a_min * R_ii, a_min the lowest bin's a(w) (the white-noise
  // level of gyro i in the lowest Fourier ordinate, below which D_i is not resolved); 0: D_i > 0 only.
  double specific_floor = 1.0;       // also capped by the Ledermann bound (g - r)^2 >= g + r
  double lrt_alpha = 0.01;       // level of the reported likelihood-ratio tests
  bool full_r = false;           // full white-noise matrix instead of a diagonal one (forced)
  // When !full_r: CalibrateRecord tests the white-noise cross-correlations (TestWhiteNoiseCorrelation below) and
  // fits a full R when a diagonal one is rejected at level r_test_alpha; false: a diagonal R, untested.
  bool select_r = true;
  double r_test_alpha = 0.01;
  int max_iterations = 200;      // Fisher-scoring iterations per fit
  double tolerance = 1e-6;       // stop when the Newton decrement (expected NLL decrease) is below this
  bool compute_standard_errors = true;
  WhittleMaskOptions mask;       // CalibrateRecord (method whittle) only: it needs the record's line screen
  Status Validate() const;
};

// Binned cross-periodograms of the differenced record, per-sample units ((rad/s)^2).
struct WhittleSpectrum {
  double sample_period_s = 0.0;
  std::int64_t num_samples = 0;        // rate samples used (the differenced length is one less)
  std::int64_t num_frequencies = 0;    // Fourier frequencies in all bins
  double taper_fraction = 0.0;
  double variance_inflation = 1.0;     // N sum h^4 / (sum h^2)^2 of the taper
  std::vector<double> count;           // n_b, Fourier frequencies in bin b
  std::vector<double> a;               // mean of a(w) over the bin
  std::vector<double> omega;           // mean frequency of the bin, rad/sample
  std::vector<Eigen::MatrixXd> periodogram;  // mean Re I(w) over the bin, g x g
  std::vector<std::string> gyro_names;
  // Pooled over the segments of a record (ComputeSegmentedWhittleSpectrum): each bin's lowest and highest
  // Fourier frequency, Hz (the bins sorted by frequency), the segments' count and the shortest one's transform
  // length (for the line bands' leakage). Empty / 0 for one record, whose grid gives the frequencies.
  std::vector<double> low_hz, high_hz;
  int num_segments = 0;
  std::int64_t shortest_transform_length = 0;
  int num_gyros() const { return periodogram.empty() ? 0 : static_cast<int>(periodogram[0].rows()); }
  double duration_s() const { return static_cast<double>(num_samples) * sample_period_s; }
};

// FFT (FFTW3) of each gyro's tapered differenced record, std::thread over gyros; spectra kept in single
// precision (cross products summed in double per chunk). Angle input is differenced to rate first.
// The length used is the largest 2^a 3^b 5^c 7^d not above N - 1 (at most a few per mille dropped at
// the end; FFTW is fastest there). kOutOfRange for fewer than 64 samples.
StatusOr<WhittleSpectrum> ComputeWhittleSpectrum(const GyroRecord& record, const WhittleOptions& options = {});
// The same for a caller that no longer needs the record: the single-precision spectra (half the record's size)
// are stored in the record's own storage, whose gyros are transformed and squeezed out a batch of
// options.threads at a time, instead of in a second array. Bit-identical results. record->samples and
// record->time_s are released on return, whatever the outcome.
StatusOr<WhittleSpectrum> ComputeWhittleSpectrumConsuming(GyroRecord* record, const WhittleOptions& options = {});
// The spectrum of a rate record's segments (disjoint, increasing; as in vgyro/allan/segmented_allan.h): each
// segment's tapered first differences transformed on its own (no difference straddles a boundary), its bins
// made as for a record of that length, and all bins pooled, sorted by frequency. The differences of disjoint
// segments are independent under the white-plus-random-walk model (each depends on the noise and the random
// walk's increments inside its own segment), so the Whittle likelihood of the pooled bins is the sum of the
// segments' likelihoods. Segments of fewer than 64 samples are left out; their epochs are added to
// *left_out_epochs (optional). kOutOfRange when no segment is long enough; kInvalidArgument for angle input.
StatusOr<WhittleSpectrum> ComputeSegmentedWhittleSpectrum(const GyroRecord& rate_record,
                                                          const std::vector<SampleSegment>& segments,
                                                          const WhittleOptions& options = {},
                                                          std::int64_t* left_out_epochs = nullptr);

// The same from each gyro's n_rate rate samples held in single precision (less a constant of the caller's
// choice, e.g. the first sample, which no difference sees): gyro i's at rows + i * row_stride (row_stride >=
// n_rate). Each gyro's spectrum is written over its own samples (they are not needed afterwards), so the spectrum
// needs no storage beyond the rows, one FFT buffer per thread and the plan (WhittleRecordStream,
// whittle_stream.h). The rounding e_t of the samples reaches the differences as e_{t+1} - e_t, whose spectrum
// a(w) var(e) has the white noise's shape: a relative change of R_d of at most 2^-48 max x^2 / (3 R_d), about
// 1e-11 for a bias drift of 100 noise sd (rounding the differences instead would add a white floor 2^-48 E z^2,
// which at the lowest frequencies is a fraction 1e-4 to 1e-2 of Q_d for MEMS gyros sampled at 100 Hz to 1 kHz).
StatusOr<WhittleSpectrum> ComputeWhittleSpectrumFromSamples(float* rows, std::int64_t row_stride,
                                                            std::int64_t n_rate, double sample_period_s,
                                                            const std::vector<std::string>& gyro_names,
                                                            const WhittleOptions& options = {});

// One candidate structure in the model selection.
struct WhittleCandidate {
  std::string structure;   // "full" | "factor"
  int rank = 0;            // factor rank (full: g)
  double nll = 0.0;        // negative Whittle log-likelihood at the fit
  int num_parameters = 0;
  double bic = 0.0;        // 2 nll / kappa + num_parameters log(num_frequencies): the factor rank's criterion
  double aic = 0.0;        // 2 nll / kappa + 2 num_parameters: factor against unstructured
  // Factor candidates, with the unstructured fit as reference: 2 (nll - nll_full) / kappa, its chi^2
  // critical value at WhittleOptions::lrt_alpha and the degrees of freedom p_full - p.
  double lrt_statistic = 0.0, lrt_critical = 0.0;
  int lrt_dof = 0;
  int iterations = 0;
  bool converged = false;
  bool abandoned = false;  // scoring stopped once it could no longer beat the best criterion by the decrement bound
  bool q_positive_definite = false;  // only these are eligible (an unstructured ML fit can be indefinite)
};

struct WhittleFitResult {
  Eigen::MatrixXd r_d, q_d;                 // per sample, (rad/s)^2
  Eigen::MatrixXd r_d_stderr, q_d_stderr;   // entry standard errors (0 when not computed)
  Eigen::MatrixXd q_d_cov;                  // covariance of vech(Q_d) (column-wise lower triangle)
  std::string q_structure;                  // chosen: "full" | "factor"
  int factor_rank = 0;                      // factor: r
  Eigen::MatrixXd factor_loadings_d;        // g x r, F (lower triangular), Q_d = F F' + diag(D)
  Eigen::VectorXd specific_d;               // D (g)
  std::vector<WhittleCandidate> candidates; // the evidence of the selection (every fitted candidate)
  double olc_drift_d = 0.0, olc_drift_d_stderr = 0.0;
  double predicted_efficiency = 0.0;        // E[eff] ~ 1 - s tr(M Cov(Q c)) (0 when unavailable)
  // The drift the OLC weights will have (PredictOlcDrift from q_d_cov, 0 when unavailable) and its SE;
  // olc_drift_d is the in-sample minimum (biased low).
  double olc_drift_predicted_d = 0.0, olc_drift_predicted_d_stderr = 0.0;
  bool standard_errors_available = false;
  std::vector<bool> q_identified;
  std::vector<double> q_d_upper_bound;
  FitSummary summary;
  std::vector<std::string> notes;
};

StatusOr<WhittleFitResult> FitWhittle(const WhittleSpectrum& spectrum, const WhittleOptions& options = {});

// The test that chooses a diagonal or a full R (WhittleOptions::select_r). In the bins at w >= pi/2 the white
// noise dominates S(w) = Q_d + a(w) R_d (a(w) >= 2; Q_d / R_d is of the order of (T / tau_min)^2 for any gyro),
// so C = sum_b n_b I_b / a_b estimates R_d up to a factor and r_ij = C_ij / sqrt(C_ii C_jj) the white-noise
// correlations. Under a diagonal R each r_ij is about N(0, kappa / (2 n)): Re I_ij of one Fourier frequency
// has variance S_ii S_jj / 2, n frequencies are summed and kappa (the taper's variance inflation) accounts for
// their correlation. The pairs are combined by Bonferroni: p = min(1, pairs * two-sided p of the largest |z|).
struct WhiteNoiseCorrelationTest {
  int gyro_a = -1, gyro_b = -1;  // the pair with the largest |z| (-1: fewer than 2 gyros)
  double correlation = 0.0;      // its r_ij
  double max_abs_z = 0.0;
  double p_value = 1.0;
  std::int64_t frequencies = 0;  // n
  bool diagonal_rejected = false;  // p_value < alpha
};
StatusOr<WhiteNoiseCorrelationTest> TestWhiteNoiseCorrelation(const WhittleSpectrum& spectrum, double alpha);

}  // namespace vgyro

#endif  // VGYRO_CALIB_WHITTLE_H_
