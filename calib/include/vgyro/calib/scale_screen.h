// vgyro/calib/scale_screen.h: find the Allan scales that spectral lines and short-tau coloured noise
// bias, so that the fit can leave them out (docs/calibration.md §8; issue 12 item 3).
//
// The fitted family (white + random walk) says two things about short scales that real MEMS records
// often break: the rate has no spectral lines, and its first differences d_k = y_k - y_{k-1} have lag
// autocorrelations rho_d(1) = -R_d/(2 R_d + Q_d) (= -1/2 to 1e-6 here) and rho_d(l) = 0 for l >= 2.
//
// Coloured noise (anti-aliasing filters, short correlations). Bartlett's formula for an MA(1) with
// rho_1 = -1/2 gives sd(rho_d(1)) = sqrt(0.5/N) and sd(rho_d(l)) = sqrt(1.5/N), l >= 2. A lag is significant
// at |z| > z_threshold (default 4.5: about 7e-6 per lag, Bonferroni-safe over max_lag lags and the gyros).
// With L the largest significant lag and gamma_d the autocovariances of d up to L, a stationary short-memory
// rate with autocovariance gamma(l) (gamma = 0 beyond L) has (exact identities of the second difference
// gamma_d(l) = 2 gamma(l) - gamma(l-1) - gamma(l+1)):
//   R_eff = gamma(0) + 2 sum_l gamma(l) = -sum_{l>=1} l^2 gamma_d(l)          (the low-frequency level)
//   sum_l l gamma(l) = -sum_{l>=1} (l^3 - l) gamma_d(l) / 6
// and, for m > L, E[AV(m)] = R_eff/m - 3 sum_l l gamma(l) / m^2: a relative bias kappa/m against the
// white-noise line R_eff/m, kappa = -3 sum_l l gamma(l) / R_eff.
// Spectral lines. Welch periodogram of each gyro's rate (Hann window, 50 % overlap, segment_length
// samples): a bin is a line when its power exceeds the running median of the neighbouring bins
// (the broadband level) by the chi-square quantile of 2S degrees of freedom (S segments) at
// line_false_alarm / (bins x gyros). A line of power A^2/2 (summed excess of the line's bins) at
// frequency f adds at most A^2 / (pi f tau)^2 to AV(tau) (the envelope of A^2 sin^4(pi f tau)/(pi f tau)^2).
// Exclusion rule: a scale m is left out when either bias exceeds bias_fraction (default 0.5) of the
// white-noise standard deviation of the estimate, sd_rel(m) = m sqrt(c_R(m, m)) (the exact kernel of the
// set's estimator), or m <= L. So an excluded scale is one where the fitted family's mean is off by more
// than half a standard error; scales beyond keep their information.
//
// Segment-pooled records: ScreenSegmentedScales below (the same tests on statistics pooled over segments).
//
// Example:
//   VGYRO_ASSIGN_OR_RETURN(vgyro::ScaleScreen sc, vgyro::ScreenScales(record, set, {}));
//   for (size_t k = 0; k < sc.excluded.size(); ++k) if (sc.excluded[k]) std::cout << sc.reasons[k] << "\n";
#ifndef VGYRO_CALIB_SCALE_SCREEN_H_
#define VGYRO_CALIB_SCALE_SCREEN_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vgyro/allan/allan_types.h"
#include "vgyro/allan/segmented_allan.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro {

struct ScaleScreenOptions {
  int max_lag = 32;                 // lags of the first differences examined
  double z_threshold = 4.5;         // significance of a lag autocorrelation
  int segment_length = 4096;        // Welch segment (power of two)
  int median_half_width = 16;       // running median over 2 w + 1 bins
  double line_false_alarm = 1e-3;   // over all bins and gyros
  double bias_fraction = 1.0;       // of the white-noise standard deviation of AV(m)
  Status Validate() const;
};

struct SpectralLine {
  int gyro = 0;
  double frequency_hz = 0.0;
  double power_rad2_per_s2 = 0.0;   // A^2/2 (excess over the broadband level, summed over the line's bins)
  double peak_ratio = 0.0;          // peak bin / broadband level
  double broadband_psd = 0.0;       // the broadband level there: one-sided PSD, (rad/s)^2/Hz
  int welch_segment_length = 0;     // the Welch segment of the test (resolution fs / segment)
};

struct GyroColour {
  int largest_lag = 0;              // 0: no significant lag (white at short tau)
  double max_abs_z = 0.0;
  double kappa = 0.0;               // relative bias of AV(m) is kappa / m
  // false when the colour leaves no positive white level within its span (R_eff = -sum l^2 gamma_d(l)
  // <= 0 over lags 1..largest_lag + 1): kappa is then not estimable (set to 0; only m <= largest_lag
  // are left out for this gyro) and the note says so instead of reporting a bias of 0.
  bool kappa_estimable = true;
  std::vector<double> rho_d;        // lag autocorrelations of the first differences, lags 1..max_lag
  // The autocovariances of the first differences, lags 0..max_lag, (rad/s)^2 (from the line-cleaned
  // periodogram when there is one), before any modelled term is subtracted.
  std::vector<double> gamma_d;
  bool terms_subtracted = false;    // rho_d, largest_lag and kappa are of the part the terms leave
};

struct ScaleScreen {
  std::vector<bool> excluded;        // per scale of the set
  std::vector<std::string> reasons;  // per scale ("" when kept)
  std::vector<SpectralLine> lines;
  std::vector<GyroColour> colour;    // per gyro
  // The spectral lines' part of excluded / reasons alone, and the number of first differences the
  // autocovariances used (for RescreenWithTerms).
  std::vector<bool> excluded_by_lines;
  std::vector<std::string> line_reasons;
  std::int64_t num_differences = 0;
  // Segment-pooled records (ScreenSegmentedScales); all 0 for a contiguous record.
  int num_segments = 0;             // segments given (with >= 1 rate sample)
  int welch_window = 0;             // Welch window used (samples; 0: no segment holds one, no line test)
  int welch_segments_used = 0;      // segments holding at least one Welch window
  int colour_segments_used = 0;     // segments the first-difference autocovariances pool
  int num_excluded() const;
};

// record: the rate record the set was computed from (angle records are differenced to rates).
// kInvalidArgument for mismatched sizes; a record too short for a periodogram segment skips the line test.
StatusOr<ScaleScreen> ScreenScales(const GyroRecord& record, const AllanCovarianceSet& set,
                                   const ScaleScreenOptions& options = {});

// What the screen needs from the record, so that a caller can compute it before the record is given up
// (CalibrateRecordConsuming: the Allan statistics then reuse the record's storage). O(g) periodograms of
// segment_length / 2 + 1 bins and O(g max_lag) autocovariances; one rate row of workspace at a time.
// ScreenScales(ScreenRecordStats(record, o), set, o) == ScreenScales(record, set, o), bit for bit.
struct ScaleScreenRecordStats {
  int num_gyros = 0;
  std::int64_t num_rate_samples = 0;         // n (angle records: epochs - 1)
  double sample_period_s = 0.0;
  std::vector<std::string> gyro_names;
  int segment_length = 0, max_lag = 0;       // the options they were computed with
  std::vector<std::vector<double>> psd;      // per gyro: Welch PSD (empty: record shorter than 2 segments)
  std::vector<int> psd_segments;             // per gyro: Welch segments averaged
  std::vector<std::vector<double>> gamma_d;  // per gyro: first-difference autocovariances, lags 0..L (empty:
                                             // not needed, the periodogram gives them, or the record is too short)
  // Segment-pooled statistics (ScreenSegmentedRecordStats); all 0 for a contiguous record, and then
  // segment_length is the options' one. num_rate_samples is then the pooled count.
  int num_segments = 0, welch_segments_used = 0, colour_segments_used = 0;
  std::int64_t num_differences = 0;          // first differences behind gamma_d (or the PSD), none across a boundary
};
StatusOr<ScaleScreenRecordStats> ScreenRecordStats(const GyroRecord& record, const ScaleScreenOptions& options = {});

// ScreenRecordStats of a rate record pushed in chunks (WhittleRecordStream: the record is never whole in
// memory). The same Welch windows with the same arithmetic; their sums are split between two threads by chunk,
// so the PSDs equal ScreenRecordStats' up to the order of the additions (relative 1e-15). Holds the options'
// segment of every gyro plus at most 16 segments of samples not yet windowed. Finish() is kFailedPrecondition
// when the record needs the first differences' autocovariances (fewer than 4 Welch windows and more than
// 4 max_lag + 2 samples), which only the whole record gives.
class ScreenStatsAccumulator {
 public:
  static StatusOr<std::unique_ptr<ScreenStatsAccumulator>> Create(std::vector<std::string> gyro_names,
                                                                  double sample_period_s,
                                                                  const ScaleScreenOptions& options = {});
  ~ScreenStatsAccumulator();
  ScreenStatsAccumulator(const ScreenStatsAccumulator&) = delete;
  ScreenStatsAccumulator& operator=(const ScreenStatsAccumulator&) = delete;
  // Rate samples, g x n (kInvalidArgument for a wrong row count).
  Status Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk);
  StatusOr<ScaleScreenRecordStats> Finish();

 private:
  ScreenStatsAccumulator();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};
// kInvalidArgument when the statistics and the set differ in gyros or the options in segment_length / max_lag.
StatusOr<ScaleScreen> ScreenScales(const ScaleScreenRecordStats& record_stats, const AllanCovarianceSet& set,
                                   const ScaleScreenOptions& options = {});

// Segment-pooled records (static poses, pieces between gaps; segments index the record's epochs as in
// CalibrateSegmentedRecord: an angle segment [b, e) is the rate segment [b, e - 1)). The statistics are
// pooled, never taken across a segment boundary, and then tested as for one record:
// - Welch: only windows lying inside one segment. The window is the largest power of two <= segment_length
//   (and >= 64) for which the segments holding a window carry at least half of the pooled samples and give at
//   least 4 windows (static poses are often shorter than the default 4096). Shorter segments are skipped
//   (welch_segments_used says how many were used); when no window length qualifies, no line test
//   (welch_window = 0), as for a contiguous record shorter than two windows.
// - First differences: within each segment only; the autocovariances pool the lag products of the segments
//   with more than 4 L + 2 rate samples (L the largest lag examined, the contiguous record's own minimum),
//   divided by their pooled number of differences. With a usable periodogram the autocovariances come from
//   the line-cleaned PSD as for a contiguous record, and num_differences counts the Welch segments' differences.
// One segment covering a rate record of >= 2.5 windows of segment_length gives the screen of ScreenRecordStats(record)
// up to rounding (same windows, lags and tests).
StatusOr<ScaleScreenRecordStats> ScreenSegmentedRecordStats(const GyroRecord& record,
                                                            const std::vector<SampleSegment>& segments,
                                                            const ScaleScreenOptions& options = {});
StatusOr<ScaleScreen> ScreenSegmentedScales(const GyroRecord& record, const std::vector<SampleSegment>& segments,
                                            const AllanCovarianceSet& set, const ScaleScreenOptions& options = {});

// The colour test again, with the first-difference autocovariance that fitted extra terms explain
// (TermsDifferenceAutocovariance in models/theory.h: bias instability, Gauss-Markov, quantization)
// subtracted per gyro. A flicker floor or a slow Gauss-Markov process is long-memory noise: its
// differences are correlated at every lag (about -1/l^2 for flicker), which the short-memory rule above
// reads as short-tau colour with a negative bias kappa / m, and it would leave out scales that the
// fitted terms describe. The spectral-line exclusions are kept as they are. terms: one per gyro of
// the set (empty or all-zero: the original screen). No record is needed.
StatusOr<ScaleScreen> RescreenWithTerms(const ScaleScreen& screen, const AllanCovarianceSet& set,
                                        const std::vector<ExtraNoiseTerms>& terms,
                                        const ScaleScreenOptions& options = {});

// The set without the excluded scales (same estimator, N and gyros).
AllanCovarianceSet DropScales(const AllanCovarianceSet& set, const std::vector<bool>& excluded);

}  // namespace vgyro

#endif  // VGYRO_CALIB_SCALE_SCREEN_H_
