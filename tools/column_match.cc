#include "column_match.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <sstream>
#include <vector>

namespace vgyro::tools {
namespace {

std::string Join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

bool Contains(const std::vector<std::string>& v, const std::string& x) {
  return std::find(v.begin(), v.end(), x) != v.end();
}

}  // namespace

Status MatchColumnsToModel(const std::string& path, const ArrayNoiseModel& model, const std::string& match,
                           ReadOptions* options) {
  if (match == "position") return OkStatus();
  if (match != "name") return InvalidArgumentError("--match: expected name or position, got '" + match + "'");
  const std::vector<std::string>& want = model.gyro_names();
  std::vector<std::string> have;
  if (!options->columns.empty()) {
    have = options->columns;
  } else if (path != "-") {
    ReadOptions probe = *options;
    probe.columns.clear();
    VGYRO_ASSIGN_OR_RETURN(auto reader, RecordReader::Open(path, probe));
    have = reader->gyro_names();
  } else {
    options->columns = want;  // stdin: the reader names a missing column
    return OkStatus();
  }
  std::vector<std::string> missing;
  for (const auto& n : want) {
    if (!Contains(have, n)) missing.push_back(n);
  }
  if (!missing.empty()) {
    std::ostringstream os;
    os << path << ": the record " << (options->columns.empty() ? "has" : "selection (--columns) has") << " no column"
       << (missing.size() > 1 ? "s " : " ") << Join(missing) << " of the model's gyros (" << Join(want)
       << "); its columns: " << Join(have)
       << ". Columns are matched to the model's gyros by name: rename them, or give --match position to use "
       << (options->columns.empty() ? "the record's columns" : "the --columns list") << " in the model's order";
    return InvalidArgumentError(os.str());
  }
  if (!options->columns.empty() && options->columns.size() != want.size()) {
    return InvalidArgumentError("--columns names " + std::to_string(options->columns.size()) + " columns, the model has " +
                                std::to_string(want.size()) + " gyros (" + Join(want) + ")");
  }
  options->columns = want;
  return OkStatus();
}

namespace {

// For each neighbour pair (i, i + 1): the sum of the squared epoch-to-epoch changes of y_i - y_{i+1} and their
// count, the non-finite ones skipped. Fed block by block (the last epoch carried over), in epoch order, so that
// the sums are the same as over the whole record at once.
class PairDifferenceSums {
 public:
  explicit PairDifferenceSums(int g)
      : g_(g), s_(static_cast<size_t>(std::max(g - 1, 0)), 0.0), n_(s_.size(), 0), last_(g) {}

  void Add(const Eigen::Ref<const Eigen::MatrixXd>& y) {
    if (y.cols() == 0) return;
    for (int i = 0; i + 1 < g_; ++i) {
      const int j = i + 1;
      double s = s_[static_cast<size_t>(i)];
      std::int64_t n = n_[static_cast<size_t>(i)];
      for (Eigen::Index k = epochs_ > 0 ? 0 : 1; k < y.cols(); ++k) {
        const double d = (y(i, k) - y(j, k)) - (k > 0 ? y(i, k - 1) - y(j, k - 1) : last_(i) - last_(j));
        if (!std::isfinite(d)) continue;
        s += d * d;
        ++n;
      }
      s_[static_cast<size_t>(i)] = s;
      n_[static_cast<size_t>(i)] = n;
    }
    last_ = y.col(y.cols() - 1);
    epochs_ += y.cols();
  }

  std::int64_t epochs() const { return epochs_; }
  double sum(int i) const { return s_[static_cast<size_t>(i)]; }
  std::int64_t count(int i) const { return n_[static_cast<size_t>(i)]; }

 private:
  int g_;
  std::vector<double> s_;
  std::vector<std::int64_t> n_;
  Eigen::VectorXd last_;
  std::int64_t epochs_ = 0;
};

// The verdict of CheckNoiseLevel from the pair sums of the record's (first) epochs.
Status NoiseLevelVerdict(const PairDifferenceSums& sums, int g, const ArrayNoiseModel& model, const std::string& what) {
  const Eigen::MatrixXd R = model.R_per_sample();
  std::vector<double> ratio;
  for (int i = 0; i + 1 < g; ++i) {
    const int j = i + 1;
    const double s = sums.sum(i);
    const std::int64_t n = sums.count(i);
    const double pred = R(i, i) + R(j, j) - 2.0 * R(i, j);
    if (n < 50 || !(pred > 0.0)) continue;
    ratio.push_back(std::sqrt(s / (2.0 * static_cast<double>(n)) / pred));
  }
  if (ratio.empty()) return OkStatus();
  std::nth_element(ratio.begin(), ratio.begin() + static_cast<std::ptrdiff_t>(ratio.size() / 2), ratio.end());
  const double r = ratio[ratio.size() / 2];
  if (r <= 10.0 && r >= 0.1) return OkStatus();
  struct Factor {
    double f;
    const char* hint;
  };
  const Factor factors[] = {
      {180.0 / M_PI, "the record looks like deg/s read as rad/s: add --rate-unit deg/s"},
      {M_PI / 180.0, "the record looks like rad/s read as deg/s: drop --rate-unit deg/s (or the model is in the wrong unit)"},
      {180.0 / M_PI * 3600.0, "the record looks like deg/h read as rad/s: add --rate-unit deg/h"},
      {M_PI / 180.0 / 3600.0, "the record looks like rad/s read as deg/h: use --rate-unit rad/s"},
      {3600.0, "the record looks like deg/h read as deg/s: use --rate-unit deg/h"},
      {1.0 / 3600.0, "the record looks like deg/s read as deg/h: use --rate-unit deg/s"},
  };
  std::string hint = "check --rate-unit, --scale, the mounting signs (--map) and that the model belongs to this array";
  double best = 0.5;  // within a factor sqrt(e) in log terms
  for (const auto& f : factors) {
    const double d = std::abs(std::log(r / f.f));
    if (d < best) {
      best = d;
      hint = f.hint;
    }
  }
  std::ostringstream os;
  os.precision(3);
  os << what << ": the record's white-noise level is " << r << "x the model's (pairwise differences of the gyros, "
     << "median over " << ratio.size() << " pairs; more than 10x off): " << hint
     << " (or give --skip-noise-check to fuse anyway)";
  return InvalidArgumentError(os.str());
}

}  // namespace

Status CheckNoiseLevel(const Eigen::Ref<const Eigen::MatrixXd>& y, const ArrayNoiseModel& model,
                       const std::string& what) {
  const int g = static_cast<int>(y.rows());
  if (g < 2 || g != model.num_gyros() || y.cols() < 100) return OkStatus();
  PairDifferenceSums sums(g);
  sums.Add(y);
  return NoiseLevelVerdict(sums, g, model, what);
}

Status CheckRecordNoiseLevel(const std::string& path, const ReadOptions& options, const ArrayNoiseModel& model) {
  if (path == "-") return OkStatus();
  VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<RecordReader> probe, RecordReader::Open(path, options));
  // The first 65536 epochs, read in blocks that stay in cache (no 65536-epoch buffer to fault in).
  constexpr Eigen::Index kHeadEpochs = 65536, kBlockEpochs = 4096;
  const int g = probe->num_gyros();
  PairDifferenceSums sums(g);
  Eigen::MatrixXd block;
  while (sums.epochs() < kHeadEpochs) {
    const Eigen::Index want = std::min(kBlockEpochs, kHeadEpochs - sums.epochs());
    VGYRO_ASSIGN_OR_RETURN(const Eigen::Index n, probe->Next(&block, want));
    sums.Add(block.leftCols(n));
    if (n < want) break;  // the end of the record
  }
  if (g < 2 || g != model.num_gyros() || sums.epochs() < 100) return OkStatus();
  return NoiseLevelVerdict(sums, g, model, path);
}

}  // namespace vgyro::tools
