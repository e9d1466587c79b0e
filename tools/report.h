// tools/report.h: report folders (--report DIR, and `vgyro demo`): the Allan plot as SVG and PNG and a
// Markdown page (report.md) with the tables and the plot.
//
//   DIR/allan.svg, DIR/allan.png   the Allan-deviation plot (allan_plot.h)
//   DIR/report.md                  title, the Markdown body given by the caller, the plot, file list
//
// Example:
//   VGYRO_RETURN_IF_ERROR(WriteReport("out", "Comparison", ComparisonMarkdown(rep), ComparisonPlot(rep, model, "")));
#ifndef VGYRO_TOOLS_REPORT_H_
#define VGYRO_TOOLS_REPORT_H_

#include <string>
#include <vector>

#include "allan_plot.h"
#include "vgyro/allan/allan.h"
#include "vgyro/calib/allan_types.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

// Creates DIR (and parents) when missing. kNotFound when it cannot be created.
Status EnsureDirectory(const std::string& dir);

// Writes DIR/allan.svg, DIR/allan.png and DIR/report.md. `extra_files` are listed at the end of the
// page (names relative to DIR, e.g. "model_joint.json").
Status WriteReport(const std::string& dir, const std::string& title, const std::string& body_markdown,
                   const AllanPlotData& plot, const std::vector<std::string>& extra_files = {});

// Markdown tables of a fitted model: per gyro ARW and RRW in datasheet units with standard errors
// (from the model's fit block when present) and whether RRW is identified; the white-noise
// correlation matrix; the drift (Q) correlation matrix; the predicted noise and weights of every
// fuser that the model supports.
std::string ModelMarkdown(const ArrayNoiseModel& model);

// The Allan plot of a calibration: measured ADEV of every gyro of `set` (68 % bounds under the model),
// the model's per-gyro curves, and the predicted curves of the average and OLC virtual gyros.
AllanPlotData CalibrationPlot(const AllanCovarianceSet& set, const ArrayNoiseModel& model, const std::string& title);

// The measured ADEV of gyro i of `set` as a plot series named `label`: per scale sqrt(max(AV, 0)) and, when
// `bounds` is ok, its 68 % bounds (AllanConfidenceBounds).
AdevSeries GyroAdevSeries(std::string label, const AllanCovarianceSet& set,
                          const StatusOr<AllanDeviationBounds>& bounds, int i);

// Correlation matrix M_ij / sqrt(M_ii M_jj) (0 where a diagonal entry is 0).
Eigen::MatrixXd CorrelationMatrix(const Eigen::MatrixXd& m);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_REPORT_H_
