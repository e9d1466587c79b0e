// The binary record reader (record_readers.h): the JSON sidecar (names, sample period, epoch count; duplicate
// keys refused), then float64 little-endian epochs read in blocks from the byte stream (byte_input.h), the
// requested gyros picked out, checked finite and scaled.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "byte_input.h"
#include "json_strict.h"
#include "record_readers.h"
#include "record_text.h"

namespace vgyro::record_internal {
namespace {

using internal::ByteInput;

struct Sidecar {
  double sample_period_s = 0.0;  // 0: absent
  std::vector<std::string> gyros;
  std::int64_t epochs = -1;      // -1: absent
};

// JSON text to an object, refusing duplicate keys (json_strict.h).
StatusOr<nlohmann::json> ParseJsonStrict(const std::string& text, const std::string& source) {
  std::string duplicate;
  VGYRO_ASSIGN_OR_RETURN(nlohmann::json j, internal::ParseJsonNotingDuplicates(text, source, &duplicate));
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
      // With every gyro in file order on a little-endian machine the file's epochs are the chunk's columns:
      // the bytes are read straight into the chunk and checked (and scaled) in place, without the copy
      // through raw_. Otherwise they are read into raw_ and picked out from there.
      char* const dst = in_place_ ? reinterpret_cast<char*>(chunk->data() + n * g) : nullptr;
      char* const buf = in_place_ ? dst : (raw_.size() < want ? (raw_.resize(want), raw_.data()) : raw_.data());
      size_t have = carry_;
      if (have > 0 && in_place_) std::memcpy(buf, raw_.data(), have);
      carry_ = 0;
      if (have < want && !eof_) {
        auto got = in_->Read(buf + have, want - have);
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
      Status s = in_place_ ? CheckInPlace(epochs, chunk->data() + n * g, timing_.epochs + n)
                           : Convert(epochs, chunk->data() + n * g, timing_.epochs + n);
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
#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
    in_place_ = identity_;
#endif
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

  // The in-place path (in_place_): out holds the file's bytes of `epochs` epochs, which are its doubles (every
  // gyro, file order, little-endian). A block of finite values is only scaled (not even that for rad/s); a
  // block with a non-finite value is redone epoch by epoch as in Convert, each epoch checked before it is scaled.
  Status CheckInPlace(size_t epochs, double* out, Eigen::Index first_epoch) {
    const size_t g = cols_.size();
    const size_t count = epochs * g;
    // Inf and NaN have every exponent bit set, and only they carry into bit 63 when one more unit of the
    // exponent is added: the test of std::isfinite on the bits, with AND, ADD and OR only, so that it vectorizes.
    constexpr std::uint64_t kExponent = 0x7ff0000000000000ULL, kExponentUnit = 0x0010000000000000ULL;
    std::uint64_t bad = 0;
    for (size_t i = 0; i < count; ++i) {
      std::uint64_t u;
      std::memcpy(&u, out + i, 8);
      bad |= (u & kExponent) + kExponentUnit;
    }
    if ((bad >> 63) == 0) {
      if (scale_ != 1.0) {
        for (size_t i = 0; i < count; ++i) out[i] *= scale_;
      }
      return OkStatus();
    }
    for (size_t k = 0; k < epochs; ++k) {
      double* row = out + k * g;
      bool finite = true;
      for (size_t i = 0; i < g; ++i) finite &= std::isfinite(row[i]);
      if (!finite) {
        VGYRO_RETURN_IF_ERROR(CheckEpoch(first_epoch + static_cast<std::int64_t>(k), [&](size_t i) { return row[i]; }));
      }
      for (size_t i = 0; i < g; ++i) row[i] *= scale_;
    }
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
        VGYRO_RETURN_IF_ERROR(CheckEpoch(first_epoch + static_cast<std::int64_t>(k), [&](size_t i) {
          return LoadLittleEndianDouble(row + static_cast<size_t>(cols_[i]) * 8);
        }));
      }
    }
    return OkStatus();
  }

  // An epoch with a non-finite value, value(i) being its selected gyro i as read (before scaling): its NaN
  // counted as missing samples (ReadOptions::allow_missing), or the first other non-finite value named with
  // its byte offset in the file.
  template <typename Value>
  Status CheckEpoch(std::int64_t epoch, const Value& value) {
    for (size_t i = 0; i < cols_.size(); ++i) {
      const double v = value(i);
      if (options_.allow_missing && std::isnan(v)) {
        ++timing_.missing_samples;
        continue;
      }
      if (!std::isfinite(v)) {
        return InvalidArgumentError(name_ + ": epoch " + std::to_string(epoch) + " (byte " +
                                    std::to_string(epoch * static_cast<std::int64_t>(file_gyros_) * 8 + cols_[i] * 8) +
                                    "), gyro '" + names_[i] + "': non-finite value " + FormatDouble(v));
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
  bool in_place_ = false;  // identity_ on a little-endian machine: bytes read straight into the chunk
  double scale_ = 1.0;
  std::vector<char> raw_;
  size_t carry_ = 0;
  bool eof_ = false;
  TimingReport timing_;
  Status error_;
};


}  // namespace

StatusOr<std::unique_ptr<RecordReader>> OpenBinaryReader(const std::string& path, const std::string& sidecar_path,
                                                         const ReadOptions& options) {
  return BinaryReader::Create(path, sidecar_path, options);
}

}  // namespace vgyro::record_internal
