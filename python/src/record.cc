// python/src/record.cc: vgyro.read_record / vgyro.write_record (lib/include/vgyro/core/record_io.h).
#include <optional>

#include "common.h"
#include "vgyro/core/gyro_names.h"
#include "vgyro/core/gyro_record.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"

namespace vgyro::python {
namespace {

py::dict TimingDict(const TimingReport& t) {
  py::dict d;
  d["epochs"] = t.epochs;
  d["comment_lines"] = t.comment_lines;
  d["gaps"] = t.gaps;
  d["first_gap_line"] = t.first_gap_line;
  d["largest_gap_s"] = t.largest_gap_s;
  d["min_dt_s"] = t.min_dt_s;
  d["max_dt_s"] = t.max_dt_s;
  d["jitter_rms_s"] = t.jitter_rms_s;
  d["has_time_column"] = t.has_time_column;
  d["median_dt_s"] = t.median_dt_s;
  d["rate_mismatch_rel"] = t.rate_mismatch_rel;
  d["compressed"] = t.compressed;
  d["missing_samples"] = t.missing_samples;
  d["rate_changes"] = t.rate_changes;
  d["first_rate_change_line"] = t.first_rate_change_line;
  d["rate_change_mean_dt_s"] = t.rate_change_mean_dt_s;
  d["summary"] = t.Summary();
  return d;
}

// The record's g x N samples as a new N x g array (one copy: the reader owns its matrix).
py::array_t<double> SamplesArray(const Eigen::MatrixXd& samples) {
  py::array_t<double> a = NewRecordArray(samples.cols(), samples.rows());
  std::copy(samples.data(), samples.data() + samples.size(), a.mutable_data());
  return a;
}

py::dict ReadRecordPy(const std::string& path, double sample_rate_hz, const std::string& rate_unit,
                      const std::string& input, std::vector<std::string> columns, bool allow_missing) {
  ReadOptions opt;
  opt.sample_rate_hz = sample_rate_hz;
  opt.rate_unit = ValueOrThrow(ParseRateUnit(rate_unit));
  opt.input = ValueOrThrow(ParseInputKind(input));
  opt.columns = std::move(columns);
  opt.allow_missing = allow_missing;
  TimingReport timing;
  StatusOr<GyroRecord> rec = Status(StatusCode::kInternal, "not read");
  {
    py::gil_scoped_release release;
    rec = ReadRecord(path, opt, &timing);
  }
  GyroRecord r = ValueOrThrow(std::move(rec));
  py::dict d;
  const bool angle = r.kind == InputKind::kAngle;
  d[angle ? "angles_rad" : "rates_rad_s"] = SamplesArray(r.samples);
  d["t_s"] = r.time_s.size() ? py::object(ToArray(r.time_s)) : py::object(py::none());
  d["names"] = r.gyro_names;
  d["sample_period_s"] = r.sample_period_s;
  d["input"] = InputKindName(r.kind);
  d["timing"] = TimingDict(timing);
  return d;
}

void WriteRecordPy(const std::string& path, const py::object& rates, double sample_period_s,
                   std::vector<std::string> names, const py::object& t_s, int precision) {
  RecordView v = ViewRecord(rates, "rates_rad_s");
  GyroRecord r;
  r.samples = v.Matrix();
  r.sample_period_s = sample_period_s;
  if (names.empty()) {
    names = DefaultGyroNames(v.num_gyros);
  }
  r.gyro_names = std::move(names);
  if (!t_s.is_none()) {
    CArray t = ViewVector(t_s, "t_s", v.num_epochs);
    r.time_s = Eigen::Map<const Eigen::VectorXd>(t.data(), t.shape(0));
  }
  ThrowIfError(r.Validate());
  WriteOptions wo;
  wo.precision = precision;
  Status st;
  {
    py::gil_scoped_release release;
    st = WriteRecord(r, path, wo);
  }
  ThrowIfError(st);
}

}  // namespace

void BindRecord(py::module_& m) {
  m.def("_read_record", &ReadRecordPy, py::arg("path"), py::arg("sample_rate_hz") = 0.0,
        py::arg("rate_unit") = "rad/s", py::arg("input") = "rate", py::arg("columns") = std::vector<std::string>{},
        py::arg("allow_missing") = false);
  m.def("_write_record", &WriteRecordPy, py::arg("path"), py::arg("rates_rad_s"), py::arg("sample_period_s"),
        py::arg("names") = std::vector<std::string>{}, py::arg("t_s") = py::none(), py::arg("precision") = 17);
}

}  // namespace vgyro::python
