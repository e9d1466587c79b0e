// The record writers (record_io.h): CSV rows formatted with std::to_chars, binary epochs written as they lie
// in memory, both through a temporary file renamed into place (output_file.h); the binary sidecar last.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "record_text.h"
#include "vgyro/core/atomic_file.h"
#include "vgyro/core/output_file.h"
#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

using record_internal::EndsWith;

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
