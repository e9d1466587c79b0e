// lib/internal/json_strict.h (internal, header-only, not installed): JSON text to a value, noting the first
// key that appears twice in one object (nlohmann would keep the last one silently). Shared by the binary
// record's sidecar (lib/src/binary_reader.cc, vgyro::io) and the model JSON (models/src/model_io.cc,
// vgyro::models); each words the duplicate-key error itself. Target vgyro_json_strict (lib/CMakeLists.txt),
// linked only inside the build tree, so that no installed header needs JSON.
#ifndef VGYRO_LIB_INTERNAL_JSON_STRICT_H_
#define VGYRO_LIB_INTERNAL_JSON_STRICT_H_

#include <algorithm>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "vgyro/core/status.h"

namespace vgyro::internal {

// kInvalidArgument "SOURCE: not valid JSON (...)" when the text does not parse; else the value, with
// *duplicate the first key seen twice in one object (empty when there is none).
inline StatusOr<nlohmann::json> ParseJsonNotingDuplicates(const std::string& text, const std::string& source,
                                                          std::string* duplicate) {
  duplicate->clear();
  std::vector<std::vector<std::string>> keys;  // the keys seen so far, one list per open object
  nlohmann::json::parser_callback_t cb = [&](int /*depth*/, nlohmann::json::parse_event_t event,
                                             nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    if (event == E::object_start) {
      keys.emplace_back();
    } else if (event == E::object_end) {
      if (!keys.empty()) keys.pop_back();
    } else if (event == E::key && !keys.empty()) {
      const std::string k = parsed.get<std::string>();
      auto& seen = keys.back();
      if (std::find(seen.begin(), seen.end(), k) != seen.end()) {
        if (duplicate->empty()) *duplicate = k;
      } else {
        seen.push_back(k);
      }
    }
    return true;
  };
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text, cb);
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for a number overflow
    return InvalidArgumentError(source + ": not valid JSON (" + e.what() + ")");
  }
  return j;
}

}  // namespace vgyro::internal

#endif  // VGYRO_LIB_INTERNAL_JSON_STRICT_H_
