// tools/model_guard.h: fusion only from an adequate, identified model (issue 12 item 4).
//
// `vgyro fuse`, `vgyro compare` and `--kalibr` (calibrate and compare) refuse, by default, a model whose
// fit block says it is a misfit (fit.adequacy.verdict = "misfit") or that some gyro's rate random walk is
// not identified (fit.identified[i].rrw = false): exit 4, the message naming the file, the finding and the
// override. With --allow-misfit they go on, warn on standard error, and the outputs carry the flag
// (compare JSON key "model_override", the Kalibr yaml's header comment, the fuse summary).
// Models without a fit block (hand-written, simulated truths) have nothing to refuse.
//
// Example:
//   VGYRO_RETURN_IF_ERROR(CheckModelForFusion(model, path, allow_misfit, "vgyro fuse"));
//   const std::string flag = ModelOverrideFlag(model);   // "" or e.g. "misfit,rrw-not-identified"
#ifndef VGYRO_TOOLS_MODEL_GUARD_H_
#define VGYRO_TOOLS_MODEL_GUARD_H_

#include <string>

#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

// "" when the model may be used; else the findings joined by ',': "misfit", "rrw-not-identified".
std::string ModelOverrideFlag(const ArrayNoiseModel& model);

// One sentence describing the findings (chi2, p, the gyros without RRW), for messages.
std::string ModelOverrideReason(const ArrayNoiseModel& model);

// OK when ModelOverrideFlag is empty. Otherwise: with allow, a warning on standard error and OK;
// without, kOutOfRange (exit 4) naming the file, the finding and --allow-misfit. `used_option` is the
// option the warning names as the one that allowed it (validate also accepts --allow-unidentified).
Status CheckModelForFusion(const ArrayNoiseModel& model, const std::string& path, bool allow, const std::string& command,
                           const std::string& used_option = "--allow-misfit");

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_MODEL_GUARD_H_
