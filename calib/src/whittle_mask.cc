// Frequency bands left out of the Whittle fit (vgyro/calib/whittle_mask.h).
#include "vgyro/calib/whittle_mask.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "vgyro/core/gyro_names.h"

namespace vgyro {

void WhittleBinFrequencies(const WhittleSpectrum& sp, std::vector<double>* low_hz, std::vector<double>* high_hz) {
  const size_t nb = sp.count.size();
  if (sp.low_hz.size() == nb && sp.high_hz.size() == nb) {  // a segment-pooled spectrum carries them
    *low_hz = sp.low_hz;
    *high_hz = sp.high_hz;
    return;
  }
  low_hz->assign(nb, 0.0);
  high_hz->assign(nb, 0.0);
  // Transform length L = num_samples - 1 differences; ordinate k is at k / (L T) Hz.
  const double lt = static_cast<double>(std::max<std::int64_t>(sp.num_samples - 1, 1)) * sp.sample_period_s;
  std::int64_t k = 1;
  for (size_t b = 0; b < nb; ++b) {
    const auto n = static_cast<std::int64_t>(std::llround(sp.count[b]));
    (*low_hz)[b] = static_cast<double>(k) / lt;
    (*high_hz)[b] = static_cast<double>(k + std::max<std::int64_t>(n, 1) - 1) / lt;
    k += n;
  }
}

double LineBandHalfWidthHz(const WhittleSpectrum& sp, const SpectralLine& line, double line_leakage) {
  const double T = sp.sample_period_s, fs = 1.0 / T;
  const double welch = line.welch_segment_length > 0 ? 3.0 * fs / line.welch_segment_length : 0.0;
  if (!(line.power_rad2_per_s2 > 0.0) || !(line.broadband_psd > 0.0) || !(line_leakage > 0.0)) return welch;
  // Segment-pooled: the shortest segment's transform, whose leakage reaches farthest in Hz.
  const double L = static_cast<double>(sp.shortest_transform_length > 0 ? sp.shortest_transform_length
                                                                        : std::max<std::int64_t>(sp.num_samples - 1, 1));
  const double w = std::floor(sp.taper_fraction * L / 2.0);
  // E(nu) <= target: the leakage at offset nu is below line_leakage of the floor.
  const double target = line_leakage * L * line.broadband_psd / (line.power_rad2_per_s2 * T);
  auto envelope = [&](double nu) {
    const double p = nu * w <= 1.0 ? 1.0 : 1.0 / (4.0 * nu * nu * w * w - 1.0);
    return p * p / (M_PI * nu * M_PI * nu);
  };
  double nu;
  if (envelope(0.5) > target) {
    nu = 0.5;
  } else {
    double lo = 1e-15, hi = 0.5;  // envelope(lo) > target >= envelope(hi); the envelope decreases
    for (int it = 0; it < 200 && hi / lo > 1.0 + 1e-9; ++it) {
      const double mid = std::sqrt(lo * hi);
      (envelope(mid) > target ? lo : hi) = mid;
    }
    nu = hi;
  }
  return welch + nu * fs;
}

WhittleSpectrum KeepWhittleBins(const WhittleSpectrum& sp, const std::vector<bool>& kept) {
  WhittleSpectrum out;
  out.sample_period_s = sp.sample_period_s;
  out.num_samples = sp.num_samples;
  out.taper_fraction = sp.taper_fraction;
  out.variance_inflation = sp.variance_inflation;
  out.gyro_names = sp.gyro_names;
  out.num_segments = sp.num_segments;
  out.shortest_transform_length = sp.shortest_transform_length;
  out.num_frequencies = 0;
  const bool pooled = sp.low_hz.size() == sp.count.size() && sp.high_hz.size() == sp.count.size();
  for (size_t b = 0; b < sp.count.size(); ++b) {
    if (b < kept.size() && !kept[b]) continue;
    if (pooled) {
      out.low_hz.push_back(sp.low_hz[b]);
      out.high_hz.push_back(sp.high_hz[b]);
    }
    out.count.push_back(sp.count[b]);
    out.a.push_back(sp.a[b]);
    out.omega.push_back(sp.omega[b]);
    out.periodogram.push_back(sp.periodogram[b]);
    out.num_frequencies += static_cast<std::int64_t>(std::llround(sp.count[b]));
  }
  return out;
}

std::string DescribeMaskedBand(const MaskedBand& band) {
  std::ostringstream os;
  os.precision(5);
  os << band.low_hz << "-" << band.high_hz << " Hz (" << band.num_bins << (band.num_bins == 1 ? " bin, " : " bins, ")
     << band.num_frequencies << " Fourier frequencies): " << band.reason;
  return os.str();
}

namespace {

void Finish(const WhittleSpectrum& sp, WhittleMask* m) {
  m->bins_total = static_cast<int>(sp.count.size());
  m->frequencies_total = 0;
  m->bins_kept = 0;
  m->frequencies_kept = 0;
  for (size_t b = 0; b < sp.count.size(); ++b) {
    const auto n = static_cast<std::int64_t>(std::llround(sp.count[b]));
    m->frequencies_total += n;
    if (m->kept[b]) {
      ++m->bins_kept;
      m->frequencies_kept += n;
    }
  }
}

MaskedBand BandOf(const WhittleSpectrum& sp, const std::vector<double>& lo, const std::vector<double>& hi, int b0,
                  int b1, const std::string& kind, const std::string& reason) {
  MaskedBand band;
  band.kind = kind;
  band.first_bin = b0;
  band.num_bins = b1 - b0 + 1;
  band.low_hz = lo[static_cast<size_t>(b0)];
  band.high_hz = hi[static_cast<size_t>(b1)];
  for (int b = b0; b <= b1; ++b) band.num_frequencies += static_cast<std::int64_t>(std::llround(sp.count[static_cast<size_t>(b)]));
  band.reason = reason;
  return band;
}

}  // namespace

namespace {

// A line's bins: every bin holding a frequency of f_line +- LineBandHalfWidthHz (lo, hi: WhittleBinFrequencies).
struct Span {
  int b0, b1;
  std::string reason;
};

Status LineSpans(const WhittleSpectrum& sp, const std::vector<SpectralLine>& lines, double line_leakage,
                 const std::vector<double>& lo, const std::vector<double>& hi, std::vector<Span>* spans) {
  const int nb = static_cast<int>(sp.count.size()), g = sp.num_gyros();
  for (const SpectralLine& line : lines) {
    if (line.gyro < 0 || line.gyro >= g) return InvalidArgumentError("whittle mask: a spectral line names no gyro of the spectrum");
    const double h = LineBandHalfWidthHz(sp, line, line_leakage);
    const double f0 = line.frequency_hz - h, f1 = line.frequency_hz + h;
    int b0 = -1, b1 = -1;
    for (int b = 0; b < nb; ++b) {
      if (hi[static_cast<size_t>(b)] >= f0 && lo[static_cast<size_t>(b)] <= f1) {
        if (b0 < 0) b0 = b;
        b1 = b;
      }
    }
    if (b0 < 0) continue;  // between two ordinates or beyond the transform: no bin holds it
    std::ostringstream os;
    os.precision(4);
    os << "spectral line on " << GyroNameOr(sp.gyro_names, line.gyro) << " at " << line.frequency_hz << " Hz ("
       << line.peak_ratio << "x the broadband level; band +-" << h << " Hz)";
    spans->push_back({b0, b1, os.str()});
  }
  return OkStatus();
}

}  // namespace

StatusOr<std::vector<bool>> WhittleBinsOutsideLines(const WhittleSpectrum& sp, const std::vector<SpectralLine>& lines,
                                                    double line_leakage) {
  std::vector<double> lo, hi;
  WhittleBinFrequencies(sp, &lo, &hi);
  std::vector<Span> spans;
  VGYRO_RETURN_IF_ERROR(LineSpans(sp, lines, line_leakage, lo, hi, &spans));
  std::vector<bool> kept(sp.count.size(), true);
  for (const Span& sn : spans) {
    for (int b = sn.b0; b <= sn.b1; ++b) kept[static_cast<size_t>(b)] = false;
  }
  return kept;
}

StatusOr<WhittleFitResult> FitWhittleMasked(const WhittleSpectrum& sp, const std::vector<SpectralLine>& lines,
                                            const WhittleOptions& options, WhittleMask* mask_out) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  const int nb = static_cast<int>(sp.count.size()), g = sp.num_gyros();
  WhittleMask m;
  m.enabled = options.mask.enabled;
  m.kept.assign(static_cast<size_t>(nb), true);
  if (!m.enabled) {
    VGYRO_ASSIGN_OR_RETURN(WhittleFitResult fit, FitWhittle(sp, options));
    Finish(sp, &m);
    if (mask_out != nullptr) *mask_out = std::move(m);
    return fit;
  }
  std::vector<double> lo, hi;
  WhittleBinFrequencies(sp, &lo, &hi);

  // Lines: each line's bins, merged where lines share bins (the same line on several gyros).
  std::vector<Span> spans;
  VGYRO_RETURN_IF_ERROR(LineSpans(sp, lines, options.mask.line_leakage, lo, hi, &spans));
  std::sort(spans.begin(), spans.end(), [](const Span& a, const Span& b) { return a.b0 < b.b0; });
  std::vector<Span> merged;
  for (const Span& s : spans) {
    if (!merged.empty() && s.b0 <= merged.back().b1) {
      merged.back().b1 = std::max(merged.back().b1, s.b1);
      merged.back().reason += "; " + s.reason;
    } else {
      merged.push_back(s);
    }
  }
  for (const Span& s : merged) {
    for (int b = s.b0; b <= s.b1; ++b) m.kept[static_cast<size_t>(b)] = false;
    m.bands.push_back(BandOf(sp, lo, hi, s.b0, s.b1, "line", s.reason));
  }
  const std::vector<bool> line_kept = m.kept;
  const int kept_after_lines = static_cast<int>(std::count(m.kept.begin(), m.kept.end(), true));
  if (kept_after_lines < 8) {
    return OutOfRangeError("whittle mask: the spectral lines leave " + std::to_string(kept_after_lines) + " of " +
                           std::to_string(nb) + " frequency bins (at least 8 are needed); calibrate with the mask off "
                           "(--no-frequency-mask) to fit them all");
  }

  // Short-tau colour: the run of departing bins from the top, refitted until it stops growing.
  const int floor_bin = std::min(nb, static_cast<int>(std::ceil(options.mask.min_kept_bins * nb)));
  int cutoff = nb;  // first bin of the colour band (nb: none)
  std::string colour_reason;
  WhittleFitResult fit;
  for (int iter = 0;; ++iter) {
    VGYRO_ASSIGN_OR_RETURN(fit, FitWhittle(KeepWhittleBins(sp, m.kept), options));
    m.colour_iterations = iter + 1;
    if (iter >= options.mask.max_colour_iterations) break;
    int new_cut = cutoff, who = -1;
    double who_z = 0.0, who_ratio = 1.0;
    for (int i = 0; i < g; ++i) {
      int cut_i = cutoff;
      double top_z = 0.0, top_ratio = 1.0;
      bool first = true;
      for (int b = cutoff - 1; b >= floor_bin; --b) {
        const size_t bb = static_cast<size_t>(b);
        if (!line_kept[bb]) continue;
        const double s = fit.q_d(i, i) + sp.a[bb] * fit.r_d(i, i);
        const double ratio = sp.periodogram[bb](i, i) / s;
        const double z = (ratio - 1.0) / std::sqrt(sp.variance_inflation / sp.count[bb]);
        if (!(std::abs(z) > options.mask.colour_z)) break;
        if (first) {
          top_z = z;
          top_ratio = ratio;
          first = false;
        }
        cut_i = b;
      }
      if (cut_i < new_cut) {
        new_cut = cut_i;
        who = i;
        who_z = top_z;
        who_ratio = top_ratio;
      }
    }
    if (new_cut >= cutoff) break;
    cutoff = new_cut;
    m.colour_capped = cutoff <= floor_bin;
    for (int b = cutoff; b < nb; ++b) m.kept[static_cast<size_t>(b)] = false;
    std::ostringstream os;
    os.precision(4);
    os << "short-tau colour: the first-difference spectrum of " << GyroNameOr(sp.gyro_names, who)
       << " departs from Q_d + a(w) R_d in every bin from here to the top (ratio " << who_ratio << ", z = " << who_z
       << " in the highest bin tested)";
    if (m.colour_capped) os << "; the band stops at the floor of " << options.mask.min_kept_bins << " of the bins";
    colour_reason = os.str();
  }
  if (cutoff < nb) {
    m.bands.push_back(BandOf(sp, lo, hi, cutoff, nb - 1, "colour", colour_reason));
    m.colour_cutoff_hz = lo[static_cast<size_t>(cutoff)];
  }
  Finish(sp, &m);
  if (!m.bands.empty()) {
    std::ostringstream os;
    os.precision(4);
    os << "the whittle fit, its standard errors, chi2 and predicted efficiency use the " << m.bins_kept << " of "
       << m.bins_total << " frequency bins the mask kept (" << m.bands.size() << (m.bands.size() == 1 ? " band" : " bands")
       << " left out)";
    fit.notes.push_back(os.str());
  }
  if (mask_out != nullptr) *mask_out = std::move(m);
  return fit;
}

}  // namespace vgyro
