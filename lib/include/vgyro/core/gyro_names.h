// vgyro/core/gyro_names.h: the default name of a gyro, the one home of the rule (issue 15 item 3).
//
// A record, an Allan set or a model that carries no name for gyro i (0-based) calls it "g<i>": g0, g1, ...
// Every layer that shows a gyro without a name uses these functions, so the fallback is the same everywhere.
#ifndef VGYRO_CORE_GYRO_NAMES_H_
#define VGYRO_CORE_GYRO_NAMES_H_

#include <cstdint>
#include <string>
#include <vector>

namespace vgyro {

// "g" followed by the decimal index: DefaultGyroName(0) == "g0".
std::string DefaultGyroName(std::int64_t index);

// DefaultGyroName(0 .. count - 1); empty for count <= 0.
std::vector<std::string> DefaultGyroNames(std::int64_t count);

// names[index] when 0 <= index < names.size(), else DefaultGyroName(index).
std::string GyroNameOr(const std::vector<std::string>& names, std::int64_t index);

}  // namespace vgyro

#endif  // VGYRO_CORE_GYRO_NAMES_H_
