// tools/cli_main.h: the vgyro command line as functions, so that tests and the command-line fuzzer
// (tests/fuzz/fuzz_cli.cc) can build the same app as the executable.
//
// Main() guards the run: closed standard streams are reopened on /dev/null (writes to a closed stdout fail
// loudly), SIGPIPE is ignored (EPIPE is a reported write error), an unknown subcommand is a usage error
// (exit 2, also with --help), and every exception that could escape (std::bad_alloc, json errors) becomes
// a message and an exit code (3; 1 for an internal error) instead of an abort.
#ifndef VGYRO_TOOLS_CLI_MAIN_H_
#define VGYRO_TOOLS_CLI_MAIN_H_

#include <CLI/CLI.hpp>

#include "commands.h"
#include "vgyro/core/status.h"

namespace vgyro::tools {

// Adds every subcommand to `app`; their callbacks set *result.
void BuildApp(CLI::App& app, int* result);
// kInvalidArgument when the first non-option word is not a subcommand of `app`.
Status CheckSubcommandName(CLI::App& app, int argc, const char* const* argv);
int Main(int argc, char** argv);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CLI_MAIN_H_
