// tools/safety.h: guards shared by the subcommands against data loss (docs/bad_input.md, "Data loss").
//
// - CheckDistinctPaths: an output on the same file as an input (device + inode when both exist, else the
//   normalized path), or two outputs on one path, is a usage error before anything is opened.
// - Interrupts: the streaming commands (fuse, simulate) install a SIGINT/SIGTERM handler that only sets a
//   flag; they poll it between chunks, stop with complete rows, say so, and exit non-zero.
#ifndef VGYRO_TOOLS_SAFETY_H_
#define VGYRO_TOOLS_SAFETY_H_

#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>

#include "vgyro/core/status.h"

namespace vgyro::tools {

struct NamedPath {
  std::string option;  // e.g. "-o", "--kalibr", "input"
  std::string path;    // empty: not given
};

// kInvalidArgument naming both options when two paths are the same file. Binary records also bring their
// sidecar (<path>.json) into the comparison.
Status CheckDistinctPaths(const std::vector<NamedPath>& inputs, const std::vector<NamedPath>& outputs);

// Limit on one chunk of a streaming command (g x K doubles, plus the fuser's work space of the same
// order): kChunkBytesLimit. kInvalidArgument naming the option when K g 8 bytes exceed it.
inline constexpr long long kChunkBytesLimit = 1LL << 30;  // 1 GiB
Status CheckChunkMemory(const std::string& option, long long epochs, int gyros);

// A whole-record read refused for its size names the library's limit (ReadOptions::max_record_bytes); the
// commands that read whole records translate it to their option, --max-memory MIB. Other statuses unchanged.
Status WithMemoryFlag(const Status& status);

// CLI11 validators for floating-point options: the number must be finite (no nan, inf, or a value beyond
// the double range) and >= 0 (FiniteNonNegative) or > 0 (FinitePositive).
extern const CLI::Validator FiniteNonNegative;
extern const CLI::Validator FinitePositive;

void InstallInterruptHandler();
// The signal that arrived (SIGINT, SIGTERM), or 0.
int InterruptSignal();

// Exit code of an interrupted run.
inline constexpr int kExitInterrupted = 1;

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_SAFETY_H_
