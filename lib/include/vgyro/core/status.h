// vgyro/core/status.h: error handling without exceptions across the public API.
//
// Every fallible public function returns a Status or a StatusOr<T>. Codes:
//   kInvalidArgument    bad data or parameters (non-finite sample, size mismatch, period <= 0)
//   kOutOfRange         record too short for what was asked (the message says how many samples
//                       are needed and how many there are)
//   kFailedPrecondition object not ready, model not positive semidefinite, singular matrix
//   kNotFound           a file or a named item does not exist
//   kDataLoss           a file is truncated or corrupt
//   kInternal           an invariant broke (a bug)
// Messages about input files start with "FILE:LINE: " (and ":COL" where it is known).
//
// Example:
//   vgyro::StatusOr<GyroRecord> rec = vgyro::ReadRecord("run.csv", {});
//   if (!rec.ok()) { std::cerr << rec.status().ToString() << "\n"; return 3; }
#ifndef VGYRO_CORE_STATUS_H_
#define VGYRO_CORE_STATUS_H_

#include <cassert>
#include <optional>
#include <string>
#include <utility>

namespace vgyro {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,
  kOutOfRange,
  kFailedPrecondition,
  kNotFound,
  kDataLoss,
  kInternal,
};

const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "kOutOfRange: message" (or "OK").
  std::string ToString() const;
  // A copy with `prefix` put in front of the message ("while reading x: ...").
  Status WithPrefix(const std::string& prefix) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status OkStatus() { return Status(); }
inline Status InvalidArgumentError(std::string m) { return Status(StatusCode::kInvalidArgument, std::move(m)); }
inline Status OutOfRangeError(std::string m) { return Status(StatusCode::kOutOfRange, std::move(m)); }
inline Status FailedPreconditionError(std::string m) { return Status(StatusCode::kFailedPrecondition, std::move(m)); }
inline Status NotFoundError(std::string m) { return Status(StatusCode::kNotFound, std::move(m)); }
inline Status DataLossError(std::string m) { return Status(StatusCode::kDataLoss, std::move(m)); }
inline Status InternalError(std::string m) { return Status(StatusCode::kInternal, std::move(m)); }

namespace internal {
// Prints "vgyro: StatusOr::value() called on an error: <status>" to stderr and aborts. Reading the value of
// a failed StatusOr is a programming error; it is caught in every build type, never undefined behaviour.
[[noreturn]] void DieOfBadStatusOrAccess(const Status& status);
}  // namespace internal

// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(const T& value) : value_(value) {}                 // NOLINT: implicit by design
  StatusOr(T&& value) : value_(std::move(value)) {}           // NOLINT
  StatusOr(Status status) : status_(std::move(status)) {      // NOLINT
    if (status_.ok()) status_ = InternalError("StatusOr constructed from an OK Status without a value");
  }

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  // Precondition: ok(). Checked in every build: on an error it prints the status and aborts.
  const T& value() const& { CheckOk(); return *value_; }
  T& value() & { CheckOk(); return *value_; }
  T&& value() && { CheckOk(); return std::move(*value_); }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

 private:
  void CheckOk() const {
    if (!status_.ok()) internal::DieOfBadStatusOrAccess(status_);
  }
  Status status_;
  std::optional<T> value_;
};

}  // namespace vgyro

#define VGYRO_STATUS_CONCAT_INNER_(a, b) a##b
#define VGYRO_STATUS_CONCAT_(a, b) VGYRO_STATUS_CONCAT_INNER_(a, b)

// Returns the Status from the enclosing function if `expr` is not OK.
#define VGYRO_RETURN_IF_ERROR(expr)                 \
  do {                                              \
    ::vgyro::Status vgyro_status_ = (expr);         \
    if (!vgyro_status_.ok()) return vgyro_status_;  \
  } while (0)

// VGYRO_ASSIGN_OR_RETURN(auto x, MakeX()); declares x or returns the error.
#define VGYRO_ASSIGN_OR_RETURN(lhs, expr) \
  VGYRO_ASSIGN_OR_RETURN_IMPL_(VGYRO_STATUS_CONCAT_(vgyro_statusor_, __LINE__), lhs, expr)
#define VGYRO_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                 \
  if (!tmp.ok()) return tmp.status();                \
  lhs = std::move(tmp).value()

// Internal invariants: checked in debug builds only (never for user data).
#define VGYRO_DCHECK(cond) assert(cond)

#endif  // VGYRO_CORE_STATUS_H_
