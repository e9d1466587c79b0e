// tools/calibrate_stream.h.
#include "calibrate_stream.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <filesystem>
#include <fstream>
#include <ostream>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "vgyro/calib/whittle_stream.h"

namespace vgyro::tools {
namespace {

// A gzip file starts with 1f 8b (its length says nothing about the epochs).
bool IsGzip(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  unsigned char b[2] = {0, 0};
  f.read(reinterpret_cast<char*>(b), 2);
  return f.gcount() == 2 && b[0] == 0x1f && b[1] == 0x8b;
}

// The static detector's rotation test on streamed epochs (tools/segments.cc, FindSegments on one piece): window
// variances (Stats' formula) in single precision, one window per w epochs, the last taking the remainder.
class RotationScreen {
 public:
  RotationScreen(int g, std::int64_t w) : g_(g), w_(w), pending_(g, 2 * w) {}
  void Push(const Eigen::Ref<const Eigen::MatrixXd>& chunk) {
    for (Eigen::Index k = 0; k < chunk.cols();) {
      const Eigen::Index take = std::min<Eigen::Index>(chunk.cols() - k, 2 * w_ - held_);
      pending_.middleCols(held_, take) = chunk.middleCols(k, take);
      held_ += take;
      k += take;
      if (held_ == 2 * w_) {  // the first w epochs are a window, and not the last: w more follow
        AddWindow(pending_.leftCols(w_));
        pending_.leftCols(w_) = pending_.rightCols(w_);
        held_ = w_;
      }
    }
  }
  // After the last epoch: the last window (w to 2w - 1 epochs, or the whole record when shorter than w), then
  // the floors and the largest mean of v / floor over the windows; 0 floors (quantized output) give +inf.
  double LargestVarianceRatio() {
    if (held_ >= 2) AddWindow(pending_.leftCols(held_));
    held_ = 0;
    const size_t W = var_.size() / static_cast<size_t>(g_);
    if (W == 0) return 0.0;
    std::vector<double> floor(static_cast<size_t>(g_));
    std::vector<float> v(W);
    for (int i = 0; i < g_; ++i) {
      for (size_t k = 0; k < W; ++k) v[k] = var_[k * static_cast<size_t>(g_) + static_cast<size_t>(i)];
      const size_t q = std::min(W - 1, static_cast<size_t>(0.25 * static_cast<double>(W)));
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(q), v.end());
      floor[static_cast<size_t>(i)] = v[q];
      if (!(v[q] > 0.0f)) return std::numeric_limits<double>::infinity();
    }
    double largest = 0.0;
    for (size_t k = 0; k < W; ++k) {
      double r = 0.0;
      for (int i = 0; i < g_; ++i) {
        r += static_cast<double>(var_[k * static_cast<size_t>(g_) + static_cast<size_t>(i)]) / floor[static_cast<size_t>(i)];
      }
      largest = std::max(largest, r / g_);
    }
    return largest;
  }
  static std::int64_t BytesPerEpoch(int g, std::int64_t w) { return (4 * static_cast<std::int64_t>(g)) / w + 1; }

 private:
  void AddWindow(const Eigen::Ref<const Eigen::MatrixXd>& b) {
    const Eigen::VectorXd mean = b.rowwise().mean();
    const double n = static_cast<double>(b.cols());
    const Eigen::VectorXd var = (b.colwise() - mean).rowwise().squaredNorm() / std::max(1.0, n - 1.0);
    for (int i = 0; i < g_; ++i) var_.push_back(static_cast<float>(var(i)));
  }
  int g_;
  std::int64_t w_;
  Eigen::MatrixXd pending_;
  Eigen::Index held_ = 0;
  std::vector<float> var_;  // window-major, g per window
};

std::string Mib(std::int64_t bytes) { return std::to_string((bytes + (std::int64_t{1} << 20) - 1) >> 20); }

}  // namespace

bool StreamableCalibration(const std::string& path, const ReadOptions& ro, const RealRecordArgs& args,
                           const CalibrationOptions& options) {
  return options.method == CalibrationMethod::kWhittle && ro.input == InputKind::kRate && !args.transforms() &&
         args.segments.empty() && path != "-" && !ro.allow_missing;
}

StatusOr<StreamedCalibration> CalibrateStreamed(const std::string& path, const ReadOptions& ro,
                                                const RealRecordArgs& args, const CalibrationOptions& options,
                                                std::int64_t max_bytes, std::ostream* log) {
  StreamedCalibration out;
  auto give_up = [&](std::string why) {
    out.result.reset();
    out.fallback_reason = std::move(why);
    return out;
  };
  VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<RecordReader> reader, RecordReader::Open(path, ro));
  const int g = reader->num_gyros();
  const double T = reader->sample_period_s();
  std::int64_t capacity = reader->epochs_hint();
  if (capacity < 0) {
    // CSV: every epoch takes at least two bytes per gyro (a digit and a separator), so the file's size bounds the
    // epochs. The storage is reserved as address space only; its pages are used as the samples arrive.
    if (IsGzip(path)) return give_up("a compressed file does not say how many epochs it holds");
    std::error_code ec;
    const auto size = std::filesystem::file_size(path, ec);
    if (ec) return give_up("the file's size is unknown (" + ec.message() + ")");
    capacity = static_cast<std::int64_t>(size) / (2 * g) + 2;
  }
  const std::int64_t w = std::max<std::int64_t>(8, static_cast<std::int64_t>(std::llround(args.window_s / T)));
  const std::int64_t per_epoch = WhittleRecordStream::BytesPerEpoch(g) + RotationScreen::BytesPerEpoch(g, w);
  const auto too_much = [&](std::int64_t n) {
    return OutOfRangeError(path + ": calibrating this record (streamed) needs more than " + Mib(n * per_epoch) +
                           " MiB (its samples in single precision), more than the limit of " + Mib(max_bytes) +
                           " MiB (--max-memory MIB raises it)");
  };
  if (reader->epochs_hint() >= 0 && reader->epochs_hint() * per_epoch > max_bytes) {
    return too_much(reader->epochs_hint());  // known before reading (a binary file)
  }
  VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<WhittleRecordStream> stream,
                         WhittleRecordStream::Create(reader->gyro_names(), T, capacity, options));
  RotationScreen rotation(g, w);
  constexpr Eigen::Index kChunk = 1 << 16;
  Eigen::MatrixXd chunk;
  Eigen::VectorXd times;
  double last_time = std::nan("");
  std::int64_t epochs = 0;
  for (;;) {
    VGYRO_ASSIGN_OR_RETURN(const Eigen::Index n, reader->Next(&chunk, kChunk, &times));
    if (n == 0) break;
    if (times.size() >= n) {
      // FindSegments splits the record at a step above 1.5 T: that record is calibrated in segments.
      for (Eigen::Index k = 0; k < n; ++k) {
        if (k + epochs > 0 && times(k) - (k > 0 ? times(k - 1) : last_time) > 1.5 * T) {
          return give_up("a time gap at epoch " + std::to_string(epochs + k) + " splits the record into segments");
        }
      }
      last_time = times(n - 1);
    }
    if (!chunk.leftCols(n).allFinite()) return give_up("the record has missing samples");
    epochs += n;
    if (epochs * per_epoch > max_bytes) return too_much(epochs);
    if (epochs > capacity) return give_up("the file holds more epochs than its size allowed for");
    VGYRO_RETURN_IF_ERROR(stream->Push(chunk.leftCols(n)));
    rotation.Push(chunk.leftCols(n));
  }
  chunk = Eigen::MatrixXd();
  out.timing = reader->timing();
  out.epochs = epochs;
  reader.reset();
  const double ratio = rotation.LargestVarianceRatio();
  if (!(ratio <= 99.0)) {
    return give_up(std::isinf(ratio) ? "a gyro's output is constant in most windows (quantized)"
                                     : "a window's variance is near or above 100 times the noise floor (rotation?)");
  }
  if (epochs < 2) return give_up("the record has fewer than 2 epochs");
  if (log != nullptr) {
    *log << "vgyro calibrate: " << path << ": streamed (" << epochs << " epochs; the samples held in single "
         << "precision, " << Mib(epochs * WhittleRecordStream::BytesPerEpoch(g)) << " MiB)\n";
  }
  auto cal = stream->Finish();
  if (!cal.ok() && cal.status().code() == StatusCode::kFailedPrecondition) return give_up(cal.status().message());
  if (!cal.ok()) return cal.status();
  out.result = std::move(*cal);
  return out;
}

}  // namespace vgyro::tools
