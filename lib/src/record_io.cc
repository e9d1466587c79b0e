// Record reading (record_io.h): the options, the timing summary, the choice of reader (record_readers.h:
// csv_reader.cc, binary_reader.cc) and the whole-record read. The writers are in record_writers.cc, the byte
// stream (plain or gzip) in byte_input.cc, the shared text helpers in record_text.cc.
#include "vgyro/core/record_io.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <new>
#include <sstream>
#include <string>
#include <utility>

#include "record_readers.h"
#include "record_text.h"
#include "vgyro/core/huge_pages.h"

namespace vgyro {

using record_internal::EndsWith;
using record_internal::FileExists;
using record_internal::FormatDouble;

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
  if (format == RecordFormat::kBinary) return record_internal::OpenBinaryReader(path, sidecar, options);
  return record_internal::OpenCsvReader(path, options);
}

StatusOr<GyroRecord> ReadRecord(const std::string& path, const ReadOptions& options, TimingReport* timing) {
  return ReadRecord(path, options, timing, nullptr);
}

StatusOr<GyroRecord> ReadRecord(const std::string& path, const ReadOptions& options, TimingReport* timing,
                                TimeColumn* compact_times) {
  if (compact_times != nullptr) *compact_times = TimeColumn();
  VGYRO_ASSIGN_OR_RETURN(auto reader, RecordReader::Open(path, options));
  const Eigen::Index g = reader->num_gyros();
  const Eigen::Index kChunk = 65536;
  const bool has_time = reader->timing().has_time_column && options.keep_times;
  // The bytes an epoch against max_record_bytes: 8 per gyro, and 8 for a time kept in a plain vector. A compact
  // column (TimeColumn) is counted at the bytes an epoch it has taken so far (with its reserve: slightly
  // conservative) once it holds 4096 epochs, at 8 before (nothing is known of its times: the check of a record
  // of known size, made before reading, stays conservative).
  const auto per_epoch_bytes = [&]() -> double {
    double b = 8.0 * static_cast<double>(g);
    if (!has_time) return b;
    if (compact_times != nullptr && compact_times->size() >= 4096) {
      return b + static_cast<double>(compact_times->bytes()) / static_cast<double>(compact_times->size());
    }
    return b + 8.0;
  };
  const auto exceeds = [&](std::int64_t epochs) {
    return static_cast<double>(epochs) * per_epoch_bytes() > static_cast<double>(options.max_record_bytes);
  };
  const std::string name = path == "-" ? "<stdin>" : path;
  auto too_big = [&](std::int64_t epochs) {
    return OutOfRangeError(name + ": reading the whole record needs at least " + std::to_string(epochs) +
                           " epochs x " + std::to_string(static_cast<long long>(std::ceil(per_epoch_bytes()))) +
                           " bytes = " +
                           std::to_string(static_cast<long long>(
                               std::ceil(static_cast<double>(epochs) * per_epoch_bytes() /
                                         static_cast<double>(std::int64_t{1} << 20)))) +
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
  if (exceeds(capacity)) return too_big(capacity);
  try {
    rec.samples.resize(g, capacity);
    // Only a record of known size: a growing one would have its untouched capacity made resident in 2 MiB pages
    // (measured on a 1e6 x 6 CSV: peak RSS 1.27x -> 1.88x the record, CPU +50 %).
    if (reader->epochs_hint() >= 0) AdviseHugePages(rec.samples.data(), static_cast<std::size_t>(rec.samples.size()) * sizeof(double));
    // The times grow with the samples, into `times` or the compact column.
    const auto reserve_times = [&](Eigen::Index n) {
      if (!has_time) return;
      if (compact_times != nullptr) {
        compact_times->Reserve(n);
      } else {
        times.conservativeResize(n);
      }
    };
    if (has_time) {
      if (compact_times != nullptr) {
        compact_times->Reserve(capacity);
      } else {
        times.resize(capacity);
      }
    }
    Eigen::MatrixXd chunk;
    Eigen::VectorXd t;
    while (true) {
      VGYRO_ASSIGN_OR_RETURN(Eigen::Index n, reader->Next(&chunk, kChunk, has_time ? &t : nullptr));
      if (n == 0) break;
      if (n_total + n > capacity) {
        const Eigen::Index want = std::max(n_total + n, capacity + capacity / 4);
        if (exceeds(want)) return too_big(n_total + n);
        capacity = want;
        rec.samples.conservativeResize(g, capacity);
        reserve_times(capacity);
      }
      rec.samples.middleCols(n_total, n) = chunk.leftCols(n);
      if (has_time && compact_times != nullptr) {
        for (Eigen::Index k = 0; k < n; ++k) compact_times->Append(t[k]);
      } else if (has_time) {
        times.segment(n_total, n) = t.head(n);
      }
      n_total += n;
    }
    if (n_total != capacity) {
      rec.samples.conservativeResize(g, n_total);
      if (has_time && compact_times == nullptr) times.conservativeResize(n_total);
    }
    if (has_time && compact_times != nullptr) compact_times->ShrinkToFit();
  } catch (const std::bad_alloc&) {
    return too_big(std::max<Eigen::Index>(n_total, capacity));
  }
  rec.sample_period_s = reader->sample_period_s();
  rec.gyro_names = reader->gyro_names();
  rec.kind = options.input;
  if (has_time && compact_times == nullptr) rec.time_s = std::move(times);
  if (timing != nullptr) *timing = reader->timing();
  return rec;
}


}  // namespace vgyro
