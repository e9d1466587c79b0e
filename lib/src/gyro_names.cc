// The default gyro name (vgyro/core/gyro_names.h).
#include "vgyro/core/gyro_names.h"

namespace vgyro {

std::string DefaultGyroName(std::int64_t index) { return "g" + std::to_string(index); }

std::vector<std::string> DefaultGyroNames(std::int64_t count) {
  std::vector<std::string> names;
  for (std::int64_t i = 0; i < count; ++i) names.push_back(DefaultGyroName(i));
  return names;
}

std::string GyroNameOr(const std::vector<std::string>& names, std::int64_t index) {
  if (index >= 0 && static_cast<std::uint64_t>(index) < names.size()) return names[static_cast<size_t>(index)];
  return DefaultGyroName(index);
}

}  // namespace vgyro
