#include "cli_messages.h"

#include <utility>

namespace vgyro::tools {

std::string CliMessage(const std::string& library_message) {
  // API field (as the library writes it) -> the flag; longer forms first.
  static const std::pair<const char*, const char*> kFlags[] = {
      {"ReadOptions::sample_rate_hz = ", "--sample-rate "},  // "ReadOptions::sample_rate_hz = 50 Hz ..."
      {"ReadOptions::sample_rate_hz", "--sample-rate"},
      {"ReadOptions::allow_missing", "`vgyro fuse --allow-missing`"},
      {"ReadOptions::columns", "--columns"},
      {"JointFitOptions::full_r", "--full-r"},
      {"WhittleOptions::full_r", "--full-r"},
      {"WhittleOptions::select_r = false", "--diagonal-r"},
  };
  std::string out = library_message;
  for (const auto& [field, flag] : kFlags) {
    const std::string f = field;
    for (size_t pos = out.find(f); pos != std::string::npos; pos = out.find(f, pos)) {
      out.replace(pos, f.size(), flag);
      pos += std::string(flag).size();
    }
  }
  return out;
}

}  // namespace vgyro::tools
