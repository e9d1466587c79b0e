// tools/text_table.h: small text helpers of the CLI: aligned terminal tables (UTF-8 aware),
// Markdown tables, number formatting ("n/a" for non-finite values) and writing text files or stdout.
//
// Example:
//   std::cout << AlignTable({"fuser", "ARW"}, {{"olc", FormatNumber("%.4f", x)}});
#ifndef VGYRO_TOOLS_TEXT_TABLE_H_
#define VGYRO_TOOLS_TEXT_TABLE_H_

#include <string>
#include <vector>

#include "vgyro/core/status.h"

namespace vgyro::tools {

using TableRow = std::vector<std::string>;

// printf-style formatting of one number; "n/a" when v is NaN or infinite.
std::string FormatNumber(const char* fmt, double v);

// Number of terminal columns of a UTF-8 string (code points; every character is one column wide).
size_t DisplayWidth(const std::string& s);

// Column-aligned table: the first column left-aligned, the others right-aligned, a rule under the
// header. `group_header` (optional, same length as header) is printed above it, each label centred
// over the run of columns that share it (empty labels are gaps).
std::string AlignTable(const TableRow& header, const std::vector<TableRow>& rows, const TableRow& group_header = {});

// Wraps text at spaces into lines of at most `width` columns (longer words stay whole), each ending in "\n".
std::string WrapText(const std::string& text, size_t width = 100);

// GitHub-flavoured Markdown table (first column left, the others right-aligned).
std::string MarkdownTable(const TableRow& header, const std::vector<TableRow>& rows);

// Writes text to a file ("-" = standard output). kNotFound when it cannot be created.
Status WriteTextFile(const std::string& path, const std::string& text);

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_TEXT_TABLE_H_
