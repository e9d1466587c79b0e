// lib/src/record_text.h (internal): the small helpers the record readers and writers share: file names,
// number parsing (Trim and ParseDouble are on the CSV hot path, so inline), names checked for the writers and
// JSON, and the pieces of error messages.
#ifndef VGYRO_LIB_SRC_RECORD_TEXT_H_
#define VGYRO_LIB_SRC_RECORD_TEXT_H_

#include <charconv>
#include <limits>
#include <string>
#include <system_error>

namespace vgyro::record_internal {

// ReadOptions::sample_rate_hz against the time column (CSV) or the sidecar (binary): relative tolerance.
inline constexpr double kMaxRateMismatch = 0.01;

bool EndsWith(const std::string& s, const std::string& suffix);
std::string DisplayName(const std::string& path);  // "-" -> "<stdin>"
std::string FormatDouble(double v);                // shortest round trip
bool FileExists(const std::string& path);          // a regular file

inline void Trim(const char** b, const char** e) {
  while (*b < *e && (**b == ' ' || **b == '\t')) ++*b;
  while (*e > *b && ((*e)[-1] == ' ' || (*e)[-1] == '\t' || (*e)[-1] == '\r')) --*e;
}

// Parses [b, e) (already trimmed) as a double; false if it is not entirely a number.
inline bool ParseDouble(const char* b, const char* e, double* v) {
  if (b < e && *b == '+') ++b;
  if (b == e) return false;
  auto r = std::from_chars(b, e, *v);
  if (r.ec == std::errc::result_out_of_range) {
    // Values beyond the double range: from_chars leaves *v unchanged; they are not finite anyway.
    *v = std::numeric_limits<double>::infinity();
    return r.ptr == e;
  }
  return r.ec == std::errc() && r.ptr == e;
}


// Escaped for an error message: bytes outside printable ASCII as \xNN (the first 80 bytes).
std::string Escaped(const std::string& name);
bool ValidUtf8(const std::string& s);
// A column or gyro name the writers can write back and JSON can hold: non-empty, valid UTF-8, no quote,
// comma or control character. Empty string when fine, else what is wrong.
std::string NameProblem(const std::string& name);
// A cell for an error message (at most 40 bytes, then "...").
std::string CellText(const char* b, const char* e);

}  // namespace vgyro::record_internal

#endif  // VGYRO_LIB_SRC_RECORD_TEXT_H_
