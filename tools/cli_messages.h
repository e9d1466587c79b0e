// tools/cli_messages.h: library error messages in the command line's words.
//
// The library layers name the API field a message is about (e.g. "ReadOptions::sample_rate_hz"); the
// command line shows the flag that sets that field instead ("--sample-rate"). ReportError (commands.h)
// applies this to every error it prints. A field with no flag is left as it is.
//
// Example:
//   CliMessage("r.csv: no header, so the sample rate must be given (ReadOptions::sample_rate_hz)")
//     == "r.csv: no header, so the sample rate must be given (--sample-rate)"
#ifndef VGYRO_TOOLS_CLI_MESSAGES_H_
#define VGYRO_TOOLS_CLI_MESSAGES_H_

#include <string>

namespace vgyro::tools {

std::string CliMessage(const std::string& library_message);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_CLI_MESSAGES_H_
