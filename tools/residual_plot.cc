#include "residual_plot.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include <plplot.h>

#include "vgyro/core/gyro_names.h"

namespace vgyro::tools {
namespace {

bool HasDriver(const char* name) {
  std::vector<const char*> menu(128), devs(128);
  const char** m = menu.data();
  const char** d = devs.data();
  int n = static_cast<int>(menu.size());
  plgDevs(&m, &d, &n);
  for (int i = 0; i < n; ++i) {
    if (d[i] != nullptr && std::strcmp(d[i], name) == 0) return true;
  }
  return false;
}

constexpr int kPalette[][3] = {{31, 119, 180}, {255, 127, 14}, {44, 160, 44},  {214, 39, 40},  {148, 103, 189},
                               {140, 86, 75},  {227, 119, 194}, {127, 127, 127}, {188, 189, 34}, {23, 190, 207}};

}  // namespace

Status WriteResidualPlot(const ModelAdequacyInfo& a, const std::vector<std::string>& names, const std::string& path) {
  const size_t K = a.residual_tau_s.size();
  if (K == 0 || a.residual_z.empty()) return InvalidArgumentError(path + ": no residuals to plot");
  const char* device = nullptr;
  if (path.size() >= 4 && path.compare(path.size() - 4, 4, ".png") == 0) device = "pngcairo";
  if (path.size() >= 4 && path.compare(path.size() - 4, 4, ".svg") == 0) device = "svg";
  if (device == nullptr) return InvalidArgumentError(path + ": unknown plot format (use .svg or .png)");
  {
    std::ofstream probe(path, std::ios::binary | std::ios::trunc);
    if (!probe) return NotFoundError(path + ": cannot create the plot file");
  }
  if (!HasDriver(device)) return FailedPreconditionError(std::string("PLplot driver '") + device + "' is not installed");

  double zmax = 3.0;
  for (const auto& row : a.residual_z) {
    for (double z : row) {
      if (std::isfinite(z)) zmax = std::max(zmax, std::fabs(z));
    }
  }
  zmax = std::min(std::ceil(zmax * 1.1), 50.0);
  std::vector<double> x(K);
  for (size_t k = 0; k < K; ++k) x[k] = std::log10(a.residual_tau_s[k]);
  double x_lo = x.front(), x_hi = x.back();
  for (double t : a.excluded_tau_s) {
    x_lo = std::min(x_lo, std::log10(t));
    x_hi = std::max(x_hi, std::log10(t));
  }
  x_lo = std::floor(x_lo * 2.0 - 0.2) / 2.0;
  x_hi = std::ceil(x_hi * 2.0 + 0.2) / 2.0;

  PLINT previous = 0, stream = 0;
  plgstrm(&previous);
  plmkstrm(&stream);
  if (stream < 0) return InternalError("PLplot: no free plot stream");
  plsdev(device);
  plsfnam(path.c_str());
  plspage(0.0, 0.0, 1400, 800, 0, 0);
  plscolbg(255, 255, 255);
  plinit();
  plscol0(0, 255, 255, 255);
  plscol0(1, 0, 0, 0);
  plscol0(2, 200, 200, 200);
  plscol0(3, 160, 160, 160);
  for (int i = 0; i < 10; ++i) plscol0(4 + i, kPalette[i][0], kPalette[i][1], kPalette[i][2]);
  plfont(1);
  pladv(0);
  plvpor(0.07, 0.80, 0.10, 0.90);
  plwind(x_lo, x_hi, -zmax, zmax);
  plschr(0.0, 0.62);
  plcol0(1);
  plbox("bcnstl", 0.0, 0, "bcnstv", 0.0, 0);
  pllab("averaging time #gt [s]", "standardized residual z", "");
  std::ostringstream title;
  title.precision(4);
  title << "Allan-covariance residuals: " << a.verdict << " (chi2 = " << a.chi2 << ", dof " << a.dof
        << ", p = " << a.p_value << ")";
  plmtex("t", 2.0, 0.5, 0.5, title.str().c_str());
  // Reference lines.
  const double xs[2] = {x_lo, x_hi};
  double ys[2] = {0.0, 0.0};
  plcol0(3);
  plline(2, xs, ys);
  pllsty(2);
  for (double level : {-2.0, 2.0}) {
    ys[0] = ys[1] = level;
    plline(2, xs, ys);
  }
  pllsty(1);
  // Cross pairs: grey points; Allan variances: coloured lines with points.
  std::vector<double> z(K);
  for (size_t p = 0; p < a.residual_z.size() && p < a.residual_pairs.size(); ++p) {
    const auto& pair = a.residual_pairs[p];
    if (pair.size() != 2 || a.residual_z[p].size() != K) continue;
    for (size_t k = 0; k < K; ++k) z[k] = std::clamp(a.residual_z[p][k], -zmax, zmax);
    if (pair[0] != pair[1]) {
      plcol0(3);
      plschr(0.0, 0.4);
      plstring(static_cast<PLINT>(K), x.data(), z.data(), "#(728)");
    }
  }
  int drawn = 0;
  std::vector<PLINT> opt, colors, lcolors, styles;
  std::vector<PLFLT> widths, sscales;
  std::vector<PLINT> snum, scolors;
  std::vector<std::string> texts;
  std::vector<const char*> text_ptrs, symbols;
  for (size_t p = 0; p < a.residual_z.size() && p < a.residual_pairs.size(); ++p) {
    const auto& pair = a.residual_pairs[p];
    if (pair.size() != 2 || pair[0] != pair[1] || a.residual_z[p].size() != K) continue;
    for (size_t k = 0; k < K; ++k) z[k] = std::clamp(a.residual_z[p][k], -zmax, zmax);
    const int col = 4 + (drawn % 10);
    plcol0(col);
    plwidth(2.0);
    plline(static_cast<PLINT>(K), x.data(), z.data());
    plschr(0.0, 0.6);
    plstring(static_cast<PLINT>(K), x.data(), z.data(), "#(840)");
    plwidth(1.0);
    const int i = pair[0];
    texts.push_back(GyroNameOr(names, i));
    opt.push_back(PL_LEGEND_LINE);
    lcolors.push_back(col);
    styles.push_back(1);
    widths.push_back(2.0);
    colors.push_back(1);
    ++drawn;
  }
  // Scales left out of the fit: marks along the bottom.
  if (!a.excluded_tau_s.empty()) {
    std::vector<double> ex, ey;
    for (double t : a.excluded_tau_s) {
      ex.push_back(std::log10(t));
      ey.push_back(-zmax * 0.95);
    }
    plcol0(13);
    plschr(0.0, 0.8);
    plstring(static_cast<PLINT>(ex.size()), ex.data(), ey.data(), "x");
    plcol0(1);
    plschr(0.0, 0.5);
    plmtex("b", 5.0, 0.0, 0.0, "x at the bottom: scales left out of the fit (spectral lines, short-tau coloured noise)");
  }
  if (drawn > 0) {
    for (const auto& t : texts) text_ptrs.push_back(t.c_str());
    std::vector<PLINT> box_colors(texts.size(), 0), box_patterns(texts.size(), 0);
    std::vector<PLFLT> box_scales(texts.size(), 0.0), box_widths(texts.size(), 0.0);
    std::vector<PLINT> sym_colors(texts.size(), 0), sym_numbers(texts.size(), 0);
    std::vector<PLFLT> sym_scales(texts.size(), 0.0);
    std::vector<const char*> syms(texts.size(), "");
    PLFLT lw = 0.0, lh = 0.0;
    plschr(0.0, 0.55);
    pllegend(&lw, &lh, PL_LEGEND_BACKGROUND | PL_LEGEND_BOUNDING_BOX, PL_POSITION_RIGHT | PL_POSITION_OUTSIDE, 0.02,
             0.0, 0.1, 0, 1, 1, 0, 0, static_cast<PLINT>(texts.size()), opt.data(), 1.0, 0.6, 1.5, 1.0, colors.data(),
             text_ptrs.data(), box_colors.data(), box_patterns.data(), box_scales.data(), box_widths.data(),
             lcolors.data(), styles.data(), widths.data(), sym_colors.data(), sym_scales.data(), sym_numbers.data(),
             syms.data());
  }
  plend1();
  plsstrm(previous);
  return OkStatus();
}

}  // namespace vgyro::tools
