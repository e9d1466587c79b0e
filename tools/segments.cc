#include "segments.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include "noise_floor.h"
#include "text_table.h"  // WriteTextFile
#include "vgyro/calib/segmented_calibrate.h"

namespace vgyro::tools {
namespace {

struct MapEntry {
  std::string name, source;
  double sign = 1.0;
};

StatusOr<std::vector<MapEntry>> ParseMap(const std::vector<std::string>& spec) {
  std::vector<MapEntry> out;
  for (const std::string& item : spec) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 >= item.size()) {
      return InvalidArgumentError("--map: '" + item + "' is not NAME=SOURCE or NAME=-SOURCE");
    }
    MapEntry e;
    e.name = item.substr(0, eq);
    e.source = item.substr(eq + 1);
    if (e.source[0] == '-' || e.source[0] == '+') {
      e.sign = e.source[0] == '-' ? -1.0 : 1.0;
      e.source = e.source.substr(1);
    }
    if (e.source.empty()) return InvalidArgumentError("--map: '" + item + "' names no source column");
    for (const auto& o : out) {
      if (o.name == e.name) return InvalidArgumentError("--map: gyro '" + e.name + "' is mapped twice");
    }
    out.push_back(e);
  }
  return out;
}

int FindName(const std::vector<std::string>& names, const std::string& n) {
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == n) return static_cast<int>(i);
  }
  return -1;
}

// The verdicts of one window of the static detector, one bit each (a byte per window: at T = 1 s there are N / 8
// windows). With v = the mean over gyros of var / floor, level = the rms over gyros of (mean - local level) /
// sigma and accel_v = the max over accelerometer channels of var / floor, only the comparisons are kept (both of
// v's: a NaN v is neither static nor moving by variance). The windows' epochs are not stored: WindowGrid.
enum WindowVerdict : std::uint8_t {
  kVarStatic = 1,    // v <= variance factor: its mean enters the neighbours' local level
  kVarMoving = 2,    // v > variance factor
  kAccelMoving = 4,  // accel_v > variance factor (with accelerometer channels)
  kMoving = 8,
  kRotation = 16,    // v > 100
};

// The p-quantile of v (the element of rank floor(p n), capped at n - 1), selected in v itself (reordered; no copy).
double QuantileInPlace(std::vector<double>* v, double p) {
  if (v->empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t k = std::min(v->size() - 1, static_cast<size_t>(p * static_cast<double>(v->size())));
  std::nth_element(v->begin(), v->begin() + static_cast<std::ptrdiff_t>(k), v->end());
  return (*v)[k];
}

// The rate samples the detector reads: the record's own for rate input; for angle input the rates of
// GyroRecord::AsRate(), (theta_{k+1} - theta_k) / T stamped at the later epoch, formed where they are read (a
// window, an epoch: the same expression, so bit-identical) instead of as a second record-sized array.
class RateSamples {
 public:
  // column: the record's time column when it was read compactly (used where rec.time_s is empty).
  explicit RateSamples(const GyroRecord& rec, const TimeColumn* column = nullptr)
      : rec_(rec), column_(column), angle_(rec.kind == InputKind::kAngle) {}
  std::int64_t epochs() const {
    return angle_ ? std::max<std::int64_t>(rec_.num_epochs() - 1, 0) : rec_.num_epochs();
  }
  // Epochs [begin, begin + n), g x n.
  Eigen::MatrixXd Columns(std::int64_t begin, std::int64_t n) const {
    if (!angle_) return rec_.samples.middleCols(begin, n);
    return (rec_.samples.middleCols(begin + 1, n) - rec_.samples.middleCols(begin, n)) / rec_.sample_period_s;
  }
  bool Finite(std::int64_t k) const {
    if (!angle_) return rec_.samples.col(k).allFinite();
    return ((rec_.samples.col(k + 1) - rec_.samples.col(k)) / rec_.sample_period_s).allFinite();
  }
  // The rate epochs' time column (AsRate: the angle record's from its second epoch); null when there is none.
  double sample_period_s() const { return rec_.sample_period_s; }
  const double* times() const {
    if (rec_.time_s.size() != rec_.num_epochs() || epochs() == 0) return nullptr;
    return rec_.time_s.data() + (angle_ ? 1 : 0);
  }
  // Where times() is null: the compact column, whose rate epoch k is its epoch k + time_offset(); else null.
  const TimeColumn* column() const {
    if (times() != nullptr || column_ == nullptr || column_->size() != rec_.num_epochs() || epochs() == 0) return nullptr;
    return column_;
  }
  std::int64_t time_offset() const { return angle_ ? 1 : 0; }

 private:
  const GyroRecord& rec_;
  const TimeColumn* column_;
  bool angle_;
};

// The epoch times of RateEpochTimes(rec), one at a time: the time column where the record has one, else the same
// LinSpaced expression evaluated at k (bit-identical to the materialized vector), so that the detector needs no
// record-length array of times.
class EpochClock {
 public:
  explicit EpochClock(const RateSamples& x)
      : times_(x.times()),
        column_(x.column()),
        offset_(x.time_offset()),
        grid_(Eigen::VectorXd::LinSpaced(x.epochs(), 0.0,
                                         x.sample_period_s() * static_cast<double>(x.epochs() - 1))) {}
  double operator()(std::int64_t k) const {
    return times_ != nullptr ? times_[k] : column_ != nullptr ? (*column_)(k + offset_) : grid_(k);
  }

 private:
  const double* times_;
  const TimeColumn* column_;
  std::int64_t offset_;
  decltype(Eigen::VectorXd::LinSpaced(1, 0.0, 1.0)) grid_;
};

// std::lower_bound(times, times + n, v) - times over the clock's times: the first k in [0, n) with !(t(k) < v), by
// the same bisection as libstdc++'s (the same index also where the times are not sorted).
std::int64_t LowerBound(const EpochClock& t, std::int64_t n, double v) {
  std::int64_t first = 0, len = n;
  while (len > 0) {
    const std::int64_t half = len >> 1;
    const std::int64_t middle = first + half;
    if (t(middle) < v) {
      first = middle + 1;
      len = len - half - 1;
    } else {
      len = half;
    }
  }
  return first;
}

// EpochTimes of the rate samples (for angle input: of rec.AsRate()).
Eigen::VectorXd RateEpochTimes(const GyroRecord& rec, const TimeColumn* column = nullptr) {
  const RateSamples x(rec, column);
  const std::int64_t n = x.epochs();
  if (x.times() != nullptr) return Eigen::Map<const Eigen::VectorXd>(x.times(), n);
  if (x.column() != nullptr) {
    Eigen::VectorXd v(n);
    for (std::int64_t k = 0; k < n; ++k) v[k] = (*x.column())(k + x.time_offset());
    return v;
  }
  return Eigen::VectorXd::LinSpaced(n, 0.0, rec.sample_period_s * static_cast<double>(n - 1));
}

// Valid pieces: split at timestamp gaps and at epochs with a missing (NaN) gyro sample.
std::vector<TimeInterval> ValidPieces(const RateSamples& x, const EpochClock& t, double T, std::int64_t* gaps,
                                      std::int64_t* missing) {
  const std::int64_t N = x.epochs();
  std::vector<TimeInterval> out;
  std::int64_t start = -1;
  *gaps = 0;
  *missing = 0;
  for (std::int64_t k = 0; k < N; ++k) {
    const bool bad = !x.Finite(k);
    const bool gap = k > 0 && t(k) - t(k - 1) > 1.5 * T;
    if (gap) ++*gaps;
    if (bad) ++*missing;
    if (start >= 0 && (bad || gap)) {
      out.push_back({start, k});
      start = -1;
    }
    if (!bad && start < 0) start = k;
  }
  if (start >= 0) out.push_back({start, N});
  return out;
}

// The windows of w epochs that tile each valid piece of >= 2 epochs (at least one per piece; the last one of a
// piece takes its remainder), numbered in order, with their epochs computed from the pieces instead of stored.
class WindowGrid {
 public:
  WindowGrid(const std::vector<TimeInterval>& pieces, std::int64_t w) : w_(w) {
    for (const auto& p : pieces) {
      const std::int64_t L = p.end - p.begin;
      if (L < 2) continue;
      const std::int64_t nw = std::max<std::int64_t>(1, L / w);
      runs_.push_back({count_, p.begin, p.end, nw});
      count_ += static_cast<size_t>(nw);
    }
  }
  size_t size() const { return count_; }
  std::int64_t begin(size_t k) const {
    const Run& r = RunOf(k);
    return r.begin + static_cast<std::int64_t>(k - r.first) * w_;
  }
  std::int64_t end(size_t k) const {
    const Run& r = RunOf(k);
    const std::int64_t i = static_cast<std::int64_t>(k - r.first);
    return i + 1 == r.windows ? r.end : r.begin + i * w_ + w_;
  }
  std::int64_t length(size_t k) const { return end(k) - begin(k); }

 private:
  struct Run {
    size_t first;  // the piece's first window
    std::int64_t begin, end, windows;
  };
  const Run& RunOf(size_t k) const {  // the last run with first <= k
    const auto it = std::upper_bound(runs_.begin(), runs_.end(), k, [](size_t v, const Run& r) { return v < r.first; });
    return *(it - 1);
  }
  std::int64_t w_;
  size_t count_ = 0;
  std::vector<Run> runs_;
};

void Stats(const Eigen::MatrixXd& b, Eigen::VectorXd* mean, Eigen::VectorXd* var) {
  *mean = b.rowwise().mean();
  const double n = static_cast<double>(b.cols());
  *var = (b.colwise() - *mean).rowwise().squaredNorm() / std::max(1.0, n - 1.0);
}

void MergeInto(std::vector<TimeInterval>* v, std::int64_t b, std::int64_t e) {
  if (!v->empty() && v->back().end >= b) {
    v->back().end = std::max(v->back().end, e);
  } else {
    v->push_back({b, e});
  }
}

std::string Fixed(double v, int digits) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(digits) << v;
  return os.str();
}

double EpochTime(const EpochTimeAxis& t, double /*T*/, std::int64_t k) { return t(k); }

// Given intervals: lines "begin_s,end_s" (or whitespace separated), '#' comments, an optional header.
StatusOr<std::vector<std::pair<double, double>>> ReadSegmentFile(const std::string& path) {
  std::ifstream f(path);
  if (!f) return NotFoundError(path + ": cannot open the segment file");
  std::vector<std::pair<double, double>> out;
  std::string line;
  int lineno = 0;
  while (std::getline(f, line)) {
    ++lineno;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const size_t first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    std::string s = line;
    std::replace(s.begin(), s.end(), ',', ' ');
    std::istringstream is(s);
    double b = 0, e = 0;
    std::string rest;
    if (!(is >> b >> e)) {
      if (out.empty() && line.find("begin") != std::string::npos) continue;  // header
      return InvalidArgumentError(path + ":" + std::to_string(lineno) + ": expected 'begin_s,end_s', got '" + line +
                                  "'");
    }
    if (is >> rest) {
      return InvalidArgumentError(path + ":" + std::to_string(lineno) + ": more than two values in '" + line + "'");
    }
    if (!std::isfinite(b) || !std::isfinite(e) || !(e > b)) {
      return InvalidArgumentError(path + ":" + std::to_string(lineno) + ": the interval [" + Fixed(b, 3) + ", " +
                                  Fixed(e, 3) + ") is empty or not finite");
    }
    if (!out.empty() && b < out.back().second) {
      return InvalidArgumentError(path + ":" + std::to_string(lineno) +
                                  ": intervals must be increasing and disjoint (this one starts before the previous "
                                  "one ends)");
    }
    out.emplace_back(b, e);
  }
  if (out.empty()) return InvalidArgumentError(path + ": no intervals in the segment file");
  return out;
}

}  // namespace

void AddRealRecordOptions(CLI::App* app, RealRecordArgs* args, bool with_segments) {
  app->add_option("--map", args->map,
                  "gyro columns by name with sign and axis mapping, NAME=SRC or NAME=-SRC (e.g. a board mounted "
                  "upside down: imu2_z=-imu2_gyro_z); replaces --columns")
      ->delimiter(',');
  app->add_option("--scale", args->scale,
                  "the columns hold raw counts: value in --rate-unit = count * FACTOR (e.g. 0.0609756 = 1/16.4 "
                  "for a +-2000 deg/s MPU-9150 with --rate-unit deg/s)")
      ->check(CLI::Range(1e-300, 1e300));
  app->add_option("--full-scale", args->full_scale,
                  "saturation: |value| >= VALUE (in --rate-unit, after --scale; one value or one per gyro) is a "
                  "missing sample; it ends a segment")
      ->delimiter(',')
      ->check(CLI::PositiveNumber);
  if (!with_segments) return;
  app->add_option("--segments", args->segments,
                  "auto (static segments detected from the rates) or FILE (intervals 'begin_s,end_s' per line): "
                  "Allan statistics pooled over the segments, none straddling a boundary; gaps split segments");
  app->add_option("--segments-out", args->segments_out,
                  "write the segments used to this file (the --segments FILE format)");
  app->add_option("--accel-columns", args->accel_columns,
                  "accelerometer columns that also decide static or moving (--segments auto)")
      ->delimiter(',');
  app->add_option("--min-segment", args->min_segment_s, "shortest static segment kept, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--static-window", args->window_s, "window of the static detector, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app->add_option("--static-guard", args->guard_s, "time dropped next to motion, seconds")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app->add_option("--static-variance-factor", args->variance_factor,
                  "a window moves when its variance exceeds the noise floor by this factor")
      ->check(CLI::Range(1.0, 1e12))
      ->capture_default_str();
  app->add_option("--static-level-sigma", args->level_sigma,
                  "a window moves when its mean departs from the local static level by this many noise sd")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
}

Status AdjustReadOptions(const RealRecordArgs& args, ReadOptions* options) {
  VGYRO_ASSIGN_OR_RETURN(const std::vector<MapEntry> map, ParseMap(args.map));
  if (!map.empty()) {
    if (!options->columns.empty()) return InvalidArgumentError("--map and --columns: give one of them");
    for (const auto& e : map) {
      if (FindName(options->columns, e.source) < 0) options->columns.push_back(e.source);
    }
  }
  if (!args.accel_columns.empty() && !options->columns.empty()) {
    for (const auto& a : args.accel_columns) {
      if (FindName(options->columns, a) < 0) options->columns.push_back(a);
    }
  }
  return OkStatus();
}

StatusOr<PreparedRecord> PrepareRecord(GyroRecord rec, const RealRecordArgs& args, double rate_unit_factor,
                                       TimeColumn times) {
  PreparedRecord out;
  out.times = std::move(times);
  if (rec.kind != InputKind::kRate && (args.transforms() || !args.segments.empty())) {
    return InvalidArgumentError("--map, --scale, --full-scale, --accel-columns and --segments need rate input");
  }
  VGYRO_ASSIGN_OR_RETURN(const std::vector<MapEntry> map, ParseMap(args.map));
  const Eigen::Index N = rec.num_epochs();
  std::vector<bool> is_accel(rec.gyro_names.size(), false);
  for (const auto& a : args.accel_columns) {
    const int k = FindName(rec.gyro_names, a);
    if (k < 0) return NotFoundError("--accel-columns: no column '" + a + "' in the record");
    is_accel[static_cast<size_t>(k)] = true;
    out.accel_names.push_back(a);
  }
  out.accel.resize(static_cast<Eigen::Index>(out.accel_names.size()), N);
  for (size_t i = 0; i < out.accel_names.size(); ++i) {
    // Undo the rate-unit conversion: accelerometer channels keep their own unit.
    out.accel.row(static_cast<Eigen::Index>(i)) =
        rec.samples.row(FindName(rec.gyro_names, out.accel_names[i])) / rate_unit_factor;
  }
  GyroRecord& g = out.gyro;
  g.sample_period_s = rec.sample_period_s;
  g.kind = rec.kind;
  g.time_s = std::move(rec.time_s);
  // Output gyro i is sign[i] * input row source[i]: the --map entries, or the rows that are not accelerometer
  // channels.
  std::vector<Eigen::Index> source;
  std::vector<double> sign;
  if (!map.empty()) {
    for (const auto& e : map) {
      const int k = FindName(rec.gyro_names, e.source);
      if (k < 0) return NotFoundError("--map: no column '" + e.source + "' in the record");
      source.push_back(k);
      sign.push_back(e.sign);
      g.gyro_names.push_back(e.name);
    }
  } else {
    for (size_t k = 0; k < rec.gyro_names.size(); ++k) {
      if (!is_accel[k]) {
        source.push_back(static_cast<Eigen::Index>(k));
        sign.push_back(1.0);
        g.gyro_names.push_back(rec.gyro_names[k]);
      }
    }
    if (source.empty()) return InvalidArgumentError("no gyro columns left after --accel-columns");
  }
  const Eigen::Index m = static_cast<Eigen::Index>(source.size());
  const Eigen::Index rows = rec.samples.rows();
  bool identity = m == rows;
  for (Eigen::Index i = 0; identity && i < m; ++i) identity = source[i] == i && sign[i] == 1.0;
  if (identity) {
    g.samples = std::move(rec.samples);  // every column is a gyro, in order: the record itself, no copy
  } else if (m <= rows) {
    // In the record's own storage, epoch by epoch with an m-sized temporary: output epoch k goes to
    // [k m, (k + 1) m), which ends before input epoch k + 1 starts at (k + 1) rows (m <= rows), so no input
    // still to be read is overwritten (the accelerometer rows were copied out above). The column-major m x N
    // result is then the front of the buffer, whose tail is released in place (a realloc; no second array).
    double* data = rec.samples.data();
    Eigen::VectorXd col(m);
    for (Eigen::Index k = 0; k < N; ++k) {
      const double* in = data + k * rows;
      for (Eigen::Index i = 0; i < m; ++i) col(i) = sign[static_cast<size_t>(i)] * in[source[static_cast<size_t>(i)]];
      std::copy(col.data(), col.data() + m, data + k * m);
    }
    if (m < rows) {
      // resize() keeps the storage when the size does not change (Eigen's documented no-op); conservativeResize
      // of a one-row matrix's column count reallocates in place.
      rec.samples.resize(1, rows * N);
      rec.samples.conservativeResize(1, m * N);
      rec.samples.resize(m, N);
    }
    g.samples = std::move(rec.samples);
  } else {
    // More gyros than columns read (a column mapped twice): a new array.
    g.samples.resize(m, N);
    for (Eigen::Index i = 0; i < m; ++i) {
      g.samples.row(i) = sign[static_cast<size_t>(i)] * rec.samples.row(source[static_cast<size_t>(i)]);
    }
  }
  if (args.scale != 1.0) g.samples *= args.scale;
  const int ng = g.num_gyros();
  if (!args.full_scale.empty()) {
    if (args.full_scale.size() != 1 && static_cast<int>(args.full_scale.size()) != ng) {
      return InvalidArgumentError("--full-scale: give one value or one per gyro (" + std::to_string(ng) + "), got " +
                                  std::to_string(args.full_scale.size()));
    }
    for (Eigen::Index k = 0; k < N; ++k) {
      bool any = false;
      for (int i = 0; i < ng; ++i) {
        const double fs = args.full_scale.size() == 1 ? args.full_scale[0] : args.full_scale[static_cast<size_t>(i)];
        const double lim = fs * rate_unit_factor * (1.0 - 1e-9);
        if (std::abs(g.samples(i, k)) >= lim) {
          g.samples(i, k) = std::numeric_limits<double>::quiet_NaN();
          ++out.saturated_samples;
          any = true;
        }
      }
      if (any) ++out.saturated_epochs;
    }
  }
  return out;
}

EpochTimeAxis::EpochTimeAxis(const GyroRecord& rec, const TimeColumn* column)
    : n_(rec.num_epochs()),
      T_(rec.sample_period_s),
      times_(rec.time_s.size() == rec.num_epochs() ? rec.time_s.data() : nullptr),
      column_(times_ == nullptr && column != nullptr && column->size() == rec.num_epochs() ? column : nullptr),
      grid_(Eigen::VectorXd::LinSpaced(rec.num_epochs(), 0.0,
                                       rec.sample_period_s * static_cast<double>(rec.num_epochs() - 1))) {}

EpochTimeAxis::EpochTimeAxis(const Eigen::VectorXd& time_s, double sample_period_s)
    : n_(time_s.size()),
      T_(sample_period_s),
      times_(time_s.data()),
      grid_(Eigen::VectorXd::LinSpaced(0, 0.0, 0.0)) {}

Eigen::VectorXd EpochTimes(const GyroRecord& rec) {
  if (rec.time_s.size() == rec.num_epochs()) return rec.time_s;
  return Eigen::VectorXd::LinSpaced(rec.num_epochs(), 0.0, rec.sample_period_s * static_cast<double>(rec.num_epochs() - 1));
}

std::int64_t StaticDetectorBytes(std::int64_t epochs, std::int64_t channels, double sample_period_s,
                                 const RealRecordArgs& args) {
  const std::int64_t w =
      std::max<std::int64_t>(8, static_cast<std::int64_t>(std::llround(args.window_s / sample_period_s)));
  const std::int64_t windows = epochs / w + 1;
  // The windows' verdicts (a byte each), the floors' keys (2 bytes per window and channel), their counts, the
  // candidates for the quantiles (counted as one channel's variances: typically a few % of it per channel), the
  // epoch bits.
  return epochs / 4 + 1 + windows * (1 + 2 * channels + 8) + 65536 * 4;
}

StatusOr<SegmentFinding> FindSegments(const PreparedRecord& prep, const RealRecordArgs& args) {
  const GyroRecord& rec = prep.gyro;
  const RateSamples x(rec, &prep.times);   // angle input: its rates, difference by difference
  const std::int64_t N = x.epochs();
  const double T = rec.sample_period_s;
  const int g = rec.num_gyros();
  const EpochClock t(x);
  SegmentFinding f;
  const std::vector<TimeInterval> pieces = ValidPieces(x, t, T, &f.gaps, &f.missing_epochs);

  // Windows and their statistics.
  const std::int64_t w = std::max<std::int64_t>(8, static_cast<std::int64_t>(std::llround(args.window_s / T)));
  const WindowGrid win(pieces, w);
  const size_t W = win.size();
  std::vector<std::uint8_t> verdict(W, 0);
  const int na = static_cast<int>(prep.accel.rows());
  // Two passes over the windows, with the same Stats call (the same numbers) in both: the variances for the noise
  // floors (FloorSelector: 2 bytes per window and channel instead of a g x W array), then the verdicts and the
  // means (a ring of the windows within reach).
  const auto gyro_var = [&](size_t k) {
    Eigen::VectorXd mu, v;
    Stats(x.Columns(win.begin(k), win.length(k)), &mu, &v);
    return v;
  };
  const auto accel_var = [&](size_t k) {
    Eigen::VectorXd mu, v;
    Stats(prep.accel.middleCols(win.begin(k), win.length(k)), &mu, &v);
    return v;
  };
  FloorSelector gsel(g, W), asel(na, W);
  for (size_t k = 0; k < W; ++k) {
    gsel.Add(k, gyro_var(k));
    if (na > 0) asel.Add(k, accel_var(k));
  }
  // The quantile over the whole array (QuantileInPlace on a copy of a row): only where the selector cannot be
  // exact (a NaN or a negative variance).
  const auto floors_of_array = [&](int channels, const auto& var_of) {
    Eigen::MatrixXd var(channels, static_cast<Eigen::Index>(W));
    for (size_t k = 0; k < W; ++k) var.col(static_cast<Eigen::Index>(k)) = var_of(k);
    Eigen::VectorXd fl(channels);
    for (int i = 0; i < channels; ++i) {
      std::vector<double> v(var.cols());
      for (Eigen::Index k = 0; k < var.cols(); ++k) v[static_cast<size_t>(k)] = var(i, k);
      double q = QuantileInPlace(&v, 0.25);
      if (!(q > 0.0)) {  // quantized, mostly constant output: the smallest positive variance (of any order of v)
        q = std::numeric_limits<double>::infinity();
        for (double x : v) {
          if (x > 0.0) q = std::min(q, x);
        }
        if (!std::isfinite(q)) q = 1e-300;
      }
      fl(i) = W > 0 ? q : 0.0;
    }
    return fl;
  };
  const Eigen::VectorXd floor = gsel.exact() ? gsel.Floors(gyro_var) : floors_of_array(g, gyro_var);
  const Eigen::VectorXd afloor = asel.exact() ? asel.Floors(accel_var) : floors_of_array(na, accel_var);
  f.noise_floor_rad_s = floor.cwiseSqrt();
  // Window k's verdicts by variance, from its variances v (and accelerometer variances av).
  const auto judge = [&](size_t k, const Eigen::VectorXd& v) {
    const double r = (v.array() / floor.array()).mean();
    std::uint8_t b = 0;
    if (r <= args.variance_factor) b |= kVarStatic;
    if (r > args.variance_factor) b |= kVarMoving;
    if (r > 100.0) b |= kRotation;  // rms 10 sigma: not noise
    if (na > 0) {
      const Eigen::VectorXd av = accel_var(k);
      double accel_v = 0.0;
      for (int i = 0; i < na; ++i) accel_v = std::max(accel_v, av(i) / afloor(i));
      if (accel_v > args.variance_factor) b |= kAccelMoving;
    }
    verdict[k] = b;
  };
  // Local static level: median of the window means of the variance-static windows within +-min_segment. The
  // means of the windows within reach of the current one only, in a ring of 2 reach + 1 columns (each window's
  // mean computed once, by the same Stats call as the variances, which give its verdicts by variance there).
  const std::int64_t reach = std::max<std::int64_t>(1, static_cast<std::int64_t>(args.min_segment_s / (w * T)));
  const size_t ring = static_cast<size_t>(std::min<std::int64_t>(2 * reach + 1, std::max<std::int64_t>(
                                                                                    static_cast<std::int64_t>(W), 1)));
  Eigen::MatrixXd mean(g, static_cast<Eigen::Index>(ring));
  size_t computed = 0;  // windows [0, computed) have had their means and verdicts computed
  auto mean_of = [&](int i, size_t q) { return mean(i, static_cast<Eigen::Index>(q % ring)); };
  std::vector<double> nb;  // the static neighbours' means of one gyro
  nb.reserve(ring);
  for (size_t k = 0; k < W; ++k) {
    const size_t lo = k >= static_cast<size_t>(reach) ? k - static_cast<size_t>(reach) : 0;
    const size_t hi = std::min(W, k + static_cast<size_t>(reach) + 1);
    for (; computed < hi; ++computed) {  // overwrites window computed - ring < lo: no longer needed
      Eigen::VectorXd mu, v;
      Stats(x.Columns(win.begin(computed), win.length(computed)), &mu, &v);
      mean.col(static_cast<Eigen::Index>(computed % ring)) = mu;
      judge(computed, v);
    }
    double s2 = 0.0;
    for (int i = 0; i < g; ++i) {
      nb.clear();  // one buffer for every window and gyro (at T = 1 s there are N / 8 windows)
      for (size_t q = lo; q < hi; ++q) {
        if (verdict[q] & kVarStatic) nb.push_back(mean_of(i, q));
      }
      const double level = nb.empty() ? mean_of(i, k) : QuantileInPlace(&nb, 0.5);
      const double d = mean_of(i, k) - level;
      s2 += d * d / floor(i);
    }
    const double level = std::sqrt(s2 / g);
    if ((verdict[k] & kVarMoving) || level > args.level_sigma || (verdict[k] & kAccelMoving)) verdict[k] |= kMoving;
  }
  for (size_t k = 0; k < W; ++k) {
    if (verdict[k] & kMoving) MergeInto(&f.motion, win.begin(k), win.end(k));
    if (verdict[k] & kRotation) MergeInto(&f.rotation, win.begin(k), win.end(k));
  }

  // Epochs usable: inside a valid piece; for auto, in a static window away from motion.
  std::vector<bool> keep(static_cast<size_t>(N), false), start(static_cast<size_t>(N), false);  // bits
  for (const auto& p : pieces) std::fill(keep.begin() + p.begin, keep.begin() + p.end, true);
  const std::int64_t min_len = std::max<std::int64_t>(2, static_cast<std::int64_t>(std::ceil(args.min_segment_s / T - 1e-9)));
  if (args.segments == "auto") {
    const std::int64_t guard = static_cast<std::int64_t>(std::llround(args.guard_s / T));
    for (const auto& m : f.motion) {
      const std::int64_t b = std::max<std::int64_t>(0, m.begin - guard), e = std::min<std::int64_t>(N, m.end + guard);
      std::fill(keep.begin() + b, keep.begin() + e, false);
    }
  } else if (!args.segments.empty()) {
    VGYRO_ASSIGN_OR_RETURN(const auto given, ReadSegmentFile(args.segments));
    // The epoch times are searched through the clock (no record-length array of times).
    const auto lower_bound = [&](double v) { return LowerBound(t, N, v); };
    std::vector<bool> in(static_cast<size_t>(N), false);
    for (const auto& [b, e] : given) {
      const std::int64_t kb = lower_bound(b);
      const std::int64_t ke = lower_bound(e);
      std::fill(in.begin() + kb, in.begin() + ke, true);
      if (kb == ke) {
        return OutOfRangeError(args.segments + ": the interval [" + Fixed(b, 3) + ", " + Fixed(e, 3) +
                               ") s holds no epoch of the record (" + Fixed(t(0), 3) + " .. " +
                               Fixed(t(N - 1), 3) + " s)");
      }
    }
    for (size_t k = 0; k < static_cast<size_t>(N); ++k) keep[k] = keep[k] && in[k];
    // Intervals that touch stay separate segments.
    for (const auto& iv : given) {
      const std::int64_t kb = lower_bound(iv.first);
      if (kb < N) start[static_cast<size_t>(kb)] = true;
    }
  }
  std::int64_t k = 0;
  while (k < N) {
    if (!keep[static_cast<size_t>(k)]) {
      ++k;
      continue;
    }
    std::int64_t e = k;
    while (e < N && keep[static_cast<size_t>(e)] &&
           (e == k || (t(e) - t(e - 1) <= 1.5 * T && !start[static_cast<size_t>(e)]))) {
      ++e;
    }
    const bool use = args.segments == "auto" ? e - k >= min_len : e - k >= 2;
    if (use) f.segments.push_back({k, e});
    k = e;
  }
  return f;
}

Status WriteSegmentFile(const std::string& path, const std::vector<SampleSegment>& segments, const EpochTimeAxis& t,
                        double T) {
  std::ostringstream f;
  f << "# segments: epochs t with begin_s <= t < end_s (vgyro --segments FILE)\nbegin_s,end_s\n";
  f << std::setprecision(12);
  for (const auto& s : segments) {
    f << EpochTime(t, T, s.begin) << "," << EpochTime(t, T, s.end - 1) + 0.5 * T << "\n";
  }
  // Temporary file in the folder of `path`, every write checked, renamed into place; "-" is stdout.
  return WriteTextFile(path, f.str());
}

std::string FormatIntervals(const std::vector<TimeInterval>& v, const EpochTimeAxis& t, double T, size_t max) {
  std::ostringstream os;
  for (size_t i = 0; i < v.size() && i < max; ++i) {
    os << (i ? ", " : "") << Fixed(EpochTime(t, T, v[i].begin), 2) << "-" << Fixed(EpochTime(t, T, v[i].end), 2)
       << " s";
  }
  if (v.size() > max) os << ", ... (" << v.size() << " in all)";
  return os.str();
}

std::string SegmentFinding::Summary(const EpochTimeAxis& t, double T) const {
  std::ostringstream os;
  std::int64_t n = 0;
  for (const auto& s : segments) n += s.length();
  os << segments.size() << " segments, " << n << " epochs (" << Fixed(static_cast<double>(n) * T, 1) << " s)";
  if (gaps > 0) os << "; " << gaps << " timestamp gaps split the record";
  if (missing_epochs > 0) os << "; " << missing_epochs << " epochs with missing (saturated) samples excluded";
  os << "\n";
  for (size_t i = 0; i < segments.size(); ++i) {
    os << "  segment " << i + 1 << ": " << Fixed(EpochTime(t, T, segments[i].begin), 2) << "-"
       << Fixed(EpochTime(t, T, segments[i].end), 2) << " s (" << segments[i].length() << " epochs)\n";
  }
  if (!motion.empty()) os << "  motion: " << FormatIntervals(motion, t, T) << "\n";
  return os.str();
}

Status CheckStatic(const SegmentFinding& f, const PreparedRecord& rec, const RealRecordArgs& args) {
  const double T = rec.gyro.sample_period_s;
  std::vector<TimeInterval> hit;
  for (const auto& r : f.rotation) {
    for (const auto& s : f.segments) {
      if (r.begin < s.end && s.begin < r.end) {
        MergeInto(&hit, std::max(r.begin, s.begin), std::min(r.end, s.end));
      }
    }
  }
  if (!hit.empty()) {
    const Eigen::VectorXd times = RateEpochTimes(rec.gyro, &rec.times);  // for the message only
    const EpochTimeAxis t(times, T);
    std::ostringstream os;
    os << "not static: the rates exceed the noise floor by far (window rms > 10 noise sd: rotation, not noise) in "
       << hit.size() << " interval" << (hit.size() > 1 ? "s" : "") << ": " << FormatIntervals(hit, t, T)
       << "; a calibration needs static data: "
       << (args.segments.empty() ? "use --segments auto (static segments detected from the rates) or --segments FILE"
                                 : "remove these intervals from the segment file, or use --segments auto");
    return OutOfRangeError(os.str());
  }
  if (f.segments.empty()) {
    const Eigen::VectorXd times = RateEpochTimes(rec.gyro, &rec.times);  // for the message only
    const EpochTimeAxis t(times, T);
    std::ostringstream os;
    os << "not static: no static segment of at least " << args.min_segment_s << " s";
    if (!f.motion.empty()) os << " (motion in " << FormatIntervals(f.motion, t, T) << ")";
    return OutOfRangeError(os.str());
  }
  return OkStatus();
}

StatusOr<CalibrationResult> CalibrateRealRecord(GyroRecord rec, const RealRecordArgs& args, double rate_unit_factor,
                                                const CalibrationOptions& options, std::ostream* log,
                                                TimeColumn times) {
  if (rec.kind == InputKind::kAngle && !args.transforms() && args.segments.empty()) {
    // Angle input: the static check on the rates (read from the angles difference by difference, without a
    // second record-sized array), then the unchanged path.
    PreparedRecord p;
    p.gyro = std::move(rec);
    p.times = std::move(times);
    VGYRO_ASSIGN_OR_RETURN(const SegmentFinding f, FindSegments(p, args));
    if (f.gaps == 0) VGYRO_RETURN_IF_ERROR(CheckStatic(f, p, args));
    p.times = TimeColumn();
    return CalibrateRecordConsuming(&p.gyro, options);
  }
  VGYRO_ASSIGN_OR_RETURN(PreparedRecord prep, PrepareRecord(std::move(rec), args, rate_unit_factor, std::move(times)));
  VGYRO_ASSIGN_OR_RETURN(const SegmentFinding f, FindSegments(prep, args));
  VGYRO_RETURN_IF_ERROR(CheckStatic(f, prep, args));
  const double T = prep.gyro.sample_period_s;
  if (prep.saturated_samples > 0 && log != nullptr) {
    *log << "vgyro: " << prep.saturated_samples << " samples in " << prep.saturated_epochs
         << " epochs at full scale (saturated): treated as missing, they end a segment\n";
  }
  const bool whole = args.segments.empty() && f.segments.size() == 1 && f.segments[0].begin == 0 &&
                     f.segments[0].end == prep.gyro.num_epochs();
  if (whole) {
    // The times have served (gaps, segments): released before the calibration's own workspace.
    prep.gyro.time_s = Eigen::VectorXd();
    prep.times = TimeColumn();
    prep.accel = Eigen::MatrixXd();
    // The record is not needed afterwards: the Allan statistics reuse its storage (peak ~1x the record).
    return CalibrateRecordConsuming(&prep.gyro, options);
  }
  {
    const EpochTimeAxis t(prep.gyro, &prep.times);  // the time column or k T, epoch by epoch (no record-length copy)
    if (log != nullptr) *log << "vgyro: segments: " << f.Summary(t, T);
    if (!args.segments_out.empty()) VGYRO_RETURN_IF_ERROR(WriteSegmentFile(args.segments_out, f.segments, t, T));
  }
  prep.gyro.time_s = Eigen::VectorXd();
  prep.times = TimeColumn();
  prep.accel = Eigen::MatrixXd();
  GyroRecord clean = std::move(prep.gyro);
  for (Eigen::Index k = 0; k < clean.num_epochs(); ++k) {
    if (!clean.samples.col(k).allFinite()) clean.samples.col(k).setZero();  // excluded from every segment
  }
  // The record is not needed afterwards: the pooled Allan statistics reuse its storage (peak ~1x the record).
  VGYRO_ASSIGN_OR_RETURN(CalibrationResult cal, CalibrateSegmentedRecordConsuming(&clean, f.segments, options));
  std::int64_t n = 0;
  for (const auto& s : f.segments) n += s.length();
  std::ostringstream os;
  os << "Allan statistics pooled over " << f.segments.size() << " segments ("
     << (args.segments == "auto" ? "static, detected" : args.segments.empty() ? "split at gaps/saturation" : "given")
     << "; " << n << " epochs, " << Fixed(static_cast<double>(n) * T, 1) << " s): no cluster straddles a boundary";
  cal.notes.push_back(os.str());
  ModelFitInfo fi = cal.model.fit_info();  // the model file says so too
  fi.notes.push_back(os.str());
  cal.model.set_fit_info(std::move(fi));
  return cal;
}

}  // namespace vgyro::tools
