// Subcommands of the vgyro tool. Each Register* adds its subcommand to the app and sets
// *result when it runs (0 success, 2 usage, 3 bad input data, 4 data cannot support the result).
#ifndef VGYRO_TOOLS_COMMANDS_H_
#define VGYRO_TOOLS_COMMANDS_H_

#include <CLI/CLI.hpp>

#include "vgyro/core/status.h"

namespace vgyro::tools {

inline constexpr int kExitOk = 0;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitBadInput = 3;
inline constexpr int kExitUnsupported = 4;

// Maps a Status to the exit codes of INTERFACES.md and prints it to stderr.
int ReportError(const Status& status);

void RegisterSimulate(CLI::App& app, int* result);
void RegisterDemo(CLI::App& app, int* result);
void RegisterCompare(CLI::App& app, int* result);
void RegisterAllan(CLI::App& app, int* result);
void RegisterCalibrate(CLI::App& app, int* result);
void RegisterFuse(CLI::App& app, int* result);
void RegisterAlign(CLI::App& app, int* result);   // cmd_imu.cc
void RegisterPlan(CLI::App& app, int* result);    // cmd_plan.cc
void RegisterValidate(CLI::App& app, int* result);  // cmd_validate.cc


}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_COMMANDS_H_
