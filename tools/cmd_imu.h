// The virtual-IMU parts of the tool (issue 18): `vgyro fuse --array A.json` (3-axis output, optional fault
// detection and Kalibr yaml) and `vgyro align`. docs/array_description.md, docs/tool.md.
#ifndef VGYRO_TOOLS_CMD_IMU_H_
#define VGYRO_TOOLS_CMD_IMU_H_

#include <cstdint>
#include <string>

#include <CLI/CLI.hpp>

#include "vgyro/filters/fuser.h"

namespace vgyro::tools {

struct ImuFuseArgs {
  std::string input, model_path, array_path, out, kalibr;
  FuserOptions fuser;
  double sample_rate_hz = 0.0;
  std::string rate_unit = "rad/s";
  std::int64_t chunk = 65536;
  int precision = 17;
  bool quiet = false;
  bool allow_missing = false;
  bool fdi = false;            // add parity-space fault-detection columns
  bool fdi_exclude = false;    // exclude an isolated gyro from then on
  double fdi_false_alarm = 1e-6;
  int fdi_window = 16;
  bool allow_misfit = false;       // fuse from a misfit / unidentified model anyway (model_guard.h)
  bool skip_noise_check = false;   // skip the record-vs-model white-noise level check (column_match.h)
};

// Runs the 3-axis fusion; returns the exit code.
int RunFuseImu(const ImuFuseArgs& a);

void RegisterAlign(CLI::App& app, int* result);

// The demo's virtual-IMU section: a simulated board of 4 randomly mounted 3-axis IMUs (correlated noise
// inside each chip) fused by average, olc and kalman; predicted and measured drift per axis. Plain text.
StatusOr<std::string> VirtualImuDemoSection(std::uint64_t seed);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CMD_IMU_H_
