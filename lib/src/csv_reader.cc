// The CSV record reader (record_readers.h): a bounded line buffer over the byte stream (byte_input.h), the
// header and columns, rows read ahead for the sample period, std::from_chars for the numbers, and the timing
// findings (gaps, jitter, rate changes) as it goes.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "byte_input.h"
#include "record_readers.h"
#include "record_text.h"

namespace vgyro::record_internal {
namespace {

using internal::ByteInput;

constexpr size_t kReadBufferBytes = size_t{1} << 16;  // 64 KiB; grows for longer lines
constexpr Eigen::Index kProbeRows = 1025;             // rows read at Open to find the sample period

// ---------------------------------------------------------------------------------------------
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

  // Open in named steps: the header line (or the first data row), the columns it names, the rows read
  // ahead, and the sample period they give.
  Status Init() {
    const char* b;
    const char* e;
    bool has_header = false;
    std::int64_t header_line = 0;
    VGYRO_RETURN_IF_ERROR(ReadHeader(&b, &e, &has_header, &header_line));
    VGYRO_RETURN_IF_ERROR(ResolveColumns());
    if (time_col_ < 0 && !(options_.sample_rate_hz > 0)) {
      return InvalidArgumentError(name_ + ": " + (has_header ? "no time column ('t_s' or 'timestamp_ns')" : "no header") +
                                  ", so the sample rate must be given (ReadOptions::sample_rate_hz)");
    }
    std::vector<std::int64_t> probe_lines;
    VGYRO_RETURN_IF_ERROR(ReadProbeRows(b, e, has_header, &probe_lines));
    if (probe_count_ == 0) {
      return OutOfRangeError(name_ + ":" + std::to_string(header_line) + ": header only, no data rows");
    }
    return SetSamplePeriod(probe_lines);
  }

  // The first line that is neither blank nor a comment: the column names when no cell of it is a number,
  // else the first data row (its columns are named g0, g1, ...). [*b, *e) is left on that line.
  Status ReadHeader(const char** b, const char** e, bool* has_header, std::int64_t* header_line) {
    VGYRO_ASSIGN_OR_RETURN(bool got, NextDataLine(b, e));
    timing_.compressed = in_->compressed();
    if (!got) {
      return OutOfRangeError(name_ + ": empty file (no header and no data rows)");
    }
    if (line_no_ == 1 && *e - *b >= 3 && std::memcmp(*b, "\xEF\xBB\xBF", 3) == 0) *b += 3;  // UTF-8 byte order mark
    const std::int64_t ncells = 1 + std::count(*b, *e, ',');
    if (ncells > options_.max_columns) {
      return InvalidArgumentError(Where() + std::to_string(ncells) + " columns, more than the limit of " +
                                  std::to_string(options_.max_columns) + " (ReadOptions::max_columns)");
    }
    auto cells = SplitCells(*b, *e);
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
    *has_header = !any_numeric;
    *header_line = line_no_;
    if (*has_header) {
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
    return OkStatus();
  }

  // From the column names: the time column, the gyro columns (the selection in its order, or every non-time
  // column), their names and the column -> output slot table.
  Status ResolveColumns() {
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
    return OkStatus();
  }

  // The first rows (up to kProbeRows), kept to be served by Next(); their times must increase. b, e: the first
  // data line when the file has no header. probe_lines: the line of each row.
  Status ReadProbeRows(const char* b, const char* e, bool has_header, std::vector<std::int64_t>* probe_lines) {
    // Read ahead: the first rows give the sample period; then the rows are served by Next().
    const Eigen::Index g = num_gyros();
    probe_.resize(g, kProbeRows);
    probe_time_.resize(kProbeRows);
    probe_lines->reserve(kProbeRows);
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
      probe_lines->push_back(line_no_);
      ++probe_count_;
    }
    return OkStatus();
  }

  // The sample period: ReadOptions::sample_rate_hz (checked against the time column), else the median of the
  // first time steps; then the timing tracker is given those steps.
  Status SetSamplePeriod(const std::vector<std::int64_t>& probe_lines) {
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


}  // namespace

StatusOr<std::unique_ptr<RecordReader>> OpenCsvReader(const std::string& path, const ReadOptions& options) {
  return CsvReader::Create(path, options);
}

}  // namespace vgyro::record_internal
