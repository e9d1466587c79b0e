// Record readers and writers (see record_io.h). Plain POSIX I/O (byte_input.h inflates gzip members
// itself, output_file.h writes through a temporary file), a bounded line buffer, and std::from_chars for
// the numbers: no iostream on the hot path.
#include "vgyro/core/record_io.h"

#include "vgyro/core/output_file.h"
#include "byte_input.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <new>
#include <sstream>
#include <system_error>
#include <unordered_map>
#include <utility>

#include <nlohmann/json.hpp>

namespace vgyro {
namespace {

constexpr size_t kReadBufferBytes = size_t{1} << 16;  // 64 KiB; grows for longer lines
constexpr Eigen::Index kProbeRows = 1025;             // rows read at Open to find the sample period
constexpr double kMaxRateMismatch = 0.01;             // --sample-rate vs time column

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

using internal::ByteInput;

// ---------------------------------------------------------------------------------------------
// Number parsing.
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

// Escaped for an error message: bytes outside printable ASCII as \xNN.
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

// ---------------------------------------------------------------------------------------------
// Timing bookkeeping shared by the CSV reader.
class TimingTracker {
 public:
  void Init(double sample_period_s, double gap_tolerance) {
    T_ = sample_period_s;
    gap_limit_s_ = (1.0 + gap_tolerance) * sample_period_s;
  }
  // One time step dt_s (> 0, already checked) ending at `line`.
  void Step(double dt_s, std::int64_t line, TimingReport* r) {
    if (steps_ == 0) {
      r->min_dt_s = r->max_dt_s = dt_s;
    } else {
      r->min_dt_s = std::min(r->min_dt_s, dt_s);
      r->max_dt_s = std::max(r->max_dt_s, dt_s);
    }
    ++steps_;
    if (dt_s > gap_limit_s_) {
      ++r->gaps;
      if (r->first_gap_line == 0) r->first_gap_line = line;
      r->largest_gap_s = std::max(r->largest_gap_s, dt_s);
    } else {
      const double d = dt_s - T_;
      jitter_sum_sq_ += d * d;
      ++jitter_n_;
      r->jitter_rms_s = std::sqrt(jitter_sum_sq_ / static_cast<double>(jitter_n_));
      // Rate-change detector: the mean step of each block of kBlock regular steps against T. With a
      // jitter sd sigma the block mean is off by sigma / 32, so 1 % of T is passed only by a real change
      // (or by a jitter above 0.3 T, which is no sample rate at all).
      block_sum_s_ += dt_s;
      if (++block_n_ == kBlock) {
        const double mean = block_sum_s_ / kBlock;
        if (std::abs(mean - T_) > kMaxRateChange * T_) {
          if (r->rate_changes == 0) {
            r->first_rate_change_line = line;
            r->rate_change_mean_dt_s = mean;
          }
          ++r->rate_changes;
        }
        block_sum_s_ = 0.0;
        block_n_ = 0;
      }
    }
  }

 private:
  static constexpr int kBlock = 1024;
  static constexpr double kMaxRateChange = 0.01;
  double T_ = 0.0, gap_limit_s_ = 0.0;
  std::int64_t steps_ = 0, jitter_n_ = 0;
  double jitter_sum_sq_ = 0.0;
  double block_sum_s_ = 0.0;
  int block_n_ = 0;
};

// ---------------------------------------------------------------------------------------------
class CsvReader final : public RecordReader {
 public:
  static StatusOr<std::unique_ptr<RecordReader>> Create(const std::string& path, const ReadOptions& options) {
    VGYRO_ASSIGN_OR_RETURN(auto in, ByteInput::Open(path));
    std::unique_ptr<CsvReader> r(new CsvReader(path, options, std::move(in)));
    VGYRO_RETURN_IF_ERROR(r->Init());
    return std::unique_ptr<RecordReader>(std::move(r));
  }

  StatusOr<Eigen::Index> Next(Eigen::MatrixXd* chunk, Eigen::Index max_epochs, Eigen::VectorXd* time_s) override {
    if (!error_.ok()) return error_;
    const Eigen::Index g = num_gyros();
    if (chunk->rows() != g || chunk->cols() != max_epochs) chunk->resize(g, max_epochs);
    const bool want_time = time_s != nullptr && time_col_ >= 0;
    if (time_s != nullptr) {
      if (!want_time) {
        time_s->resize(0);
      } else if (time_s->size() != max_epochs) {
        time_s->resize(max_epochs);
      }
    }
    Eigen::Index n = 0;
    // Rows read ahead at Open come first.
    while (n < max_epochs && probe_pos_ < probe_count_) {
      chunk->col(n) = probe_.col(probe_pos_);
      if (want_time) (*time_s)(n) = probe_time_(probe_pos_);
      ++probe_pos_;
      ++n;
    }
    if (probe_pos_ == probe_count_ && probe_count_ > 0) {
      probe_ = Eigen::MatrixXd();
      probe_time_ = Eigen::VectorXd();
      probe_count_ = probe_pos_ = 0;
    }
    double* data = chunk->data();
    while (n < max_epochs) {
      const char* b;
      const char* e;
      auto got = NextDataLine(&b, &e);
      if (!got.ok()) return error_ = got.status();
      if (!*got) break;
      double t = 0.0;
      Status s = ParseRow(b, e, data + n * g, &t);
      if (!s.ok()) return error_ = s;
      s = CheckTime(t);
      if (!s.ok()) return error_ = s;
      if (want_time) (*time_s)(n) = t;
      ++n;
    }
    timing_.epochs += n;
    return n;
  }

  const TimingReport& timing() const override { return timing_; }

 private:
  CsvReader(const std::string& path, const ReadOptions& options, std::unique_ptr<ByteInput> in)
      : options_(options), in_(std::move(in)), buf_(kReadBufferBytes) {
    path_ = path;
    name_ = DisplayName(path);
    scale_ = RateUnitToRadPerS(options.rate_unit);
  }

  std::string Where() const { return name_ + ":" + std::to_string(line_no_) + ": "; }

  // Next physical line into [*b, *e) (without the newline); false at the end of the input.
  StatusOr<bool> NextLine(const char** b, const char** e) {
    while (true) {
      const char* start = buf_.data() + pos_;
      const char* stop = buf_.data() + end_;
      const void* nl = std::memchr(start, '\n', static_cast<size_t>(stop - start));
      if (nl != nullptr) {
        *b = start;
        *e = static_cast<const char*>(nl);
        pos_ = static_cast<size_t>(*e - buf_.data()) + 1;
        ++line_no_;
        return true;
      }
      if (eof_) {
        if (start == stop) return false;
        *b = start;
        *e = stop;
        pos_ = end_;
        ++line_no_;
        return true;
      }
      // Move the partial line to the front and refill; grow for very long lines.
      const size_t rest = end_ - pos_;
      if (pos_ > 0) {
        std::memmove(buf_.data(), buf_.data() + pos_, rest);
        pos_ = 0;
        end_ = rest;
      }
      if (end_ == buf_.size()) {
        // Bounded: a line that never ends is refused, not buffered until memory runs out.
        if (buf_.size() >= options_.max_line_bytes) {
          return InvalidArgumentError(name_ + ":" + std::to_string(line_no_ + 1) + ": line longer than " +
                                      std::to_string(options_.max_line_bytes) +
                                      " bytes (ReadOptions::max_line_bytes; not a record with line breaks?)");
        }
        buf_.resize(std::min(buf_.size() * 2, options_.max_line_bytes));
      }
      VGYRO_ASSIGN_OR_RETURN(size_t got, in_->ReadSome(buf_.data() + end_, buf_.size() - end_));
      if (got == 0) eof_ = true;
      end_ += got;
    }
  }

  // Next line that is neither a comment nor blank.
  StatusOr<bool> NextDataLine(const char** b, const char** e) {
    while (true) {
      VGYRO_ASSIGN_OR_RETURN(bool got, NextLine(b, e));
      if (!got) return false;
      const char* p = *b;
      while (p < *e && (*p == ' ' || *p == '\t' || *p == '\r')) ++p;
      if (p == *e) continue;  // blank line
      if (*p == '#') {
        ++timing_.comment_lines;
        continue;
      }
      return true;
    }
  }

  static std::vector<std::pair<const char*, const char*>> SplitCells(const char* b, const char* e) {
    std::vector<std::pair<const char*, const char*>> cells;
    const char* p = b;
    while (true) {
      const char* q = static_cast<const char*>(std::memchr(p, ',', static_cast<size_t>(e - p)));
      const char* cell_end = q ? q : e;
      const char* cb = p;
      const char* ce = cell_end;
      Trim(&cb, &ce);
      cells.emplace_back(cb, ce);
      if (!q) break;
      p = q + 1;
    }
    return cells;
  }

  std::string ColumnLabel(int col) const {
    return "column " + std::to_string(col + 1) + " ('" + column_names_[static_cast<size_t>(col)] + "')";
  }

  Status Init() {
    const char* b;
    const char* e;
    VGYRO_ASSIGN_OR_RETURN(bool got, NextDataLine(&b, &e));
    timing_.compressed = in_->compressed();
    if (!got) {
      return OutOfRangeError(name_ + ": empty file (no header and no data rows)");
    }
    if (line_no_ == 1 && e - b >= 3 && std::memcmp(b, "\xEF\xBB\xBF", 3) == 0) b += 3;  // UTF-8 byte order mark
    const std::int64_t ncells = 1 + std::count(b, e, ',');
    if (ncells > options_.max_columns) {
      return InvalidArgumentError(Where() + std::to_string(ncells) + " columns, more than the limit of " +
                                  std::to_string(options_.max_columns) + " (ReadOptions::max_columns)");
    }
    auto cells = SplitCells(b, e);
    // A header has no numeric cell; a line with some numbers is a data row (a bad cell in it is
    // then reported as such instead of silently turning the row into column names).
    bool any_numeric = false;
    for (const auto& c : cells) {
      double v;
      if (ParseDouble(c.first, c.second, &v)) {
        any_numeric = true;
        break;
      }
    }
    const bool has_header = !any_numeric;
    const std::int64_t header_line = line_no_;
    if (has_header) {
      for (size_t i = 0; i < cells.size(); ++i) {
        std::string name(cells[i].first, cells[i].second);
        if (name.size() >= 2 && name.front() == '"' && name.back() == '"') name = name.substr(1, name.size() - 2);
        if (name.empty()) {
          return InvalidArgumentError(Where() + "header: column " + std::to_string(i + 1) + " has no name");
        }
        // A name the writer could not write back or JSON could not hold (a quote, a control character such
        // as NUL, invalid UTF-8) is refused here, shown with the bad bytes escaped.
        if (const std::string why = NameProblem(name); !why.empty()) {
          return InvalidArgumentError(Where() + "header: column " + std::to_string(i + 1) + " name " + why);
        }
        column_names_.push_back(name);
      }
    } else {
      for (size_t i = 0; i < cells.size(); ++i) column_names_.push_back("g" + std::to_string(i));
    }
    ncols_ = static_cast<int>(column_names_.size());
    std::unordered_map<std::string, int> index;
    for (int i = 0; i < ncols_; ++i) {
      const std::string& nm = column_names_[static_cast<size_t>(i)];
      if (!index.emplace(nm, i).second) {
        return InvalidArgumentError(Where() + "header: column name '" + nm + "' appears twice (columns " +
                                    std::to_string(index[nm] + 1) + " and " + std::to_string(i + 1) + ")");
      }
      if (nm == "t_s" || nm == "timestamp_ns") {
        if (time_col_ >= 0) {
          return InvalidArgumentError(Where() + "header: two time columns ('" +
                                      column_names_[static_cast<size_t>(time_col_)] + "' and '" + nm + "')");
        }
        time_col_ = i;
        time_is_ns_ = nm == "timestamp_ns";
      }
    }
    // Gyro columns: the selection in its order, or every non-time column.
    if (options_.columns.empty()) {
      for (int i = 0; i < ncols_; ++i) {
        if (i != time_col_) gyro_cols_.push_back(i);
      }
    } else {
      for (const auto& want : options_.columns) {
        auto it = index.find(want);
        if (it == index.end()) {
          std::string all;
          for (int i = 0; i < ncols_; ++i) {
            if (i != time_col_) all += (all.empty() ? "" : ", ") + column_names_[static_cast<size_t>(i)];
          }
          return NotFoundError(name_ + ": no gyro column named '" + want + "' (columns: " + all + ")");
        }
        if (it->second == time_col_) {
          return InvalidArgumentError(name_ + ": '" + want + "' is the time column, not a gyro column");
        }
        gyro_cols_.push_back(it->second);
      }
    }
    if (gyro_cols_.empty()) return InvalidArgumentError(name_ + ": no gyro columns (only a time column)");
    for (int c : gyro_cols_) names_.push_back(column_names_[static_cast<size_t>(c)]);
    // Dense column -> output slot table (-1: skip, -2: time).
    slot_.assign(static_cast<size_t>(ncols_), -1);
    for (size_t k = 0; k < gyro_cols_.size(); ++k) slot_[static_cast<size_t>(gyro_cols_[k])] = static_cast<int>(k);
    if (time_col_ >= 0) slot_[static_cast<size_t>(time_col_)] = -2;
    timing_.has_time_column = time_col_ >= 0;

    if (time_col_ < 0 && !(options_.sample_rate_hz > 0)) {
      return InvalidArgumentError(name_ + ": " + (has_header ? "no time column ('t_s' or 'timestamp_ns')" : "no header") +
                                  ", so the sample rate must be given (ReadOptions::sample_rate_hz)");
    }

    // Read ahead: the first rows give the sample period; then the rows are served by Next().
    const Eigen::Index g = num_gyros();
    probe_.resize(g, kProbeRows);
    probe_time_.resize(kProbeRows);
    std::vector<std::int64_t> probe_lines;
    probe_lines.reserve(kProbeRows);
    bool first_is_data = !has_header;
    while (probe_count_ < kProbeRows) {
      if (first_is_data) {
        first_is_data = false;  // the first line is a data row: parse it again as one
      } else {
        VGYRO_ASSIGN_OR_RETURN(bool more, NextDataLine(&b, &e));
        if (!more) break;
      }
      double t = 0.0;
      VGYRO_RETURN_IF_ERROR(ParseRow(b, e, probe_.col(probe_count_).data(), &t));
      if (time_col_ >= 0 && probe_count_ > 0) VGYRO_RETURN_IF_ERROR(CheckIncreasing(t));
      if (time_col_ >= 0) SetPrevTime(t);
      probe_time_(probe_count_) = t;
      probe_lines.push_back(line_no_);
      ++probe_count_;
    }
    if (probe_count_ == 0) {
      return OutOfRangeError(name_ + ":" + std::to_string(header_line) + ": header only, no data rows");
    }
    if (time_col_ >= 0) {
      std::vector<double> dts;
      for (Eigen::Index k = 1; k < probe_count_; ++k) dts.push_back(probe_dt_[static_cast<size_t>(k - 1)]);
      if (!dts.empty()) {
        std::vector<double> sorted = dts;
        std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
        timing_.median_dt_s = sorted[sorted.size() / 2];
      }
      if (options_.sample_rate_hz > 0) {
        sample_period_s_ = 1.0 / options_.sample_rate_hz;
        if (timing_.median_dt_s > 0) {
          timing_.rate_mismatch_rel = std::abs(timing_.median_dt_s - sample_period_s_) / sample_period_s_;
          if (timing_.rate_mismatch_rel > kMaxRateMismatch) {
            return InvalidArgumentError(name_ + ": ReadOptions::sample_rate_hz = " + FormatDouble(options_.sample_rate_hz) +
                                        " Hz (T = " + FormatDouble(sample_period_s_) + " s) disagrees with the '" +
                                        column_names_[static_cast<size_t>(time_col_)] + "' column (median step " +
                                        FormatDouble(timing_.median_dt_s) + " s)");
          }
        }
      } else {
        if (dts.empty()) {
          return OutOfRangeError(name_ + ": only one data row: cannot find the sample period from the time column "
                                 "(give ReadOptions::sample_rate_hz)");
        }
        sample_period_s_ = timing_.median_dt_s;
      }
      tracker_.Init(sample_period_s_, options_.gap_tolerance);
      for (size_t k = 0; k < dts.size(); ++k) tracker_.Step(dts[k], probe_lines[k + 1], &timing_);
      probe_dt_.clear();
      probe_dt_.shrink_to_fit();
      tracker_ready_ = true;
    } else {
      sample_period_s_ = 1.0 / options_.sample_rate_hz;
    }
    return OkStatus();
  }

  // Parses one data row; gyro values go to out[0..g), the time (s) to *t.
  Status ParseRow(const char* b, const char* e, double* out, double* t) {
    const char* p = b;
    int col = 0;
    while (true) {
      const char* q = static_cast<const char*>(std::memchr(p, ',', static_cast<size_t>(e - p)));
      const char* cell_end = q ? q : e;
      if (col >= ncols_) {
        return InvalidArgumentError(Where() + "expected " + std::to_string(ncols_) + " columns, found " +
                                    std::to_string(CountColumns(b, e)));
      }
      const int slot = slot_[static_cast<size_t>(col)];
      if (slot != -1) {
        const char* cb = p;
        const char* ce = cell_end;
        Trim(&cb, &ce);
        double v;
        if (slot == -2 && time_is_ns_) {
          VGYRO_RETURN_IF_ERROR(ParseNs(cb, ce, col, t));
        } else {
          const bool missing_ok = slot >= 0 && options_.allow_missing;
          if (missing_ok && cb == ce) {
            v = std::numeric_limits<double>::quiet_NaN();  // an empty gyro cell: no sample
          } else if (!ParseDouble(cb, ce, &v)) {
            if (cb == ce) return InvalidArgumentError(Where() + ColumnLabel(col) + ": empty cell");
            return InvalidArgumentError(Where() + ColumnLabel(col) + ": '" + CellText(cb, ce) + "' is not a number");
          }
          if (missing_ok && std::isnan(v)) {
            ++timing_.missing_samples;
          } else if (!std::isfinite(v)) {
            return InvalidArgumentError(Where() + ColumnLabel(col) + ": non-finite value '" + CellText(cb, ce) +
                                        (options_.allow_missing && slot >= 0
                                             ? "' (NaN or an empty cell marks a missing sample; +-Inf is not one)"
                                             : "' (missing samples are not allowed here; "
                                               "ReadOptions::allow_missing reads NaN cells as missing samples)"));
          }
          if (slot >= 0) {
            out[slot] = v * scale_;
          } else {
            *t = v;
          }
        }
      }
      ++col;
      if (!q) break;
      p = q + 1;
    }
    if (col != ncols_) {
      return InvalidArgumentError(Where() + "expected " + std::to_string(ncols_) + " columns, found " +
                                  std::to_string(col));
    }
    return OkStatus();
  }

  static int CountColumns(const char* b, const char* e) {
    return 1 + static_cast<int>(std::count(b, e, ','));
  }

  Status ParseNs(const char* b, const char* e, int col, double* t) {
    std::int64_t ns = 0;
    auto r = std::from_chars(b, e, ns);
    if (r.ec != std::errc() || r.ptr != e) {
      double v;
      if (!ParseDouble(b, e, &v)) {
        if (b == e) return InvalidArgumentError(Where() + ColumnLabel(col) + ": empty cell");
        return InvalidArgumentError(Where() + ColumnLabel(col) + ": '" + CellText(b, e) + "' is not a number");
      }
      if (!std::isfinite(v) || std::abs(v) > 9.0e18) {
        return InvalidArgumentError(Where() + ColumnLabel(col) + ": time stamp '" + CellText(b, e) +
                                    "' is not a finite number of nanoseconds");
      }
      ns = std::llround(v);
    }
    cur_ns_ = ns;
    *t = static_cast<double>(ns) / 1e9;
    return OkStatus();
  }

  double StepFromPrev(double t) const {
    return time_is_ns_ ? static_cast<double>(cur_ns_ - prev_ns_) / 1e9 : t - prev_t_;
  }

  Status CheckIncreasing(double t) {
    const double dt = StepFromPrev(t);
    const std::string col = "'" + column_names_[static_cast<size_t>(time_col_)] + "'";
    if (dt == 0.0) {
      return InvalidArgumentError(Where() + "column " + std::to_string(time_col_ + 1) + " (" + col +
                                  "): duplicate time stamp " + FormatDouble(t) + " s");
    }
    if (!(dt > 0.0)) {
      return InvalidArgumentError(Where() + "column " + std::to_string(time_col_ + 1) + " (" + col +
                                  "): time goes backwards (" + FormatDouble(t) + " s after " +
                                  FormatDouble(prev_t_) + " s)");
    }
    if (!tracker_ready_) probe_dt_.push_back(dt);
    return OkStatus();
  }

  void SetPrevTime(double t) {
    prev_t_ = t;
    prev_ns_ = cur_ns_;
  }

  Status CheckTime(double t) {
    if (time_col_ < 0) return OkStatus();
    VGYRO_RETURN_IF_ERROR(CheckIncreasing(t));
    tracker_.Step(StepFromPrev(t), line_no_, &timing_);
    SetPrevTime(t);
    return OkStatus();
  }

  ReadOptions options_;
  std::unique_ptr<ByteInput> in_;
  std::string name_;
  std::vector<char> buf_;
  size_t pos_ = 0, end_ = 0;
  bool eof_ = false;
  std::int64_t line_no_ = 0;
  std::vector<std::string> column_names_;
  int ncols_ = 0;
  int time_col_ = -1;
  bool time_is_ns_ = false;
  std::vector<int> gyro_cols_;
  std::vector<int> slot_;
  double scale_ = 1.0;
  // Read-ahead rows.
  Eigen::MatrixXd probe_;
  Eigen::VectorXd probe_time_;
  Eigen::Index probe_count_ = 0, probe_pos_ = 0;
  std::vector<double> probe_dt_;
  bool tracker_ready_ = false;
  double prev_t_ = 0.0;
  std::int64_t prev_ns_ = 0, cur_ns_ = 0;
  TimingTracker tracker_;
  TimingReport timing_;
  Status error_;
};

// ---------------------------------------------------------------------------------------------
struct Sidecar {
  double sample_period_s = 0.0;  // 0: absent
  std::vector<std::string> gyros;
  std::int64_t epochs = -1;      // -1: absent
};

// JSON text to an object, refusing duplicate keys (nlohmann would keep the last one silently).
StatusOr<nlohmann::json> ParseJsonStrict(const std::string& text, const std::string& source) {
  std::vector<std::vector<std::string>> keys;  // keys seen, one list per open object
  std::string duplicate;
  nlohmann::json::parser_callback_t cb = [&](int, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    if (event == E::object_start) {
      keys.emplace_back();
    } else if (event == E::object_end) {
      if (!keys.empty()) keys.pop_back();
    } else if (event == E::key && !keys.empty()) {
      const std::string k = parsed.get<std::string>();
      auto& seen = keys.back();
      if (std::find(seen.begin(), seen.end(), k) != seen.end()) {
        if (duplicate.empty()) duplicate = k;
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
  if (!duplicate.empty()) return InvalidArgumentError(source + ": key \"" + duplicate + "\" appears twice");
  return j;
}

StatusOr<Sidecar> ReadSidecar(const std::string& sidecar_path, const ReadOptions& options) {
  std::ifstream in(sidecar_path, std::ios::binary);
  if (!in) return NotFoundError(sidecar_path + ": cannot open the sidecar of the binary record");
  std::string text;
  char buf[65536];
  while (in) {
    in.read(buf, sizeof buf);
    text.append(buf, static_cast<size_t>(in.gcount()));
    if (text.size() > options.max_line_bytes) {
      return InvalidArgumentError(sidecar_path + ": sidecar larger than " + std::to_string(options.max_line_bytes) +
                                  " bytes (ReadOptions::max_line_bytes)");
    }
  }
  VGYRO_ASSIGN_OR_RETURN(nlohmann::json j, ParseJsonStrict(text, sidecar_path));
  if (!j.is_object()) return InvalidArgumentError(sidecar_path + ": must be a JSON object");
  Sidecar sc;
  try {
    if (j.contains("format") && j["format"] != "vgyro-record") {
      return InvalidArgumentError(sidecar_path + ": \"format\" must be \"vgyro-record\" (is this the sidecar of a "
                                  "binary record?)");
    }
    if (j.contains("dtype") && j["dtype"] != "float64") {
      return InvalidArgumentError(sidecar_path + ": \"dtype\" " + j["dtype"].dump() +
                                  " is not supported (binary records are float64 little-endian)");
    }
    if (j.contains("sample_period_s")) {
      const auto& v = j["sample_period_s"];
      if (!v.is_number() || !(v.get<double>() > 0) || !std::isfinite(v.get<double>())) {
        return InvalidArgumentError(sidecar_path + ": \"sample_period_s\" must be a finite number > 0");
      }
      sc.sample_period_s = v.get<double>();
    }
    if (j.contains("epochs")) {
      const auto& v = j["epochs"];
      if (!v.is_number_integer() || v.get<std::int64_t>() < 0) {
        return InvalidArgumentError(sidecar_path + ": \"epochs\" must be an integer >= 0");
      }
      sc.epochs = v.get<std::int64_t>();
    }
    if (!j.contains("gyros")) return InvalidArgumentError(sidecar_path + ": missing key \"gyros\" (the gyro names)");
    const auto& g = j["gyros"];
    if (!g.is_array() || g.empty()) {
      return InvalidArgumentError(sidecar_path + ": \"gyros\" must be a non-empty array of names");
    }
    if (g.size() > static_cast<size_t>(options.max_columns)) {
      return InvalidArgumentError(sidecar_path + ": " + std::to_string(g.size()) + " gyros, more than the limit of " +
                                  std::to_string(options.max_columns) + " (ReadOptions::max_columns)");
    }
    for (size_t i = 0; i < g.size(); ++i) {
      if (!g[i].is_string()) {
        return InvalidArgumentError(sidecar_path + ": \"gyros\"[" + std::to_string(i) + "] must be a non-empty string");
      }
      const std::string name = g[i].get<std::string>();
      if (const std::string why = NameProblem(name); !why.empty()) {
        return InvalidArgumentError(sidecar_path + ": \"gyros\"[" + std::to_string(i) + "] " + why);
      }
      if (name == "t_s" || name == "timestamp_ns") {
        return InvalidArgumentError(sidecar_path + ": \"gyros\"[" + std::to_string(i) + "] '" + name +
                                    "' is reserved for a time column");
      }
      sc.gyros.push_back(name);
    }
  } catch (const nlohmann::json::exception& e) {
    return InvalidArgumentError(sidecar_path + ": " + e.what());
  }
  return sc;
}

inline double LoadLittleEndianDouble(const char* p) {
  std::uint64_t u;
  std::memcpy(&u, p, 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
  u = __builtin_bswap64(u);
#endif
  double d;
  std::memcpy(&d, &u, 8);
  return d;
}

class BinaryReader final : public RecordReader {
 public:
  static StatusOr<std::unique_ptr<RecordReader>> Create(const std::string& path, const std::string& sidecar_path,
                                                        const ReadOptions& options) {
    if (path == "-") {
      return InvalidArgumentError("<stdin>: binary records need a file name (the sidecar is <file>.json)");
    }
    if (!FileExists(sidecar_path)) {
      if (!FileExists(path)) return NotFoundError(path + ": no such file");
      return NotFoundError(sidecar_path + ": missing sidecar of the binary record " + path +
                           " (needs \"sample_period_s\" and \"gyros\")");
    }
    VGYRO_ASSIGN_OR_RETURN(Sidecar sc, ReadSidecar(sidecar_path, options));
    VGYRO_ASSIGN_OR_RETURN(auto in, ByteInput::Open(path));
    std::unique_ptr<BinaryReader> r(new BinaryReader(path, options, std::move(in)));
    VGYRO_RETURN_IF_ERROR(r->Init(sc, sidecar_path));
    return std::unique_ptr<RecordReader>(std::move(r));
  }

  StatusOr<Eigen::Index> Next(Eigen::MatrixXd* chunk, Eigen::Index max_epochs, Eigen::VectorXd* time_s) override {
    if (!error_.ok()) return error_;
    const Eigen::Index g = num_gyros();
    if (chunk->rows() != g || chunk->cols() != max_epochs) chunk->resize(g, max_epochs);
    if (time_s != nullptr) time_s->resize(0);
    const size_t epoch_bytes = static_cast<size_t>(file_gyros_) * 8;
    Eigen::Index n = 0;
    while (n < max_epochs) {
      const size_t want_epochs = static_cast<size_t>(std::min<Eigen::Index>(max_epochs - n, kBlockEpochs));
      const size_t want = want_epochs * epoch_bytes;
      if (raw_.size() < want) raw_.resize(want);
      size_t have = carry_;
      carry_ = 0;
      if (have < want && !eof_) {
        auto got = in_->Read(raw_.data() + have, want - have);
        if (!got.ok()) return error_ = got.status();
        if (have + *got < want) eof_ = true;
        have += *got;
      }
      const size_t epochs = have / epoch_bytes;
      if (eof_ && have % epoch_bytes != 0) {
        return error_ = DataLossError(name_ + ": ends in the middle of an epoch: " +
                                      std::to_string(timing_.epochs + n + static_cast<Eigen::Index>(epochs)) +
                                      " whole epochs and " + std::to_string(have % epoch_bytes) +
                                      " bytes left over (the size must be a multiple of 8 * " +
                                      std::to_string(file_gyros_) + " = " + std::to_string(epoch_bytes) + " bytes)");
      }
      Status s = Convert(epochs, chunk->data() + n * g, timing_.epochs + n);
      if (!s.ok()) return error_ = s;
      n += static_cast<Eigen::Index>(epochs);
      if (epochs < want_epochs) break;  // end of data
    }
    timing_.epochs += n;
    if (n == 0 && expected_epochs_ >= 0 && timing_.epochs != expected_epochs_) {
      return error_ = DataLossError(name_ + ": holds " + std::to_string(timing_.epochs) +
                                    " epochs, but its sidecar says " + std::to_string(expected_epochs_) +
                                    " (truncated, a stale sidecar, or the wrong number of gyros)");
    }
    return n;
  }

  const TimingReport& timing() const override { return timing_; }

 private:
  static constexpr Eigen::Index kBlockEpochs = 8192;

  BinaryReader(const std::string& path, const ReadOptions& options, std::unique_ptr<ByteInput> in)
      : options_(options), in_(std::move(in)) {
    path_ = path;
    name_ = path;
    scale_ = RateUnitToRadPerS(options.rate_unit);
  }

  Status Init(const Sidecar& sc, const std::string& sidecar_path) {
    file_gyros_ = static_cast<int>(sc.gyros.size());
    std::unordered_map<std::string, int> index;
    for (int i = 0; i < file_gyros_; ++i) {
      if (!index.emplace(sc.gyros[static_cast<size_t>(i)], i).second) {
        return InvalidArgumentError(sidecar_path + ": gyro name '" + sc.gyros[static_cast<size_t>(i)] +
                                    "' appears twice");
      }
    }
    if (options_.columns.empty()) {
      for (int i = 0; i < file_gyros_; ++i) cols_.push_back(i);
    } else {
      for (const auto& want : options_.columns) {
        auto it = index.find(want);
        if (it == index.end()) {
          std::string all;
          for (const auto& n : sc.gyros) all += (all.empty() ? "" : ", ") + n;
          return NotFoundError(name_ + ": no gyro named '" + want + "' (gyros: " + all + ")");
        }
        cols_.push_back(it->second);
      }
    }
    for (int c : cols_) names_.push_back(sc.gyros[static_cast<size_t>(c)]);
    identity_ = options_.columns.empty() || cols_ == [&] {
      std::vector<int> id(static_cast<size_t>(file_gyros_));
      for (int i = 0; i < file_gyros_; ++i) id[static_cast<size_t>(i)] = i;
      return id;
    }();
    if (options_.sample_rate_hz > 0) {
      sample_period_s_ = 1.0 / options_.sample_rate_hz;
      if (sc.sample_period_s > 0) {
        timing_.rate_mismatch_rel = std::abs(sc.sample_period_s - sample_period_s_) / sample_period_s_;
        if (timing_.rate_mismatch_rel > kMaxRateMismatch) {
          return InvalidArgumentError(name_ + ": ReadOptions::sample_rate_hz = " + FormatDouble(options_.sample_rate_hz) +
                                      " Hz disagrees with the sidecar's sample_period_s " +
                                      FormatDouble(sc.sample_period_s) + " s");
        }
      }
    } else if (sc.sample_period_s > 0) {
      sample_period_s_ = sc.sample_period_s;
    } else {
      return InvalidArgumentError(sidecar_path + ": missing key \"sample_period_s\" (or give ReadOptions::sample_rate_hz)");
    }
    // Size check up front for plain files; gzip data is checked at its end.
    const size_t epoch_bytes = static_cast<size_t>(file_gyros_) * 8;
    raw_.resize(epoch_bytes);
    VGYRO_ASSIGN_OR_RETURN(size_t got, in_->Read(raw_.data(), epoch_bytes));
    timing_.compressed = in_->compressed();
    expected_epochs_ = sc.epochs;
    if (in_->plain_file_size() >= 0) {
      const auto size = static_cast<std::uint64_t>(in_->plain_file_size());
      epochs_hint_ = static_cast<std::int64_t>(size / epoch_bytes);
      if (size % epoch_bytes != 0) {
        return DataLossError(name_ + ": size " + std::to_string(size) + " bytes is not a multiple of 8 * " +
                             std::to_string(file_gyros_) + " = " + std::to_string(epoch_bytes) +
                             " bytes (truncated, or the sidecar lists the wrong number of gyros)");
      }
      if (sc.epochs >= 0 && size / epoch_bytes != static_cast<std::uint64_t>(sc.epochs)) {
        return DataLossError(name_ + ": holds " + std::to_string(size / epoch_bytes) + " epochs of " +
                             std::to_string(file_gyros_) + " gyros, but the sidecar " + sidecar_path + " says " +
                             std::to_string(sc.epochs) + " (a stale sidecar, or the wrong number of gyros)");
      }
    }
    if (got == 0) return OutOfRangeError(name_ + ": empty file (no epochs)");
    carry_ = got;
    if (got < epoch_bytes) eof_ = true;
    return OkStatus();
  }

  Status Convert(size_t epochs, double* out, Eigen::Index first_epoch) {
    const char* p = raw_.data();
    const size_t fg = static_cast<size_t>(file_gyros_);
    const size_t g = cols_.size();
    for (size_t k = 0; k < epochs; ++k) {
      const char* row = p + k * fg * 8;
      double* dst = out + k * g;
      bool finite = true;
      if (identity_) {
        for (size_t i = 0; i < g; ++i) {
          const double v = LoadLittleEndianDouble(row + i * 8);
          finite &= std::isfinite(v);
          dst[i] = v * scale_;
        }
      } else {
        for (size_t i = 0; i < g; ++i) {
          const double v = LoadLittleEndianDouble(row + static_cast<size_t>(cols_[i]) * 8);
          finite &= std::isfinite(v);
          dst[i] = v * scale_;
        }
      }
      if (!finite) {
        for (size_t i = 0; i < g; ++i) {
          const double v = LoadLittleEndianDouble(row + static_cast<size_t>(cols_[i]) * 8);
          if (options_.allow_missing && std::isnan(v)) {
            ++timing_.missing_samples;
            continue;
          }
          if (!std::isfinite(v)) {
            const std::int64_t epoch = first_epoch + static_cast<std::int64_t>(k);
            return InvalidArgumentError(name_ + ": epoch " + std::to_string(epoch) + " (byte " +
                                        std::to_string(epoch * static_cast<std::int64_t>(fg) * 8 + cols_[i] * 8) +
                                        "), gyro '" + names_[i] + "': non-finite value " + FormatDouble(v));
          }
        }
      }
    }
    return OkStatus();
  }

  ReadOptions options_;
  std::unique_ptr<ByteInput> in_;
  std::string name_;
  int file_gyros_ = 0;
  std::int64_t expected_epochs_ = -1;  // the sidecar's "epochs" (-1: absent)
  std::vector<int> cols_;
  bool identity_ = true;
  double scale_ = 1.0;
  std::vector<char> raw_;
  size_t carry_ = 0;
  bool eof_ = false;
  TimingReport timing_;
  Status error_;
};

// ---------------------------------------------------------------------------------------------
class CsvWriter final : public RecordWriter {
 public:
  CsvWriter(std::unique_ptr<OutputFile> out, int g, double T, const WriteOptions& options)
      : out_(std::move(out)), g_(g), T_(T), options_(options) {}

  Status WriteHeader(const std::vector<std::string>& names) {
    std::string& b = out_->buffer();
    bool first = true;
    if (options_.time_column) {
      b += "t_s";
      first = false;
    }
    for (const auto& n : names) {
      if (!first) b += ',';
      b += n;
      first = false;
    }
    b += '\n';
    return OkStatus();
  }

  Status Append(const Eigen::Ref<const Eigen::MatrixXd>& chunk) override { return Write(chunk, nullptr); }
  Status AppendWithTimes(const Eigen::Ref<const Eigen::MatrixXd>& chunk,
                         const Eigen::Ref<const Eigen::VectorXd>& time_s) override {
    if (time_s.size() != chunk.cols()) {
      return InvalidArgumentError("AppendWithTimes: " + std::to_string(chunk.cols()) + " epochs but " +
                                  std::to_string(time_s.size()) + " times");
    }
    Eigen::VectorXd t = time_s;
    return Write(chunk, &t);
  }
  std::int64_t epochs_written() const override { return k_; }
  Status Close() override { return out_->Commit(); }

 private:
  Status Write(const Eigen::Ref<const Eigen::MatrixXd>& chunk, const Eigen::VectorXd* times) {
    if (chunk.rows() != g_) {
      return InvalidArgumentError("record writer: chunk has " + std::to_string(chunk.rows()) + " rows, expected " +
                                  std::to_string(g_));
    }
    const bool shortest = options_.precision >= 17;
    const int prec = std::max(1, options_.precision);
    char line[64];
    for (Eigen::Index k = 0; k < chunk.cols(); ++k) {
      std::string& b = out_->buffer();
      bool first = true;
      auto put = [&](double v) {
        char* p = line;
        if (!first) *p++ = ',';
        first = false;
        auto r = shortest ? std::to_chars(p, line + sizeof(line), v)
                          : std::to_chars(p, line + sizeof(line), v, std::chars_format::general, prec);
        b.append(line, r.ptr);
      };
      if (options_.time_column) put(times ? (*times)(k) : static_cast<double>(k_ + k) * T_);
      for (int i = 0; i < g_; ++i) put(chunk(i, k));
      b += '\n';
      VGYRO_RETURN_IF_ERROR(out_->MaybeFlush());
    }
    k_ += chunk.cols();
    return OkStatus();
  }

  std::unique_ptr<OutputFile> out_;
  int g_;
  double T_;
  WriteOptions options_;
  std::int64_t k_ = 0;
};

class BinaryWriter final : public RecordWriter {
 public:
  BinaryWriter(std::unique_ptr<OutputFile> out, std::string path, std::vector<std::string> names, double T)
      : out_(std::move(out)), path_(std::move(path)), names_(std::move(names)), T_(T) {}

  Status Append(const Eigen::Ref<const Eigen::MatrixXd>& chunk) override {
    const Eigen::Index g = static_cast<Eigen::Index>(names_.size());
    if (chunk.rows() != g) {
      return InvalidArgumentError("record writer: chunk has " + std::to_string(chunk.rows()) + " rows, expected " +
                                  std::to_string(g));
    }
    if (chunk.cols() == 0) return OkStatus();
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    if (chunk.outerStride() == g) {
      // Column-major with no padding: the chunk's memory is the file's bytes (epoch-major, float64 LE).
      const size_t bytes = static_cast<size_t>(chunk.size()) * sizeof(double);
      VGYRO_RETURN_IF_ERROR(out_->Append(std::string_view(reinterpret_cast<const char*>(chunk.data()), bytes)));
      k_ += chunk.cols();
      return OkStatus();
    }
#endif
    // Strided (or big-endian): converted a block of epochs at a time into the output buffer.
    const size_t epoch_bytes = static_cast<size_t>(g) * 8;
    const Eigen::Index block = std::max<Eigen::Index>(1, static_cast<Eigen::Index>(OutputFile::kFlushBytes / epoch_bytes));
    for (Eigen::Index k0 = 0; k0 < chunk.cols(); k0 += block) {
      const Eigen::Index n = std::min(block, chunk.cols() - k0);
      std::string& b = out_->buffer();
      const size_t at = b.size();
      b.resize(at + static_cast<size_t>(n) * epoch_bytes);
      char* dst = &b[at];
      for (Eigen::Index k = k0; k < k0 + n; ++k) {
        for (Eigen::Index i = 0; i < g; ++i) {
          std::uint64_t u;
          const double v = chunk(i, k);
          std::memcpy(&u, &v, 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
          u = __builtin_bswap64(u);
#endif
          std::memcpy(dst, &u, 8);
          dst += 8;
        }
      }
      VGYRO_RETURN_IF_ERROR(out_->MaybeFlush());
    }
    k_ += chunk.cols();
    return OkStatus();
  }
  Status AppendWithTimes(const Eigen::Ref<const Eigen::MatrixXd>& chunk,
                         const Eigen::Ref<const Eigen::VectorXd>&) override {
    return Append(chunk);
  }
  std::int64_t epochs_written() const override { return k_; }
  Status Close() override {
    // The data first, then the sidecar; each under its final name only when complete.
    VGYRO_RETURN_IF_ERROR(out_->Commit());
    nlohmann::json j;
    j["format"] = "vgyro-record";
    j["version"] = 1;
    j["sample_period_s"] = T_;
    j["gyros"] = names_;
    j["epochs"] = k_;
    j["dtype"] = "float64";
    j["layout"] = "float64 little-endian, row-major epochs";
    std::string text;
    try {
      text = j.dump(2) + "\n";
    } catch (const nlohmann::json::exception& e) {  // invalid UTF-8 in a name
      return InvalidArgumentError(SidecarPath(path_) + ": cannot write the sidecar (" + e.what() + ")");
    }
    return WriteFileAtomically(SidecarPath(path_), text);
  }

 private:
  std::unique_ptr<OutputFile> out_;
  std::string path_;
  std::vector<std::string> names_;
  double T_;
  std::int64_t k_ = 0;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
std::string SidecarPath(const std::string& path) { return path + ".json"; }

Status ReadOptions::Validate() const {
  if (!(sample_rate_hz >= 0) || !std::isfinite(sample_rate_hz)) {
    return InvalidArgumentError("sample rate must be finite and > 0 (0: not given), got " + FormatDouble(sample_rate_hz));
  }
  if (!(gap_tolerance > 0) || !std::isfinite(gap_tolerance)) {
    return InvalidArgumentError("gap tolerance must be finite and > 0, got " + FormatDouble(gap_tolerance));
  }
  if (max_line_bytes < 1024 || max_columns < 1 || max_record_bytes < 1) {
    return InvalidArgumentError("ReadOptions limits: max_line_bytes must be >= 1024, max_columns and "
                                "max_record_bytes >= 1");
  }
  if (allow_missing && input != InputKind::kRate) {
    return InvalidArgumentError("missing samples (NaN cells) are supported for rate input only, not angle input");
  }
  for (size_t i = 0; i < columns.size(); ++i) {
    if (columns[i].empty()) return InvalidArgumentError("ReadOptions::columns: empty column name");
    for (size_t k = 0; k < i; ++k) {
      if (columns[k] == columns[i]) return InvalidArgumentError("ReadOptions::columns: '" + columns[i] + "' given twice");
    }
  }
  return OkStatus();
}

std::string TimingReport::Summary() const {
  std::ostringstream os;
  os.precision(3);
  os << epochs << " epochs";
  if (compressed) os << " (gzip)";
  if (comment_lines > 0) os << ", " << comment_lines << " comment lines";
  if (missing_samples > 0) os << ", " << missing_samples << " missing samples (NaN)";
  if (!has_time_column) {
    os << ", no time column";
    return os.str();
  }
  if (gaps == 0) {
    os << ", no gaps";
  } else {
    os << ", " << gaps << (gaps == 1 ? " gap" : " gaps") << " (largest " << largest_gap_s << " s, first at line "
       << first_gap_line << ")";
  }
  os << ", time step " << min_dt_s << " .. " << max_dt_s << " s, jitter " << jitter_rms_s << " s rms";
  if (rate_changes > 0) {
    os << ", SAMPLE RATE CHANGES: " << rate_changes << " blocks of 1024 steps off the period by > 1 % (first ending "
       << "at line " << first_rate_change_line << ", mean step " << rate_change_mean_dt_s << " s)";
  }
  if (rate_mismatch_rel > 0) os << ", sample rate differs from the time column by " << 100 * rate_mismatch_rel << " %";
  return os.str();
}

StatusOr<std::unique_ptr<RecordReader>> RecordReader::Open(const std::string& path, const ReadOptions& options) {
  VGYRO_RETURN_IF_ERROR(options.Validate());
  RecordFormat format = options.format;
  std::string sidecar = SidecarPath(path);
  if (path != "-" && !FileExists(sidecar) && EndsWith(path, ".gz")) {
    const std::string alt = SidecarPath(path.substr(0, path.size() - 3));
    if (FileExists(alt)) sidecar = alt;  // rec.bin.gz with rec.bin.json
  }
  if (format == RecordFormat::kAuto) {
    if (path != "-" && (FileExists(sidecar) || EndsWith(path, ".bin") || EndsWith(path, ".bin.gz"))) {
      format = RecordFormat::kBinary;
    } else {
      format = RecordFormat::kCsv;
    }
  }
  if (format == RecordFormat::kBinary) return BinaryReader::Create(path, sidecar, options);
  return CsvReader::Create(path, options);
}

StatusOr<GyroRecord> ReadRecord(const std::string& path, const ReadOptions& options, TimingReport* timing) {
  VGYRO_ASSIGN_OR_RETURN(auto reader, RecordReader::Open(path, options));
  const Eigen::Index g = reader->num_gyros();
  const Eigen::Index kChunk = 65536;
  const bool has_time = reader->timing().has_time_column;
  const std::int64_t per_epoch_bytes = 8 * (g + (has_time ? 1 : 0));
  const std::string name = path == "-" ? "<stdin>" : path;
  auto too_big = [&](std::int64_t epochs) {
    return OutOfRangeError(name + ": reading the whole record needs at least " + std::to_string(epochs) +
                           " epochs x " + std::to_string(per_epoch_bytes) + " bytes = " +
                           std::to_string(epochs / (std::int64_t{1} << 20) * per_epoch_bytes) +
                           " MiB of memory, more than the limit of " +
                           std::to_string(options.max_record_bytes >> 20) +
                           " MiB (ReadOptions::max_record_bytes) or than this machine allows");
  };
  // The samples grow in place: Eigen's conservativeResize of a column-major matrix with fixed rows is a
  // realloc (mremap for large blocks: no copy), by 1/4 at a time, so the peak stays <= 1.25 x the record
  // (exactly 1 x when the size is known in advance: a plain binary file).
  GyroRecord rec;
  Eigen::VectorXd times;
  Eigen::Index n_total = 0;
  Eigen::Index capacity = reader->epochs_hint() >= 0 ? static_cast<Eigen::Index>(reader->epochs_hint()) : kChunk;
  capacity = std::max<Eigen::Index>(capacity, 1);
  if (capacity > options.max_record_bytes / per_epoch_bytes) return too_big(capacity);
  try {
    rec.samples.resize(g, capacity);
    if (has_time) times.resize(capacity);
    Eigen::MatrixXd chunk;
    Eigen::VectorXd t;
    while (true) {
      VGYRO_ASSIGN_OR_RETURN(Eigen::Index n, reader->Next(&chunk, kChunk, has_time ? &t : nullptr));
      if (n == 0) break;
      if (n_total + n > capacity) {
        const Eigen::Index want = std::max(n_total + n, capacity + capacity / 4);
        if (want > options.max_record_bytes / per_epoch_bytes) return too_big(n_total + n);
        capacity = want;
        rec.samples.conservativeResize(g, capacity);
        if (has_time) times.conservativeResize(capacity);
      }
      rec.samples.middleCols(n_total, n) = chunk.leftCols(n);
      if (has_time) times.segment(n_total, n) = t.head(n);
      n_total += n;
    }
    if (n_total != capacity) {
      rec.samples.conservativeResize(g, n_total);
      if (has_time) times.conservativeResize(n_total);
    }
  } catch (const std::bad_alloc&) {
    return too_big(std::max<Eigen::Index>(n_total, capacity));
  }
  rec.sample_period_s = reader->sample_period_s();
  rec.gyro_names = reader->gyro_names();
  rec.kind = options.input;
  if (has_time) rec.time_s = std::move(times);
  if (timing != nullptr) *timing = reader->timing();
  return rec;
}

StatusOr<std::unique_ptr<RecordWriter>> RecordWriter::Open(const std::string& path,
                                                           const std::vector<std::string>& gyro_names,
                                                           double sample_period_s, const WriteOptions& options) {
  if (gyro_names.empty()) return InvalidArgumentError("record writer: no gyros");
  if (!(sample_period_s > 0) || !std::isfinite(sample_period_s)) {
    return InvalidArgumentError("record writer: sample period must be finite and > 0");
  }
  for (const auto& n : gyro_names) {
    if (n.empty() || n.find_first_of(",\n\r\"") != std::string::npos || n == "t_s" || n == "timestamp_ns") {
      return InvalidArgumentError("record writer: gyro name '" + n + "' is empty, reserved or contains , \" or a newline");
    }
  }
  const bool gz = options.gzip || EndsWith(path, ".gz");
  RecordFormat format = options.format;
  if (format == RecordFormat::kAuto) {
    format = (EndsWith(path, ".bin") || EndsWith(path, ".bin.gz")) ? RecordFormat::kBinary : RecordFormat::kCsv;
  }
  if (format == RecordFormat::kBinary && path == "-") {
    return InvalidArgumentError("binary records need a file name for the sidecar, not '-'");
  }
  OutputFileOptions oo;
  oo.gzip = gz;
  oo.gzip_level = options.gzip_level;
  oo.fsync = options.fsync;
  VGYRO_ASSIGN_OR_RETURN(auto out, OutputFile::Open(path, oo));
  if (format == RecordFormat::kBinary) {
    return std::unique_ptr<RecordWriter>(new BinaryWriter(std::move(out), path, gyro_names, sample_period_s));
  }
  std::unique_ptr<CsvWriter> w(new CsvWriter(std::move(out), static_cast<int>(gyro_names.size()), sample_period_s,
                                             options));
  VGYRO_RETURN_IF_ERROR(w->WriteHeader(gyro_names));
  return std::unique_ptr<RecordWriter>(std::move(w));
}

Status WriteRecord(const GyroRecord& record, const std::string& path, const WriteOptions& options) {
  VGYRO_RETURN_IF_ERROR(record.Validate());
  VGYRO_ASSIGN_OR_RETURN(auto w, RecordWriter::Open(path, record.gyro_names, record.sample_period_s, options));
  if (record.time_s.size() == record.samples.cols() && record.time_s.size() > 0) {
    VGYRO_RETURN_IF_ERROR(w->AppendWithTimes(record.samples, record.time_s));
  } else {
    VGYRO_RETURN_IF_ERROR(w->Append(record.samples));
  }
  return w->Close();
}

}  // namespace vgyro
