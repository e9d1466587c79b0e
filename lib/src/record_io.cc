// Record readers and writers (see record_io.h). Plain POSIX I/O through zlib's gzFile, which reads
// gzip and plain data alike (it checks the magic bytes), a large buffer, and std::from_chars for
// the numbers: no iostream on the hot path.
#include "vgyro/core/record_io.h"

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
#include <sstream>
#include <system_error>
#include <unordered_map>
#include <utility>

#include <nlohmann/json.hpp>

namespace vgyro {
namespace {

constexpr size_t kReadBufferBytes = size_t{1} << 16;  // 64 KiB; grows for longer lines
constexpr size_t kWriteBufferBytes = size_t{1} << 20;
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

// ---------------------------------------------------------------------------------------------
// Byte input: a file or stdin, gzip or plain (zlib detects the gzip magic bytes itself).
class ByteInput {
 public:
  static StatusOr<std::unique_ptr<ByteInput>> Open(const std::string& path) {
    int fd = 0;
    if (path == "-") {
      fd = ::dup(0);
      if (fd < 0) return NotFoundError("<stdin>: cannot read standard input: " + std::string(std::strerror(errno)));
    } else {
      fd = ::open(path.c_str(), O_RDONLY);
      if (fd < 0) {
        const int e = errno;
        return NotFoundError(path + ": cannot open: " + std::strerror(e));
      }
      struct stat st;
      if (::fstat(fd, &st) == 0 && S_ISDIR(st.st_mode)) {
        ::close(fd);
        return InvalidArgumentError(path + ": is a directory, not a record file");
      }
    }
    gzFile gz = gzdopen(fd, "rb");
    if (gz == nullptr) {
      ::close(fd);
      return InternalError(DisplayName(path) + ": zlib could not open the stream");
    }
    gzbuffer(gz, 1u << 18);
    return std::unique_ptr<ByteInput>(new ByteInput(path, gz));
  }
  ~ByteInput() {
    if (gz_ != nullptr) gzclose(gz_);
  }
  ByteInput(const ByteInput&) = delete;
  ByteInput& operator=(const ByteInput&) = delete;

  // Reads up to n bytes (fewer only at the end); 0 at the end.
  StatusOr<size_t> Read(char* out, size_t n) {
    size_t total = 0;
    while (total < n) {
      const unsigned want = static_cast<unsigned>(std::min<size_t>(n - total, size_t{1} << 30));
      const int got = gzread(gz_, out + total, want);
      if (got < 0) {
        int err = 0;
        const char* msg = gzerror(gz_, &err);
        return DataLossError(DisplayName(path_) + ": corrupt or truncated " + (compressed() ? "gzip " : "") +
                             "data (" + (msg ? msg : "read error") + ")");
      }
      if (got == 0) {
        // zlib reports a gzip stream cut short as Z_BUF_ERROR at the end.
        int err = 0;
        const char* msg = gzerror(gz_, &err);
        if (err != Z_OK && err != Z_STREAM_END) {
          return DataLossError(DisplayName(path_) + ": corrupt or truncated gzip data (" + (msg ? msg : "?") + ")");
        }
        break;
      }
      total += static_cast<size_t>(got);
    }
    return total;
  }
  bool compressed() const { return gzdirect(gz_) == 0; }

 private:
  ByteInput(std::string path, gzFile gz) : path_(std::move(path)), gz_(gz) {}
  std::string path_;
  gzFile gz_ = nullptr;
};

// ---------------------------------------------------------------------------------------------
// Byte output: plain file / stdout through write(2), or gzip.
class ByteOutput {
 public:
  static StatusOr<std::unique_ptr<ByteOutput>> Open(const std::string& path, bool gzip, int level) {
    int fd = 1;
    if (path != "-") {
      fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (fd < 0) {
        const int e = errno;
        return NotFoundError(path + ": cannot open for writing: " + std::strerror(e));
      }
    }
    std::unique_ptr<ByteOutput> out(new ByteOutput(path));
    if (gzip) {
      const int gfd = path == "-" ? ::dup(1) : fd;
      const std::string mode = "wb" + std::to_string(std::clamp(level, 1, 9));
      out->gz_ = gzdopen(gfd, mode.c_str());
      if (out->gz_ == nullptr) {
        ::close(gfd);
        return InternalError(DisplayName(path) + ": zlib could not open the output stream");
      }
    } else {
      out->fd_ = fd;
    }
    out->buf_.reserve(kWriteBufferBytes + 4096);
    return out;
  }
  ~ByteOutput() { (void)Close(); }
  ByteOutput(const ByteOutput&) = delete;
  ByteOutput& operator=(const ByteOutput&) = delete;

  std::string& buffer() { return buf_; }
  Status MaybeFlush() { return buf_.size() >= kWriteBufferBytes ? Flush() : OkStatus(); }
  Status Flush() {
    if (!error_.ok()) return error_;
    const char* p = buf_.data();
    size_t left = buf_.size();
    while (left > 0) {
      if (gz_ != nullptr) {
        const unsigned want = static_cast<unsigned>(std::min<size_t>(left, size_t{1} << 30));
        const int w = gzwrite(gz_, p, want);
        if (w <= 0) return error_ = DataLossError(DisplayName(path_) + ": gzip write failed");
        p += w;
        left -= static_cast<size_t>(w);
      } else {
        const ssize_t w = ::write(fd_, p, left);
        if (w < 0) {
          if (errno == EINTR) continue;
          const int e = errno;
          return error_ = DataLossError(DisplayName(path_) + ": write failed: " + std::strerror(e));
        }
        p += w;
        left -= static_cast<size_t>(w);
      }
    }
    buf_.clear();
    return OkStatus();
  }
  Status Close() {
    if (closed_) return error_;
    Status s = Flush();
    closed_ = true;
    if (gz_ != nullptr) {
      if (gzclose(gz_) != Z_OK && s.ok()) s = DataLossError(DisplayName(path_) + ": gzip close failed");
      gz_ = nullptr;
    } else if (fd_ >= 0 && path_ != "-") {
      if (::close(fd_) != 0 && s.ok()) s = DataLossError(DisplayName(path_) + ": close failed");
    }
    fd_ = -1;
    if (!s.ok()) error_ = s;
    return s;
  }

 private:
  explicit ByteOutput(std::string path) : path_(std::move(path)) {}
  std::string path_;
  int fd_ = -1;
  gzFile gz_ = nullptr;
  std::string buf_;
  Status error_;
  bool closed_ = false;
};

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
    }
  }

 private:
  double T_ = 0.0, gap_limit_s_ = 0.0;
  std::int64_t steps_ = 0, jitter_n_ = 0;
  double jitter_sum_sq_ = 0.0;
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
      if (end_ == buf_.size()) buf_.resize(buf_.size() * 2);
      VGYRO_ASSIGN_OR_RETURN(size_t got, in_->Read(buf_.data() + end_, buf_.size() - end_));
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
        // A name the writer could not write back (a quote inside, or a control character such as NUL)
        // is refused here, shown with the bad bytes escaped.
        const auto bad = std::find_if(name.begin(), name.end(), [](char ch) {
          const auto u = static_cast<unsigned char>(ch);
          return ch == '"' || u < 0x20 || u == 0x7f;
        });
        if (bad != name.end()) {
          std::string shown;
          for (char ch : name) {
            const auto u = static_cast<unsigned char>(ch);
            if (u < 0x20 || u >= 0x7f) {
              char hex[8];
              std::snprintf(hex, sizeof hex, "\\x%02x", u);
              shown += hex;
            } else {
              shown += ch;
            }
          }
          return InvalidArgumentError(Where() + "header: column " + std::to_string(i + 1) + " name '" + shown +
                                      "' contains a quote or a control character");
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
                                  ", so the sample rate must be given (--sample-rate HZ)");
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
            return InvalidArgumentError(name_ + ": --sample-rate " + FormatDouble(options_.sample_rate_hz) +
                                        " Hz (T = " + FormatDouble(sample_period_s_) + " s) disagrees with the '" +
                                        column_names_[static_cast<size_t>(time_col_)] + "' column (median step " +
                                        FormatDouble(timing_.median_dt_s) + " s)");
          }
        }
      } else {
        if (dts.empty()) {
          return OutOfRangeError(name_ + ": only one data row: cannot find the sample period from the time column "
                                 "(give --sample-rate)");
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
                                             : "' (missing samples are not allowed here; `vgyro fuse "
                                               "--allow-missing` reads NaN cells as missing samples)"));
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
};

StatusOr<Sidecar> ReadSidecar(const std::string& sidecar_path) {
  std::ifstream in(sidecar_path, std::ios::binary);
  if (!in) return NotFoundError(sidecar_path + ": cannot open the sidecar of the binary record");
  std::stringstream ss;
  ss << in.rdbuf();
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(ss.str());
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for a number overflow
    return InvalidArgumentError(sidecar_path + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object()) return InvalidArgumentError(sidecar_path + ": must be a JSON object");
  Sidecar sc;
  if (j.contains("sample_period_s")) {
    const auto& v = j["sample_period_s"];
    if (!v.is_number() || !(v.get<double>() > 0) || !std::isfinite(v.get<double>())) {
      return InvalidArgumentError(sidecar_path + ": \"sample_period_s\" must be a finite number > 0");
    }
    sc.sample_period_s = v.get<double>();
  }
  if (!j.contains("gyros")) return InvalidArgumentError(sidecar_path + ": missing key \"gyros\" (the gyro names)");
  const auto& g = j["gyros"];
  if (!g.is_array() || g.empty()) {
    return InvalidArgumentError(sidecar_path + ": \"gyros\" must be a non-empty array of names");
  }
  for (size_t i = 0; i < g.size(); ++i) {
    if (!g[i].is_string() || g[i].get<std::string>().empty()) {
      return InvalidArgumentError(sidecar_path + ": \"gyros\"[" + std::to_string(i) + "] must be a non-empty string");
    }
    sc.gyros.push_back(g[i].get<std::string>());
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
    VGYRO_ASSIGN_OR_RETURN(Sidecar sc, ReadSidecar(sidecar_path));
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
          return InvalidArgumentError(name_ + ": --sample-rate " + FormatDouble(options_.sample_rate_hz) +
                                      " Hz disagrees with the sidecar's sample_period_s " +
                                      FormatDouble(sc.sample_period_s) + " s");
        }
      }
    } else if (sc.sample_period_s > 0) {
      sample_period_s_ = sc.sample_period_s;
    } else {
      return InvalidArgumentError(sidecar_path + ": missing key \"sample_period_s\" (or give --sample-rate)");
    }
    // Size check up front for plain files; gzip data is checked at its end.
    const size_t epoch_bytes = static_cast<size_t>(file_gyros_) * 8;
    raw_.resize(epoch_bytes);
    VGYRO_ASSIGN_OR_RETURN(size_t got, in_->Read(raw_.data(), epoch_bytes));
    timing_.compressed = in_->compressed();
    if (!timing_.compressed) {
      struct stat st;
      if (::stat(path_.c_str(), &st) == 0 && S_ISREG(st.st_mode)) {
        const auto size = static_cast<std::uint64_t>(st.st_size);
        if (size % epoch_bytes != 0) {
          return DataLossError(name_ + ": size " + std::to_string(size) + " bytes is not a multiple of 8 * " +
                               std::to_string(file_gyros_) + " = " + std::to_string(epoch_bytes) +
                               " bytes (truncated, or the sidecar lists the wrong number of gyros)");
        }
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
  CsvWriter(std::unique_ptr<ByteOutput> out, int g, double T, const WriteOptions& options)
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
  Status Close() override { return out_->Close(); }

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

  std::unique_ptr<ByteOutput> out_;
  int g_;
  double T_;
  WriteOptions options_;
  std::int64_t k_ = 0;
};

class BinaryWriter final : public RecordWriter {
 public:
  BinaryWriter(std::unique_ptr<ByteOutput> out, std::string path, std::vector<std::string> names, double T)
      : out_(std::move(out)), path_(std::move(path)), names_(std::move(names)), T_(T) {}

  Status Append(const Eigen::Ref<const Eigen::MatrixXd>& chunk) override {
    const Eigen::Index g = static_cast<Eigen::Index>(names_.size());
    if (chunk.rows() != g) {
      return InvalidArgumentError("record writer: chunk has " + std::to_string(chunk.rows()) + " rows, expected " +
                                  std::to_string(g));
    }
    for (Eigen::Index k = 0; k < chunk.cols(); ++k) {
      std::string& b = out_->buffer();
      const size_t at = b.size();
      b.resize(at + static_cast<size_t>(g) * 8);
      for (Eigen::Index i = 0; i < g; ++i) {
        std::uint64_t u;
        const double v = chunk(i, k);
        std::memcpy(&u, &v, 8);
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
        u = __builtin_bswap64(u);
#endif
        std::memcpy(&b[at + static_cast<size_t>(i) * 8], &u, 8);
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
    VGYRO_RETURN_IF_ERROR(out_->Close());
    nlohmann::json j;
    j["format"] = "vgyro-record";
    j["version"] = 1;
    j["sample_period_s"] = T_;
    j["gyros"] = names_;
    j["epochs"] = k_;
    j["layout"] = "float64 little-endian, row-major epochs";
    const std::string sidecar = SidecarPath(path_);
    std::ofstream f(sidecar, std::ios::binary);
    if (!f) return NotFoundError(sidecar + ": cannot open for writing");
    f << j.dump(2) << "\n";
    f.close();
    if (!f) return DataLossError(sidecar + ": write failed");
    return OkStatus();
  }

 private:
  std::unique_ptr<ByteOutput> out_;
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
  if (allow_missing && input != InputKind::kRate) {
    return InvalidArgumentError("missing samples (NaN cells) are supported for rate input only, not angle input");
  }
  for (size_t i = 0; i < columns.size(); ++i) {
    if (columns[i].empty()) return InvalidArgumentError("--columns: empty column name");
    for (size_t k = 0; k < i; ++k) {
      if (columns[k] == columns[i]) return InvalidArgumentError("--columns: '" + columns[i] + "' given twice");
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
  std::vector<double> data;
  std::vector<double> times;
  const bool has_time = reader->timing().has_time_column;
  Eigen::MatrixXd chunk;
  Eigen::VectorXd t;
  while (true) {
    VGYRO_ASSIGN_OR_RETURN(Eigen::Index n, reader->Next(&chunk, kChunk, has_time ? &t : nullptr));
    if (n == 0) break;
    data.insert(data.end(), chunk.data(), chunk.data() + n * g);
    if (has_time) times.insert(times.end(), t.data(), t.data() + n);
  }
  GyroRecord rec;
  const Eigen::Index N = static_cast<Eigen::Index>(data.size()) / g;
  rec.samples = Eigen::Map<const Eigen::MatrixXd>(data.data(), g, N);
  rec.sample_period_s = reader->sample_period_s();
  rec.gyro_names = reader->gyro_names();
  rec.kind = options.input;
  if (has_time) rec.time_s = Eigen::Map<const Eigen::VectorXd>(times.data(), N);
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
  VGYRO_ASSIGN_OR_RETURN(auto out, ByteOutput::Open(path, gz, options.gzip_level));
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
