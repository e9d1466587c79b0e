// vgyro/calib/whittle_mask.h: frequency bands left out of the Whittle fit (docs/calibration.md §9;
// issue 16 item 2, issue 12 item 3).
//
// The Whittle likelihood is a sum over frequency bins, so a band the white + random-walk spectrum cannot
// describe is left out by dropping its bins: the fit, its Fisher information, standard errors, chi2 and
// predicted efficiency then use the kept bins only. The likelihood is joint, so a band is dropped for the
// whole array. Two kinds of band:
// - Spectral lines (ScaleScreen::lines, any gyro). A line detected at Welch bin k (resolution
//   df = fs / segment, Hann window) is counted by the screen over bins k +- 3 (the Hann main lobe is +-2 bins,
//   and the true frequency lies within half a bin of k), so its band is f_k +- (3 df + nu*), where nu* is
//   where the line's leakage through the record's Tukey taper falls below WhittleMaskOptions::line_leakage
//   of the broadband level: the taper's spectral window is |W(nu)|^2 <= E(nu) = P(nu)^2 / (pi nu)^2 (a
//   rectangle of the flat part convolved with the ramps' half-sine pulse, P = 1 for nu w <= 1 and
//   1 / (4 nu^2 w^2 - 1) beyond, w the ramp's length in samples, nu in cycles/sample), and a line of power
//   A^2/2 over a one-sided broadband level P0 puts (A^2/2) T E(nu) / (P0 L) times the floor into the
//   ordinate at offset nu (L the transform length; the differencing scales line and floor alike). Every
//   bin holding a frequency of the band is dropped.
// - Short-tau colour (anti-aliasing filters, short correlations): the band above a cutoff. After a fit on the
//   kept bins, each gyro's diagonal ratio I_b,ii / S_b,ii (S_b = Q_d + a_b R_d) has mean 1 and sd
//   sqrt(kappa / n_b) under the model (kappa the taper's variance inflation); a bin departs when the ratio
//   is more than colour_z sd from 1. The band is the run of departing bins from the top bin down (line bins
//   skipped), the lowest start over the gyros; the fit is repeated without it and the test again, until the
//   band stops growing (it only grows, at most max_colour_iterations times, never below the bin fraction
//   min_kept_bins). A run from the top is what a filter's roll-off makes; a departure with a clean band
//   above it is not short-tau colour and is left to the chi2 inflation and the adequacy verdict.
//
// Example:
//   WhittleMask mask;
//   VGYRO_ASSIGN_OR_RETURN(WhittleFitResult fit, FitWhittleMasked(spectrum, screen.lines, options, &mask));
//   for (const MaskedBand& b : mask.bands) std::cout << b.low_hz << "-" << b.high_hz << " Hz: " << b.reason;
#ifndef VGYRO_CALIB_WHITTLE_MASK_H_
#define VGYRO_CALIB_WHITTLE_MASK_H_

#include <cstdint>
#include <string>
#include <vector>

#include "vgyro/calib/scale_screen.h"
#include "vgyro/calib/whittle.h"
#include "vgyro/core/status.h"

namespace vgyro {

struct MaskedBand {
  std::string kind;                 // "line" | "colour"
  double low_hz = 0.0, high_hz = 0.0;  // the lowest and highest Fourier frequency of its bins
  int first_bin = 0, num_bins = 0;  // bins of the full spectrum
  std::int64_t num_frequencies = 0;
  std::string reason;
};

struct WhittleMask {
  bool enabled = false;
  std::vector<bool> kept;           // per bin of the full spectrum
  std::vector<MaskedBand> bands;    // lines (by frequency), then the colour band
  int bins_total = 0, bins_kept = 0;
  std::int64_t frequencies_total = 0, frequencies_kept = 0;
  double colour_cutoff_hz = 0.0;    // lowest frequency of the colour band (0: none)
  int colour_iterations = 0;        // fits made for the colour test
  bool colour_capped = false;       // the colour band reached min_kept_bins
};

// Per bin: the lowest and highest Fourier frequency it holds, Hz (bins are consecutive ordinates from k = 1).
void WhittleBinFrequencies(const WhittleSpectrum& spectrum, std::vector<double>* low_hz, std::vector<double>* high_hz);

// The half-width of a line's band, Hz (the rule above).
double LineBandHalfWidthHz(const WhittleSpectrum& spectrum, const SpectralLine& line, double line_leakage);

// Per bin: false when it holds a frequency of a line's band (the rule above), true otherwise. The white-noise
// correlation test (whittle.h) runs on the bins outside the lines, since a line common to several gyros (a
// vibration) correlates them without correlating their white noise.
StatusOr<std::vector<bool>> WhittleBinsOutsideLines(const WhittleSpectrum& spectrum, const std::vector<SpectralLine>& lines,
                                                    double line_leakage);

// The spectrum with the bins kept[b] only (num_frequencies their ordinates).
WhittleSpectrum KeepWhittleBins(const WhittleSpectrum& spectrum, const std::vector<bool>& kept);

// The masked fit (options.mask.enabled false: FitWhittle on every bin, mask->kept all true). lines: of the
// record the spectrum is from (ScreenScales), gyro indices into it. kOutOfRange when the lines leave fewer than
// 8 bins. mask may be null.
StatusOr<WhittleFitResult> FitWhittleMasked(const WhittleSpectrum& spectrum, const std::vector<SpectralLine>& lines,
                                            const WhittleOptions& options, WhittleMask* mask);

// One line per band, e.g. "11.37-11.62 Hz (3 bins): spectral line on g0 at 11.5 Hz (215x the broadband level)".
std::string DescribeMaskedBand(const MaskedBand& band);

}  // namespace vgyro

#endif  // VGYRO_CALIB_WHITTLE_MASK_H_
