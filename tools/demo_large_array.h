// `vgyro demo`'s large-array section (issue 16): a 28-gyro array whose drift is dominated by two common factors
// (ReferenceLargeArrayModel, correlated white noise), simulated, calibrated by the default joint fit, the joint fit
// with a full R, the same with the Q structure selected (factor or full) and the spectral maximum-likelihood fit
// (its defaults: Q structure and R selected), and the drift gain each calibration realizes under the true model,
// against the gain the true model's weights give (about 40 at 28 gyros). docs/tool.md.
#ifndef VGYRO_TOOLS_DEMO_LARGE_ARRAY_H_
#define VGYRO_TOOLS_DEMO_LARGE_ARRAY_H_

#include <cstdint>
#include <functional>
#include <string>

#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"
#include "vgyro/models/array_noise_model.h"

namespace vgyro::tools {

// The demo's records: `samples` epochs of `model` (ArraySimulator, default options, `seed`), generated in steps of
// 65536 epochs with a progress line `what` on standard error when `progress`.
StatusOr<GyroRecord> SimulateDemoRecord(const ArrayNoiseModel& model, std::int64_t samples, std::uint64_t seed,
                                        const std::string& what, bool progress);

struct LargeArrayDemoOptions {
  int num_gyros = 28;
  std::int64_t samples = std::int64_t{1} << 21;  // at 100 Hz: 5.8 h
  std::uint64_t seed = 1;
  bool progress = true;
  // When not empty: the true model (large_model_true.json) and each calibration's model (large_model_<method>.json)
  // are written into this directory, for `vgyro simulate` / `calibrate` / `compare --truth` (docs/tool.md).
  std::string out_dir;
};

// The section as plain text (a table and its legend). A calibration that fails is a row saying why; the section
// itself fails only when the simulation does (or the options are out of range: kInvalidArgument).
StatusOr<std::string> LargeArrayDemoSection(const LargeArrayDemoOptions& options);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_DEMO_LARGE_ARRAY_H_
