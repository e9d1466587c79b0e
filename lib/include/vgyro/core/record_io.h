// vgyro/core/record_io.h: streaming readers and writers for array records (INTERFACES.md).
//
// CSV: comma separated, optional header naming every column; a column named `t_s` (seconds) or
// `timestamp_ns` is time, every other column is one gyro. Without a header the columns are
// g0..g{n-1} and ReadOptions::sample_rate_hz is required. Lines starting with '#' are comments.
// Binary: little-endian float64, row-major epochs (g values per epoch, no time column), with a
// JSON sidecar `<file>.json` holding `sample_period_s` and `gyros`.
// Either may be gzip-compressed (`.gz`, detected from the magic bytes). Path "-" is stdin/stdout.
//
// Errors name the place: "FILE:LINE: what is wrong", with the column where one is at fault:
//   kInvalidArgument  non-numeric or empty cell, wrong column count, non-finite value (NaN, inf),
//                     time not increasing or duplicated, header problems, missing sidecar keys,
//                     --sample-rate disagreeing with the time column by more than 1 %
//   kOutOfRange       empty file, header only, or too few rows to find the sample period
//   kNotFound         missing file or sidecar, unknown --columns name
//   kDataLoss         binary size not a multiple of 8 g bytes, truncated or corrupt gzip data
// Also refused: lines longer than ReadOptions::max_line_bytes, more than max_columns columns, names that
// are not valid UTF-8 or hold a quote, comma or control character (CSV header and sidecar alike; a UTF-8
// byte order mark before the header is skipped), duplicate keys in the sidecar, a sidecar whose "epochs"
// or "dtype" disagree with the data (kDataLoss / kInvalidArgument), and gzip data followed by anything that
// is not another gzip member (kDataLoss; concatenated members are read whole).
// Units: gyro values are multiplied by RateUnitToRadPerS(rate_unit) (rate input, giving rad/s; angle
// input is scaled by the same factor, so deg/s gives deg -> rad). timestamp_ns is integer nanoseconds.
// Sample period: ReadOptions::sample_rate_hz if set (checked against the time column when there is
// one), else the sidecar, else the median step of the first (up to 1024) time steps. A later change of
// rate is counted in TimingReport::rate_changes.
// Time gaps and rate jitter are not errors: they are counted in TimingReport, which the caller
// must show to the user.
//
// Example (streaming, constant memory):
//   auto reader = vgyro::RecordReader::Open("run.csv.gz", {});
//   Eigen::MatrixXd chunk;
//   while (true) {
//     auto n = (*reader)->Next(&chunk, 65536);      // chunk is g x n, rad/s
//     if (!n.ok()) return n.status();
//     if (*n == 0) break;
//     accumulator.Push(chunk.leftCols(*n));
//   }
#ifndef VGYRO_CORE_RECORD_IO_H_
#define VGYRO_CORE_RECORD_IO_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/gyro_record.h"
#include "vgyro/core/status.h"
#include "vgyro/core/time_column.h"
#include "vgyro/core/units.h"

namespace vgyro {

enum class RecordFormat { kAuto, kCsv, kBinary };

struct ReadOptions {
  double sample_rate_hz = 0.0;            // required when the file has no time column (CSV) or no sidecar
  RateUnit rate_unit = RateUnit::kRadPerS;  // unit of the gyro columns (rate input; angle input is in rad*unit*s)
  InputKind input = InputKind::kRate;
  std::vector<std::string> columns;       // gyro columns to keep, by name (empty: all)
  RecordFormat format = RecordFormat::kAuto;  // kAuto: binary if a sidecar `<path>.json` exists
  // A time step larger than (1 + gap_tolerance) * T counts as a gap.
  double gap_tolerance = 0.5;
  // Missing samples: a gyro cell that is NaN (CSV: nan, NaN, or empty; binary: any NaN) means "this gyro
  // has no sample at this epoch" and is returned as NaN (the fusers' dropout convention) and counted in
  // TimingReport::missing_samples. Rate input only. +-Inf and non-numbers stay errors, and so does a NaN
  // time. Off by default: statistics and calibration need every sample.
  bool allow_missing = false;
  // Limits, checked before allocating (raise them for unusual records; docs/bad_input.md):
  size_t max_line_bytes = size_t{1} << 20;  // longest CSV line (and largest sidecar), bytes
  int max_columns = 4096;                   // CSV columns / sidecar gyros
  // ReadRecord (the whole record in memory): refused with kOutOfRange, saying how much it needs, when the
  // samples (and times) would take more than this many bytes.
  std::int64_t max_record_bytes = std::int64_t{16} << 30;  // 16 GiB
  // ReadRecord: keep the time column in GyroRecord::time_s. false saves 8 bytes per epoch for a caller that
  // uses the sample period only (the times are still checked: increasing, gaps, rate changes).
  bool keep_times = true;
  Status Validate() const;
};

// Timing findings: gaps and jitter are reported, never silently accepted.
struct TimingReport {
  std::int64_t epochs = 0;                 // epochs read so far
  std::int64_t comment_lines = 0;          // '#' lines skipped (CSV)
  std::int64_t gaps = 0;                   // time steps > (1 + gap_tolerance) T
  std::int64_t first_gap_line = 0;         // line of the first gap (0: none)
  double largest_gap_s = 0.0;
  double min_dt_s = 0.0, max_dt_s = 0.0;   // range of time steps (0 when there is no time column)
  double jitter_rms_s = 0.0;               // RMS deviation of the time steps from T
  bool has_time_column = false;
  double median_dt_s = 0.0;                // median of the first time steps (0 without a time column)
  // |median_dt - T| / T when ReadOptions::sample_rate_hz was given as well as a time column (<= 1 %).
  double rate_mismatch_rel = 0.0;
  bool compressed = false;                 // the input was gzip data
  std::int64_t missing_samples = 0;        // NaN gyro cells accepted (ReadOptions::allow_missing)
  // A later change of sample rate: a block of 1024 steps (without gaps) whose mean step differs from T by
  // more than 1 %. Counted over the whole record, not only the first rows that set T.
  std::int64_t rate_changes = 0;
  std::int64_t first_rate_change_line = 0;   // line where the first such block ends (0: none)
  double rate_change_mean_dt_s = 0.0;        // mean step of that block
  // One line for the user, e.g. "12000 epochs, 2 gaps (largest 0.5 s, first at line 301), jitter 1e-5 s rms".
  std::string Summary() const;
};

class RecordReader {
 public:
  static StatusOr<std::unique_ptr<RecordReader>> Open(const std::string& path, const ReadOptions& options);
  virtual ~RecordReader() = default;

  const std::vector<std::string>& gyro_names() const { return names_; }
  int num_gyros() const { return static_cast<int>(names_.size()); }
  // From the sidecar, the sample rate option, or the time column (median step of the first rows).
  double sample_period_s() const { return sample_period_s_; }
  const std::string& path() const { return path_; }
  // The number of epochs when it is known before reading (a plain binary file), else -1.
  std::int64_t epochs_hint() const { return epochs_hint_; }

  // Reads up to max_epochs epochs into *chunk (resized to g x max_epochs; the first n columns are
  // valid) and, when the file has a time column and time_s != nullptr, their times. Returns n; 0 at the end.
  virtual StatusOr<Eigen::Index> Next(Eigen::MatrixXd* chunk, Eigen::Index max_epochs,
                                      Eigen::VectorXd* time_s = nullptr) = 0;
  virtual const TimingReport& timing() const = 0;

 protected:
  RecordReader() = default;
  std::string path_;
  std::vector<std::string> names_;
  double sample_period_s_ = 0.0;
  std::int64_t epochs_hint_ = -1;
};

// Reads the whole record into memory (peak <= 1.25 x its size; refused with kOutOfRange, saying how
// much it needs, beyond ReadOptions::max_record_bytes or when the allocation fails).
StatusOr<GyroRecord> ReadRecord(const std::string& path, const ReadOptions& options,
                                TimingReport* timing = nullptr);
// The same, with the time column (when the file has one and options.keep_times) in *times instead of in
// GyroRecord::time_s, which stays empty: held exactly in about 0.4 bytes an epoch on a regular decimal grid,
// 1.4-4.4 with jitter (vgyro/core/time_column.h). For a caller that needs the times beside a large record (the
// static detector of `vgyro calibrate`). max_record_bytes counts the column at the bytes an epoch it has taken
// so far, from its 4096th epoch (8 before: a record of known size is checked before reading at 8). *times is
// emptied first; null: the overload above.
StatusOr<GyroRecord> ReadRecord(const std::string& path, const ReadOptions& options, TimingReport* timing,
                                TimeColumn* times);

struct WriteOptions {
  RecordFormat format = RecordFormat::kAuto;  // kAuto: binary for .bin / .bin.gz, CSV otherwise
  bool gzip = false;                          // also implied by a ".gz" suffix
  bool time_column = true;                    // CSV: write t_s first
  int precision = 17;                         // CSV significant digits (>= 17: shortest exact round trip)
  int gzip_level = 1;                         // 1 (fast) .. 9 (small)
  bool fsync = false;                         // fsync the file before renaming it into place
};

// Streaming writer (e.g. for `vgyro simulate` of records larger than memory).
class RecordWriter {
 public:
  static StatusOr<std::unique_ptr<RecordWriter>> Open(const std::string& path, const std::vector<std::string>& gyro_names,
                                                      double sample_period_s, const WriteOptions& options);
  virtual ~RecordWriter() = default;
  // chunk: g x n epochs; times are k * T counted from the first epoch written.
  virtual Status Append(const Eigen::Ref<const Eigen::MatrixXd>& chunk) = 0;
  // As Append, with explicit epoch times (size n, s) for the CSV t_s column; binary ignores them.
  virtual Status AppendWithTimes(const Eigen::Ref<const Eigen::MatrixXd>& chunk,
                                 const Eigen::Ref<const Eigen::VectorXd>& time_s) = 0;
  virtual std::int64_t epochs_written() const = 0;
  // Flushes and writes the sidecar (binary). Must be called: a file path is written to a temporary file in
  // the same folder and renamed onto its final name here (vgyro/core/output_file.h); without Close() (an
  // error, an interruption) the destructor removes the temporary file and the final name is untouched.
  virtual Status Close() = 0;
};

// Writes record.time_s as the t_s column when present (CSV), else k * T.
Status WriteRecord(const GyroRecord& record, const std::string& path, const WriteOptions& options);

// The sidecar name of a binary record: path + ".json".
std::string SidecarPath(const std::string& path);

}  // namespace vgyro

#endif  // VGYRO_CORE_RECORD_IO_H_
