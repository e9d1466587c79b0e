#include "text_table.h"

#include "vgyro/core/output_file.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>

namespace vgyro::tools {

std::string FormatNumber(const char* fmt, double v) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, v);
  return buf;
}

size_t DisplayWidth(const std::string& s) {
  size_t n = 0;
  for (unsigned char c : s) n += (c & 0xC0) != 0x80;  // count the bytes that start a code point
  return n;
}

namespace {
std::string Pad(size_t n) { return std::string(n, ' '); }

// Calls f(a, b, span) for each run [a, b) of equal labels in group_header, span = the widths w of its
// columns and the gaps between them (f may widen w[b - 1]: the next run's span is taken after).
template <class F>
void ForEachGroupRun(const TableRow& group_header, const std::vector<size_t>& w, size_t gap, F f) {
  for (size_t a = 0; a < group_header.size();) {
    size_t b = a + 1;
    while (b < group_header.size() && group_header[b] == group_header[a]) ++b;
    size_t span = 0;
    for (size_t i = a; i < b; ++i) span += w[i] + (i > a ? gap : 0);
    f(a, b, span);
    a = b;
  }
}
}  // namespace

std::string AlignTable(const TableRow& header, const std::vector<TableRow>& rows, const TableRow& group_header) {
  std::vector<size_t> w(header.size(), 0);
  for (size_t i = 0; i < header.size(); ++i) w[i] = DisplayWidth(header[i]);
  for (const auto& r : rows) {
    for (size_t i = 0; i < r.size() && i < w.size(); ++i) w[i] = std::max(w[i], DisplayWidth(r[i]));
  }
  constexpr size_t kGap = 2;
  // Group labels wider than their columns widen the last column of the run.
  if (group_header.size() == header.size()) {
    ForEachGroupRun(group_header, w, kGap, [&](size_t a, size_t b, size_t span) {
      const size_t need = DisplayWidth(group_header[a]);
      if (need > span) w[b - 1] += need - span;
    });
  }
  std::ostringstream os;
  if (group_header.size() == header.size()) {
    ForEachGroupRun(group_header, w, kGap, [&](size_t a, size_t /*b*/, size_t span) {
      const std::string& label = group_header[a];
      const size_t lw = DisplayWidth(label);
      if (a > 0) os << Pad(kGap);
      const size_t left = (span - lw) / 2;
      os << Pad(left) << label << Pad(span - lw - left);
    });
    std::string line = os.str();
    while (!line.empty() && line.back() == ' ') line.pop_back();
    os.str("");
    os << line << "\n";
  }
  auto line = [&](const TableRow& cells) {
    std::string out;
    for (size_t i = 0; i < w.size(); ++i) {
      const std::string c = i < cells.size() ? cells[i] : "";
      const size_t cw = DisplayWidth(c);
      if (i == 0) {
        out += c + Pad(w[i] - cw);
      } else {
        out += Pad(kGap) + Pad(w[i] - cw) + c;
      }
    }
    while (!out.empty() && out.back() == ' ') out.pop_back();
    os << out << "\n";
  };
  line(header);
  size_t total = 0;
  for (size_t x : w) total += x + kGap;
  std::string rule;
  for (size_t i = 0; i + kGap < total; ++i) rule += "\u2500";
  os << rule << "\n";
  for (const auto& r : rows) line(r);
  return os.str();
}

std::string WrapText(const std::string& text, size_t width) {
  std::istringstream in(text);
  std::string word, line, out;
  while (in >> word) {
    if (!line.empty() && DisplayWidth(line) + 1 + DisplayWidth(word) > width) {
      out += line + "\n";
      line.clear();
    }
    line += (line.empty() ? "" : " ") + word;
  }
  if (!line.empty()) out += line + "\n";
  return out;
}

std::string MarkdownTable(const TableRow& header, const std::vector<TableRow>& rows) {
  std::ostringstream os;
  os << "|";
  for (const auto& h : header) os << " " << h << " |";
  os << "\n|";
  for (size_t i = 0; i < header.size(); ++i) os << (i == 0 ? "---|" : "---:|");
  os << "\n";
  for (const auto& r : rows) {
    os << "|";
    for (size_t i = 0; i < header.size(); ++i) os << " " << (i < r.size() ? r[i] : "") << " |";
    os << "\n";
  }
  return os.str();
}

Status WriteTextFile(const std::string& path, const std::string& text) {
  if (path == "-") {
    std::cout << text << std::flush;
    return std::cout ? OkStatus() : DataLossError("<stdout>: write failed");
  }
  return WriteFileAtomically(path, text);
}

}  // namespace vgyro::tools
