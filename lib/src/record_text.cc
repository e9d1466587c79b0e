// The shared helpers of the record readers and writers (see record_text.h).
#include "record_text.h"

#include <sys/stat.h>

#include <algorithm>
#include <cstddef>
#include <cstdio>

namespace vgyro::record_internal {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::string DisplayName(const std::string& path) { return path == "-" ? "<stdin>" : path; }

std::string FormatDouble(double v) {
  char buf[64];
  auto r = std::to_chars(buf, buf + sizeof(buf), v);
  return std::string(buf, r.ptr);
}

bool FileExists(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}


std::string Escaped(const std::string& name) {
  std::string shown;
  for (char ch : name.substr(0, 80)) {
    const auto u = static_cast<unsigned char>(ch);
    if (u < 0x20 || u >= 0x7f) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", u);
      shown += hex;
    } else {
      shown += ch;
    }
  }
  return shown;
}

bool ValidUtf8(const std::string& s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    int len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xe ? 3 : (c >> 3) == 0x1e ? 4 : 0;
    if (len == 0 || (len == 2 && c < 0xc2) || i + static_cast<size_t>(len) > s.size()) return false;
    for (int k = 1; k < len; ++k) {
      if ((static_cast<unsigned char>(s[i + static_cast<size_t>(k)]) & 0xc0) != 0x80) return false;
    }
    i += static_cast<size_t>(len);
  }
  return true;
}

// A column or gyro name the writers can write back and JSON can hold: non-empty, valid UTF-8, no quote,
// comma or control character. Empty string when fine, else what is wrong.
std::string NameProblem(const std::string& name) {
  if (name.empty()) return "is empty";
  for (char ch : name) {
    const auto u = static_cast<unsigned char>(ch);
    if (ch == '"' || u < 0x20 || u == 0x7f) return "'" + Escaped(name) + "' contains a quote or a control character";
    if (ch == ',') return "'" + Escaped(name) + "' contains a comma (the CSV separator)";
  }
  if (!ValidUtf8(name)) return "'" + Escaped(name) + "' is not valid UTF-8";
  return {};
}

std::string CellText(const char* b, const char* e) {
  std::string s(b, static_cast<size_t>(std::min<std::ptrdiff_t>(e - b, 40)));
  if (e - b > 40) s += "...";
  return s;
}

}  // namespace vgyro::record_internal
