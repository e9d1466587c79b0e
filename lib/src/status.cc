#include "vgyro/core/status.h"

#include <cstdio>
#include <cstdlib>

namespace vgyro {

const char* StatusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "OK";
    case StatusCode::kInvalidArgument: return "kInvalidArgument";
    case StatusCode::kOutOfRange: return "kOutOfRange";
    case StatusCode::kFailedPrecondition: return "kFailedPrecondition";
    case StatusCode::kNotFound: return "kNotFound";
    case StatusCode::kDataLoss: return "kDataLoss";
    case StatusCode::kInternal: return "kInternal";
  }
  return "kUnknown";
}

std::string Status::ToString() const {
  if (ok()) return "OK";
  return std::string(StatusCodeName(code_)) + ": " + message_;
}

Status Status::WithPrefix(const std::string& prefix) const {
  if (ok()) return *this;
  return Status(code_, prefix + message_);
}

namespace internal {

void DieOfBadStatusOrAccess(const Status& status) {
  std::fprintf(stderr, "vgyro: StatusOr::value() called on an error: %s\n", status.ToString().c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace internal

}  // namespace vgyro
