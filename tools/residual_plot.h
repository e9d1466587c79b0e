// tools/residual_plot.h: the standardized Allan-covariance residuals of a fit (model adequacy,
// calib/adequacy.h) as a PLplot figure: z against tau (log axis), one coloured line per gyro's Allan
// variance, grey points for the cross pairs, dashed lines at +-2 and the scales left out of the fit
// marked at the bottom. Written by `vgyro calibrate --report DIR` as DIR/residuals.svg and .png.
//
// Example:
//   VGYRO_RETURN_IF_ERROR(WriteResidualPlot(model.fit_info().adequacy, model.gyro_names(), "out/residuals.png"));
#ifndef VGYRO_TOOLS_RESIDUAL_PLOT_H_
#define VGYRO_TOOLS_RESIDUAL_PLOT_H_

#include <string>
#include <vector>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

// Format from the extension (".svg" or ".png"). kInvalidArgument when there are no residuals,
// kFailedPrecondition when the PLplot driver is missing, kNotFound when the file cannot be created.
Status WriteResidualPlot(const ModelAdequacyInfo& adequacy, const std::vector<std::string>& gyro_names,
                         const std::string& path);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_RESIDUAL_PLOT_H_
