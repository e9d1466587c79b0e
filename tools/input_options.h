// tools/input_options.h: the common input options of the record-reading subcommands (INTERFACES.md):
// --sample-rate HZ, --rate-unit rad/s|deg/s|deg/h, --input rate|angle, --columns a,b,c.
// "-" as the input path reads standard input (the record reader handles it).
//
// Example:
//   InputArgs in;
//   AddInputOptions(sub, &in);                  // in the Register* function
//   auto rec = ReadInput(path, in);             // in the callback: StatusOr<GyroRecord>
#ifndef VGYRO_TOOLS_INPUT_OPTIONS_H_
#define VGYRO_TOOLS_INPUT_OPTIONS_H_

#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "vgyro/core/gyro_record.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/status.h"

namespace vgyro::tools {

struct InputArgs {
  double sample_rate_hz = 0.0;
  std::string rate_unit = "rad/s";
  std::string input = "rate";
  std::vector<std::string> columns;
  std::int64_t max_record_bytes = ReadOptions().max_record_bytes;  // a command's --max-memory, where it has one
};

// Adds the four options to a subcommand; the values are checked by CLI11 (exit 2 when malformed).
void AddInputOptions(CLI::App* app, InputArgs* args);

// kInvalidArgument for a value that CLI11 could not check (the unit).
StatusOr<ReadOptions> ToReadOptions(const InputArgs& args);

// Reads the whole record, as rate (angle input is differenced). Progress (a stage line) on stderr when
// `progress` and the reading takes long; the timing summary (gaps, jitter) is printed to stderr when it
// reports anything unusual, never silently dropped.
StatusOr<GyroRecord> ReadInput(const std::string& path, const InputArgs& args, bool progress);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_INPUT_OPTIONS_H_
