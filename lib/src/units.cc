#include "vgyro/core/units.h"

namespace vgyro {

StatusOr<RateUnit> ParseRateUnit(const std::string& text) {
  if (text == "rad/s") return RateUnit::kRadPerS;
  if (text == "deg/s" || text == "dps") return RateUnit::kDegPerS;
  if (text == "deg/h" || text == "dph") return RateUnit::kDegPerH;
  return InvalidArgumentError("unknown rate unit '" + text + "' (expected rad/s, deg/s or deg/h)");
}

const char* RateUnitName(RateUnit unit) {
  switch (unit) {
    case RateUnit::kRadPerS: return "rad/s";
    case RateUnit::kDegPerS: return "deg/s";
    case RateUnit::kDegPerH: return "deg/h";
  }
  return "?";
}

double RateUnitToRadPerS(RateUnit unit) {
  switch (unit) {
    case RateUnit::kRadPerS: return 1.0;
    case RateUnit::kDegPerS: return kDegToRad;
    case RateUnit::kDegPerH: return kDegToRad / kSecondsPerHour;
  }
  return 1.0;
}

}  // namespace vgyro
