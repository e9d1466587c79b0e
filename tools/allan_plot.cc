#include "allan_plot.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>

#include <plplot.h>

#include "vgyro/core/units.h"

namespace vgyro::tools {
namespace {

struct Rgb {
  int r, g, b;
};

// Individual gyros: the Tableau-10 hues, lightened towards white so that the virtual gyros stand out.
constexpr Rgb kGyroPalette[] = {{31, 119, 180}, {255, 127, 14}, {44, 160, 44},  {214, 39, 40},  {148, 103, 189},
                                {140, 86, 75},  {227, 119, 194}, {127, 127, 127}, {188, 189, 34}, {23, 190, 207}};
constexpr int kGyroPaletteSize = sizeof(kGyroPalette) / sizeof(kGyroPalette[0]);
// Virtual gyros: Okabe-Ito (colour-blind safe), full strength.
constexpr Rgb kVirtualPalette[] = {{0, 0, 0},     {0, 114, 178},  {213, 94, 0},  {0, 158, 115},
                                   {204, 121, 167}, {230, 159, 0}, {86, 180, 233}};
constexpr int kVirtualPaletteSize = sizeof(kVirtualPalette) / sizeof(kVirtualPalette[0]);
// Above this many gyros they are drawn in one grey with a single legend entry.
constexpr int kMaxColouredGyros = 10;
constexpr double kLighten = 0.35;
constexpr double kTextScale = 0.62;  // PLplot's default character height is large on a 1400 px page
constexpr double kLegendTextScale = 0.55;
constexpr double kLegendSymbolScale = 0.45;  // fraction of white mixed into the gyro colours

// cmap0 slots.
constexpr int kBackground = 0;
constexpr int kForeground = 1;
constexpr int kGrid = 2;
constexpr int kGyroGrey = 3;
constexpr int kFirstGyro = 4;

Rgb Lighten(Rgb c, double f) {
  return {static_cast<int>(c.r + (255 - c.r) * f), static_cast<int>(c.g + (255 - c.g) * f),
          static_cast<int>(c.b + (255 - c.b) * f)};
}

// Colour i of a series: the palette, then (beyond it) hues spaced by the golden angle, so that any number of
// series gets distinct colours.
Rgb SeriesColour(const Rgb* palette, int size, int i) {
  if (i < size) return palette[i];
  const double h = std::fmod(0.13 + 0.6180339887498949 * static_cast<double>(i - size), 1.0) * 6.0;
  const double s = 0.75, v = 0.78;
  const int sector = static_cast<int>(h) % 6;
  const double f = h - std::floor(h);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = v, g = t, b = p;
  switch (sector) {
    case 0: r = v; g = t; b = p; break;
    case 1: r = q; g = v; b = p; break;
    case 2: r = p; g = v; b = t; break;
    case 3: r = p; g = q; b = v; break;
    case 4: r = t; g = p; b = v; break;
    default: r = v; g = p; b = q; break;
  }
  return {static_cast<int>(r * 255.0 + 0.5), static_cast<int>(g * 255.0 + 0.5), static_cast<int>(b * 255.0 + 0.5)};
}

double ToDegPerH(double v_rad_s) { return RadPerSToDegPerH(v_rad_s); }

bool DriverAvailable(const char* name) {
  const char** menu = nullptr;
  const char** devs = nullptr;
  int n = 0;
  // plgDevs needs room for the list: it fills at most *n entries.
  std::vector<const char*> menu_buf(128), dev_buf(128);
  menu = menu_buf.data();
  devs = dev_buf.data();
  n = static_cast<int>(menu_buf.size());
  plgDevs(&menu, &devs, &n);
  for (int i = 0; i < n; ++i) {
    if (devs[i] != nullptr && std::strcmp(devs[i], name) == 0) return true;
  }
  return false;
}

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Extent of everything drawn, in log10 units.
struct Extent {
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -std::numeric_limits<double>::infinity();
  double y_lo = std::numeric_limits<double>::infinity(), y_hi = -std::numeric_limits<double>::infinity();
  void AddX(double tau_s) {
    if (tau_s > 0 && std::isfinite(tau_s)) {
      x_lo = std::min(x_lo, std::log10(tau_s));
      x_hi = std::max(x_hi, std::log10(tau_s));
    }
  }
  void AddY(double v) {
    if (v > 0 && std::isfinite(v)) {
      y_lo = std::min(y_lo, std::log10(v));
      y_hi = std::max(y_hi, std::log10(v));
    }
  }
  bool valid() const { return x_lo <= x_hi && y_lo <= y_hi; }
};

void DrawSeries(const AdevSeries& s, int colour, const char* symbol, double symbol_scale, double line_width) {
  std::vector<double> x, y, lo, hi, xe;
  for (size_t k = 0; k < s.tau_s.size() && k < s.adev_rad_s.size(); ++k) {
    const double a = ToDegPerH(s.adev_rad_s[k]);
    if (!(s.tau_s[k] > 0) || !(a > 0) || !std::isfinite(a)) continue;
    x.push_back(std::log10(s.tau_s[k]));
    y.push_back(std::log10(a));
    if (k < s.lo_rad_s.size() && k < s.hi_rad_s.size()) {
      const double l = ToDegPerH(s.lo_rad_s[k]);
      const double h = ToDegPerH(s.hi_rad_s[k]);
      if (l > 0 && h > l && std::isfinite(h)) {
        xe.push_back(x.back());
        lo.push_back(std::log10(l));
        hi.push_back(std::log10(h));
      }
    }
  }
  if (x.empty()) return;
  plcol0(colour);
  plwidth(line_width);
  pllsty(1);
  if (!xe.empty()) plerry(static_cast<PLINT>(xe.size()), xe.data(), lo.data(), hi.data());
  plschr(0.0, symbol_scale * kTextScale);
  plstring(static_cast<PLINT>(x.size()), x.data(), y.data(), symbol);
}

void DrawModel(const AdevModelCurve& c, const Extent& e, int colour, int style, double width) {
  constexpr int kPoints = 200;
  std::vector<double> x, y;
  for (int i = 0; i < kPoints; ++i) {
    const double lx = e.x_lo + (e.x_hi - e.x_lo) * i / (kPoints - 1);
    const double a = ToDegPerH(CurveAdevRadPerS(c, std::pow(10.0, lx)));
    if (!(a > 0) || !std::isfinite(a)) continue;
    const double ly = std::log10(a);
    if (ly < e.y_lo || ly > e.y_hi) continue;
    x.push_back(lx);
    y.push_back(ly);
  }
  if (x.size() < 2) return;
  plcol0(colour);
  pllsty(style);
  plwidth(width);
  plline(static_cast<PLINT>(x.size()), x.data(), y.data());
  pllsty(1);
}

}  // namespace

double ModelAdevRadPerS(double r_rad2_per_s, double q_rad2_per_s3, double tau_s) {
  const double av = r_rad2_per_s / tau_s + q_rad2_per_s3 * tau_s / 3.0;
  return av > 0 ? std::sqrt(av) : 0.0;
}

double CurveAdevRadPerS(const AdevModelCurve& c, double tau_s) {
  if (c.tau_s.empty()) return ModelAdevRadPerS(c.r_rad2_per_s, c.q_rad2_per_s3, tau_s);
  const size_t n = std::min(c.tau_s.size(), c.adev_rad_s.size());
  if (n == 0 || !(tau_s >= c.tau_s.front()) || !(tau_s <= c.tau_s[n - 1])) return std::nan("");
  size_t k = 1;
  while (k < n - 1 && c.tau_s[k] < tau_s) ++k;
  if (n == 1) return c.adev_rad_s[0];
  const double x0 = std::log(c.tau_s[k - 1]), x1 = std::log(c.tau_s[k]);
  const double y0 = std::log(c.adev_rad_s[k - 1]), y1 = std::log(c.adev_rad_s[k]);
  const double t = x1 > x0 ? (std::log(tau_s) - x0) / (x1 - x0) : 0.0;
  return std::exp(y0 + t * (y1 - y0));
}

Status WriteAllanPlot(const AllanPlotData& data, const std::string& path, const PlotOptions& options) {
  const char* device = nullptr;
  if (EndsWith(path, ".png")) {
    device = "pngcairo";
  } else if (EndsWith(path, ".svg")) {
    device = "svg";
  } else {
    return InvalidArgumentError(path + ": unknown plot format (use a .svg or .png file name)");
  }
  if (data.gyros.empty() && data.virtual_measured.empty()) {
    return InvalidArgumentError(path + ": nothing to plot (no Allan deviation series)");
  }
  if (options.width_px < 200 || options.height_px < 150) {
    return InvalidArgumentError(path + ": plot size too small");
  }
  // PLplot writes the file itself and reports no write errors: it draws into a temporary file in the same
  // folder, which is checked and renamed onto `path` only when complete.
  const std::string tmp_path = path + ".vgyro-tmp-" + std::to_string(::getpid());
  {
    std::ofstream probe(tmp_path, std::ios::binary | std::ios::trunc);
    if (!probe) return NotFoundError(path + ": cannot create the plot file");
  }
  struct TmpGuard {
    const std::string& p;
    bool keep = false;
    ~TmpGuard() {
      if (!keep) ::unlink(p.c_str());
    }
  } guard{tmp_path};
  if (!DriverAvailable(device)) {
    return FailedPreconditionError(std::string("PLplot driver '") + device +
                                   "' is not installed (Debian: plplot-driver-cairo for PNG; svg is built in)");
  }

  // Extent of the data (measured points, bounds); model curves are clipped to it.
  Extent e;
  auto add_series = [&e](const AdevSeries& s) {
    for (size_t k = 0; k < s.tau_s.size() && k < s.adev_rad_s.size(); ++k) {
      e.AddX(s.tau_s[k]);
      e.AddY(ToDegPerH(s.adev_rad_s[k]));
      if (k < s.lo_rad_s.size()) e.AddY(ToDegPerH(s.lo_rad_s[k]));
      if (k < s.hi_rad_s.size()) e.AddY(ToDegPerH(s.hi_rad_s[k]));
    }
  };
  for (const auto& s : data.gyros) add_series(s);
  for (const auto& s : data.virtual_measured) add_series(s);
  if (!e.valid()) return InvalidArgumentError(path + ": no positive, finite Allan deviation to plot");
  // Include the model curves at the ends of the tau range, then round out to nice margins.
  auto add_model = [&e](const AdevModelCurve& c) {
    for (double lx : {e.x_lo, e.x_hi}) {
      const double a = ToDegPerH(CurveAdevRadPerS(c, std::pow(10.0, lx)));
      if (a > 0 && std::isfinite(a)) e.AddY(a);
    }
  };
  for (const auto& c : data.gyro_models) add_model(c);
  for (const auto& c : data.virtual_models) add_model(c);
  e.x_lo = std::floor(e.x_lo * 2.0 - 0.2) / 2.0;
  e.x_hi = std::ceil(e.x_hi * 2.0 + 0.2) / 2.0;
  e.y_lo = std::floor(e.y_lo * 4.0 - 0.1) / 4.0;
  e.y_hi = std::ceil(e.y_hi * 4.0 + 0.1) / 4.0;

  const int ngyro = static_cast<int>(data.gyros.size());
  const bool grey_gyros = ngyro > kMaxColouredGyros;
  const int nvirt = static_cast<int>(data.virtual_measured.size());
  const int first_virtual = kFirstGyro + (grey_gyros ? 0 : ngyro);

  PLINT previous_stream = 0;
  plgstrm(&previous_stream);
  PLINT stream = 0;
  plmkstrm(&stream);
  if (stream < 0) return InternalError("PLplot: no free plot stream");
  plsdev(device);
  plsfnam(tmp_path.c_str());
  plspage(0.0, 0.0, options.width_px, options.height_px, 0, 0);
  // cmap0 holds 16 colours by default: make room for every series (8 gyros and 6 fusers need 18 slots).
  plscmap0n(std::max(16, first_virtual + nvirt));
  plscolbg(255, 255, 255);
  plinit();
  plscol0(kBackground, 255, 255, 255);
  plscol0(kForeground, 0, 0, 0);
  plscol0(kGrid, 215, 215, 215);
  plscol0(kGyroGrey, 170, 170, 170);
  if (!grey_gyros) {
    for (int i = 0; i < ngyro; ++i) {
      const Rgb c = Lighten(SeriesColour(kGyroPalette, kGyroPaletteSize, i), kLighten);
      plscol0(kFirstGyro + i, c.r, c.g, c.b);
    }
  }
  for (int i = 0; i < nvirt; ++i) {
    const Rgb c = SeriesColour(kVirtualPalette, kVirtualPaletteSize, i);
    plscol0(first_virtual + i, c.r, c.g, c.b);
  }
  plfont(1);
  pladv(0);
  // Plot on the left, legend on the right.
  plvpor(0.07, 0.70, 0.09, 0.91);
  plwind(e.x_lo, e.x_hi, e.y_lo, e.y_hi);
  plschr(0.0, kTextScale);
  plcol0(kGrid);
  plwidth(1.0);
  plbox("ghlt", 0.0, 0, "ghlt", 0.0, 0);
  plcol0(kForeground);
  plwidth(1.5);
  plbox("bcnstl", 0.0, 0, "bcnstlv", 0.0, 0);
  pllab("averaging time #gt [s]", "Allan deviation [deg/h]", "");
  plschr(0.0, 1.2 * kTextScale);
  plmtex("t", 2.6, 0.5, 0.5, data.title.c_str());

  // Legend entries, collected while drawing.
  std::vector<std::string> text;
  std::vector<PLINT> opts, line_colours, line_styles, symbol_colours, symbol_numbers, text_colours;
  std::vector<double> line_widths, symbol_scales;
  std::vector<std::string> symbols;
  auto legend = [&](const std::string& label, int colour, bool line, double width, int style, const char* symbol,
                    double symbol_scale) {
    text.push_back(label);
    opts.push_back((line ? PL_LEGEND_LINE : 0) | (symbol != nullptr ? PL_LEGEND_SYMBOL : 0));
    line_colours.push_back(colour);
    line_styles.push_back(style);
    line_widths.push_back(width);
    symbol_colours.push_back(colour);
    symbol_scales.push_back(symbol_scale * kLegendSymbolScale);
    symbol_numbers.push_back(symbol != nullptr ? 1 : 0);
    symbols.push_back(symbol != nullptr ? symbol : "");
    text_colours.push_back(kForeground);
  };

  constexpr const char* kGyroSymbol = "\u25CB";     // open circle
  constexpr const char* kVirtualSymbol = "\u25CF";  // filled circle
  for (int i = 0; i < ngyro; ++i) {
    const int colour = grey_gyros ? kGyroGrey : kFirstGyro + i;
    if (i < static_cast<int>(data.gyro_models.size())) DrawModel(data.gyro_models[i], e, colour, 1, 1.2);
    DrawSeries(data.gyros[i], colour, kGyroSymbol, 0.9, 1.0);
    if (!grey_gyros) {
      const bool has_model = i < static_cast<int>(data.gyro_models.size());
      legend(data.gyros[i].label + (has_model ? ": measured, fit" : ": measured"), colour, has_model, 1.2, 1, kGyroSymbol, 0.9);
    }
  }
  if (grey_gyros) legend(std::to_string(ngyro) + " gyros: measured, fit", kGyroGrey, true, 1.2, 1, kGyroSymbol, 0.9);
  for (int i = 0; i < nvirt; ++i) {
    const int colour = first_virtual + i;
    if (i < static_cast<int>(data.virtual_models.size())) DrawModel(data.virtual_models[i], e, colour, 1, 3.0);
    DrawSeries(data.virtual_measured[i], colour, kVirtualSymbol, 1.1, 1.8);
    const bool has_model = i < static_cast<int>(data.virtual_models.size());
    legend(data.virtual_measured[i].label + (has_model ? ": measured, predicted" : ": measured"), colour, has_model, 3.0, 1,
           kVirtualSymbol, 1.1);
  }

  std::vector<const char*> text_ptr, symbol_ptr;
  for (const auto& t : text) text_ptr.push_back(t.c_str());
  for (const auto& s : symbols) symbol_ptr.push_back(s.c_str());
  const PLINT n = static_cast<PLINT>(text.size());
  std::vector<PLINT> box_colours(n, 0), box_patterns(n, 0);
  std::vector<double> box_scales(n, 1.0), box_widths(n, 1.0);
  double legend_w = 0.0, legend_h = 0.0;
  plschr(0.0, kTextScale);
  pllegend(&legend_w, &legend_h, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX,
           PL_POSITION_RIGHT | PL_POSITION_TOP | PL_POSITION_INSIDE | PL_POSITION_SUBPAGE, 0.01, 0.07, 0.05,
           kBackground, kForeground, 1, 0, 0, n, opts.data(), 1.0, kLegendTextScale, 2.0, 0.0, text_colours.data(), text_ptr.data(),
           box_colours.data(), box_patterns.data(), box_scales.data(), box_widths.data(), line_colours.data(),
           line_styles.data(), line_widths.data(), symbol_colours.data(), symbol_scales.data(), symbol_numbers.data(),
           symbol_ptr.data());
  // How to read it, under the legend.
  plschr(0.0, 0.8 * kTextScale);
  plcol0(kForeground);
  plmtex("t", 1.2, 0.5, 0.5, "points: measured ADEV with 68 % confidence bars; lines: fitted (gyros) and predicted (virtual gyros) model");
  plend1();
  plsstrm(previous_stream);
  struct stat st;
  if (::stat(tmp_path.c_str(), &st) != 0 || st.st_size == 0) {
    return DataLossError(path + ": the plot could not be written (PLplot produced no output)");
  }
  if (::rename(tmp_path.c_str(), path.c_str()) != 0) {
    return DataLossError(path + ": cannot rename the finished plot into place: " + std::strerror(errno));
  }
  guard.keep = true;
  return OkStatus();
}

}  // namespace vgyro::tools
