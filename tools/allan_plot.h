// tools/allan_plot.h: the Allan-deviation plot of an array and its virtual gyros (PLplot, SVG and PNG).
//
// Log-log axes: tau [s] against ADEV [deg/h]. Drawn:
//   - every gyro's measured ADEV as points with vertical bars for its 68 % confidence bounds,
//   - every gyro's fitted model curve ADEV(tau) = sqrt(R/tau + Q tau/3) in the same colour (thin),
//   - every virtual gyro (fused output): its measured ADEV (bold markers) and its predicted curve
//     sqrt(c'Rc/tau + c'Qc tau/3) (bold line), in a second, stronger palette.
// Inputs are SI (tau in s, ADEV in rad/s, R in rad^2/s, Q in rad^2/s^3); the plot converts to deg/h.
// PLplot lives only here (tools layer): the library layers never depend on it.
//
// Example:
//   AllanPlotData plot;
//   plot.title = "6-gyro array";
//   plot.gyros.push_back({"g0", tau_s, adev, lo, hi});
//   plot.gyro_models.push_back({"g0 fit", R00, Q00});
//   VGYRO_RETURN_IF_ERROR(WriteAllanPlot(plot, "out/allan.png"));   // format from the extension
#ifndef VGYRO_TOOLS_ALLAN_PLOT_H_
#define VGYRO_TOOLS_ALLAN_PLOT_H_

#include <string>
#include <vector>

#include "vgyro/core/status.h"

namespace vgyro::tools {

// Measured Allan deviation of one signal.
struct AdevSeries {
  std::string label;
  std::vector<double> tau_s;
  std::vector<double> adev_rad_s;
  std::vector<double> lo_rad_s;  // 68 % lower bound (may be empty: no error bars)
  std::vector<double> hi_rad_s;  // 68 % upper bound
};

// A white-noise + random-walk model curve sqrt(R/tau + Q tau/3), or, when tau_s is not empty, the
// tabulated curve (tau_s increasing, adev_rad_s > 0; log-log interpolation, nothing drawn outside it),
// e.g. the Kalman filter's exact predicted curve (vgyro/filters/kalman_allan.h).
struct AdevModelCurve {
  std::string label;
  double r_rad2_per_s = 0.0;
  double q_rad2_per_s3 = 0.0;
  std::vector<double> tau_s = {};
  std::vector<double> adev_rad_s = {};
};
// The curve's ADEV at tau, rad/s (NaN outside a tabulated curve's range).
double CurveAdevRadPerS(const AdevModelCurve& c, double tau_s);

struct AllanPlotData {
  std::string title;
  std::vector<AdevSeries> gyros;               // individual gyros
  std::vector<AdevModelCurve> gyro_models;     // their fits, same order (and colour) as gyros
  std::vector<AdevSeries> virtual_measured;    // fused outputs
  std::vector<AdevModelCurve> virtual_models;  // their predicted curves, same order as virtual_measured
};

struct PlotOptions {
  int width_px = 1400;
  int height_px = 900;
};

// Writes the plot to `path`; the format comes from its extension: ".svg" or ".png".
// kInvalidArgument for an unknown extension or empty data, kNotFound when the file cannot be
// created, kFailedPrecondition when the PLplot driver is not installed.
Status WriteAllanPlot(const AllanPlotData& data, const std::string& path, const PlotOptions& options = {});

// ADEV of the model at tau: sqrt(R/tau + Q tau/3), rad/s.
double ModelAdevRadPerS(double r_rad2_per_s, double q_rad2_per_s3, double tau_s);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_ALLAN_PLOT_H_
