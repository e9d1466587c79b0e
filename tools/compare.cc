#include "compare.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "progress.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/fit.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr Eigen::Index kChunk = 1 << 16;

std::string Fmt(const char* fmt, double v) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof(buf), fmt, v);
  return buf;
}

double ArwStderr(double r, double r_se) { return r > 0 ? PsdToArwDegPerSqrtH(r) * r_se / (2.0 * r) : kNaN; }
double RrwStderr(double q, double q_se) { return q > 0 ? PsdToRrwDegPerHPerSqrtH(q) * q_se / (2.0 * q) : kNaN; }
double Arw(double r) { return r >= 0 ? PsdToArwDegPerSqrtH(r) : kNaN; }
double Rrw(double q) { return q >= 0 ? PsdToRrwDegPerHPerSqrtH(q) : kNaN; }

// Runs one fuser over the record in chunks (progress), returns the fused rate.
Status RunFuser(Fuser& fuser, const GyroRecord& rate, Eigen::VectorXd* fused, bool progress) {
  const Eigen::Index n = rate.num_epochs();
  fused->resize(n);
  FuseBatch batch;
  Progress p("fusing with " + fuser.name(), n, progress);
  for (Eigen::Index start = 0; start < n; start += kChunk) {
    const Eigen::Index len = std::min(kChunk, n - start);
    VGYRO_RETURN_IF_ERROR(fuser.UpdateBatch(static_cast<double>(start) * rate.sample_period_s,
                                            rate.samples.middleCols(start, len), &batch));
    fused->segment(start, len) = batch.rate_rad_s;
    p.Update(start + len);
  }
  p.Done();
  return OkStatus();
}

nlohmann::json Psd(const NoisePsd& p) {
  return {{"R_rad2_per_s", p.r_rad2_per_s},
          {"Q_rad2_per_s3", p.q_rad2_per_s3},
          {"arw_deg_per_sqrt_h", Arw(p.r_rad2_per_s)},
          {"rrw_deg_per_h_per_sqrt_h", Rrw(p.q_rad2_per_s3)}};
}

}  // namespace

int ComparisonReport::Find(const std::string& name) const {
  for (size_t i = 0; i < fusers.size(); ++i) {
    if (fusers[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

StatusOr<MeasuredNoise> MeasureNoise(const Eigen::Ref<const Eigen::VectorXd>& rate_rad_s, double sample_period_s,
                                     const std::string& taus, AdevSeries* adev) {
  const std::int64_t n = rate_rad_s.size();
  VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> m, MakeScales(taus, n, AllanEstimator::kOverlapping));
  const Eigen::MatrixXd row = rate_rad_s.transpose();
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, ComputeAllanCovariance(row, sample_period_s, InputKind::kRate,
                                                                        AllanEstimator::kOverlapping, m, false));
  set.gyro_names = {"fused"};
  MeasuredNoise out;
  Eigen::MatrixXd r_d(1, 1), q_d(1, 1);
  JointFitOptions fit_options;
  auto fit = FitJoint(set, fit_options);
  if (fit.ok()) {
    r_d = fit->r_d;
    q_d = fit->q_d;
    out.r_stderr = fit->r_d_stderr(0, 0) * sample_period_s;
    out.q_stderr = fit->q_d_stderr(0, 0) / sample_period_s;
    out.q_identified = fit->q_identified.empty() ? true : static_cast<bool>(fit->q_identified[0]);
    out.q_upper_bound = fit->q_d_upper_bound.empty() ? 0.0 : fit->q_d_upper_bound[0] / sample_period_s;
  } else {
    // Algorithm 1 of the paper as the fallback (it always gives a GLS estimate with standard errors).
    Eigen::VectorXd av(static_cast<Eigen::Index>(set.num_scales()));
    for (size_t k = 0; k < set.num_scales(); ++k) av[static_cast<Eigen::Index>(k)] = set.ac[k](0, 0);
    VGYRO_ASSIGN_OR_RETURN(Algorithm1Result a1, PaperAlgorithm1(set.m, av, set.estimator, set.num_samples));
    r_d(0, 0) = a1.r_d;
    q_d(0, 0) = std::max(a1.q_d, 0.0);
    out.r_stderr = a1.r_d_stderr * sample_period_s;
    out.q_stderr = a1.q_d_stderr / sample_period_s;
    out.q_identified = a1.q_identified;
    out.q_upper_bound = a1.q_d_upper_bound / sample_period_s;
  }
  out.r_rad2_per_s = r_d(0, 0) * sample_period_s;
  out.q_rad2_per_s3 = q_d(0, 0) / sample_period_s;
  if (adev != nullptr) {
    adev->tau_s.clear();
    adev->adev_rad_s.clear();
    adev->lo_rad_s.clear();
    adev->hi_rad_s.clear();
    auto bounds = AllanConfidenceBounds(set, r_d, q_d);
    for (size_t k = 0; k < set.num_scales(); ++k) {
      adev->tau_s.push_back(set.tau_s(k));
      adev->adev_rad_s.push_back(std::sqrt(std::max(set.ac[k](0, 0), 0.0)));
      if (bounds.ok()) {
        adev->lo_rad_s.push_back(bounds->adev_lo(static_cast<Eigen::Index>(k), 0));
        adev->hi_rad_s.push_back(bounds->adev_hi(static_cast<Eigen::Index>(k), 0));
      }
    }
  }
  return out;
}

StatusOr<ComparisonReport> CompareFusers(const GyroRecord& record, const ArrayNoiseModel& model,
                                         const ArrayNoiseModel* truth, const CompareOptions& options) {
  VGYRO_RETURN_IF_ERROR(record.Validate());
  const GyroRecord rate = record.kind == InputKind::kRate ? record : record.AsRate();
  const int g = rate.num_gyros();
  if (g != model.num_gyros()) {
    return InvalidArgumentError("the record has " + std::to_string(g) + " gyros but the model has " +
                                std::to_string(model.num_gyros()));
  }
  if (std::abs(rate.sample_period_s - model.sample_period_s()) > 1e-6 * model.sample_period_s()) {
    return InvalidArgumentError("the record's sample period (" + std::to_string(rate.sample_period_s) +
                                " s) differs from the model's (" + std::to_string(model.sample_period_s()) + " s)");
  }
  if (truth != nullptr && truth->num_gyros() != g) {
    return InvalidArgumentError("the true model has " + std::to_string(truth->num_gyros()) + " gyros, the record " +
                                std::to_string(g));
  }
  ComparisonReport rep;
  rep.gyro_names = rate.gyro_names;
  rep.sample_period_s = rate.sample_period_s;
  rep.num_samples = rate.num_epochs();
  auto rb = model.ArwBound();
  auto qb = model.DriftBound();
  rep.bounds = {rb.ok() ? *rb : kNaN, qb.ok() ? *qb : kNaN};
  if (!rb.ok()) rep.notes.push_back("no ARW bound from the model: " + rb.status().message());
  if (!qb.ok()) rep.notes.push_back("no drift bound from the model: " + qb.status().message());
  if (truth != nullptr) {
    auto trb = truth->ArwBound();
    auto tqb = truth->DriftBound();
    rep.true_bounds = NoisePsd{trb.ok() ? *trb : kNaN, tqb.ok() ? *tqb : kNaN};
  }

  {
    // The gyros themselves, for the plot: overlapping Allan variances with bounds under the model.
    Progress::Stage("Allan variance of the " + std::to_string(g) + " gyros", options.progress);
    VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> m,
                           MakeScales(options.taus, rate.num_epochs(), AllanEstimator::kOverlapping));
    VGYRO_ASSIGN_OR_RETURN(const AllanCovarianceSet set,
                           ComputeAllanCovariance(rate, AllanEstimator::kOverlapping, m, false));
    auto bounds = AllanConfidenceBounds(set, model.R_per_sample(), model.Q_per_sample());
    for (int i = 0; i < g; ++i) {
      AdevSeries s;
      s.label = rate.gyro_names[static_cast<size_t>(i)];
      for (size_t k = 0; k < set.num_scales(); ++k) {
        s.tau_s.push_back(set.tau_s(k));
        s.adev_rad_s.push_back(std::sqrt(std::max(set.ac[k](i, i), 0.0)));
        if (bounds.ok()) {
          s.lo_rad_s.push_back(bounds->adev_lo(static_cast<Eigen::Index>(k), i));
          s.hi_rad_s.push_back(bounds->adev_hi(static_cast<Eigen::Index>(k), i));
        }
      }
      rep.gyro_adev.push_back(std::move(s));
    }
  }

  Eigen::VectorXd fused;
  for (FuserKind kind : options.kinds) {
    FuserOptions fo = options.fuser;
    fo.kind = kind;
    auto fuser = MakeFuser(fo, model);
    if (!fuser.ok()) {
      rep.notes.push_back(std::string(FuserKindName(kind)) + " skipped: " + fuser.status().message());
      continue;
    }
    Fuser& f = **fuser;
    FuserComparison c;
    c.name = f.name();
    c.description = f.Describe();
    c.weights = f.weights();
    c.predicted = {f.Predicted().arw_psd_rad2_per_s, f.Predicted().rrw_psd_rad2_per_s3};
    VGYRO_RETURN_IF_ERROR(RunFuser(f, rate, &fused, options.progress));
    c.adev.label = c.name;
    VGYRO_ASSIGN_OR_RETURN(c.measured, MeasureNoise(fused, rate.sample_period_s, options.taus, &c.adev));
    if (!c.measured.q_identified) {
      rep.notes.push_back(c.name + ": the record is too short to identify its rate random walk (Q < " +
                          Fmt("%.3g", c.measured.q_upper_bound) + " rad^2/s^3)");
    }
    if (truth != nullptr) {
      if (c.weights.size() == g) {
        c.truth = NoisePsd{c.weights.dot(truth->R_rad2_per_s() * c.weights),
                           c.weights.dot(truth->Q_rad2_per_s3() * c.weights)};
      } else {
        rep.notes.push_back(c.name + ": no static weights, so its true noise is not evaluated (see its measured noise)");
      }
    }
    rep.fusers.push_back(std::move(c));
  }
  if (rep.fusers.empty()) return FailedPreconditionError("no fuser could be built from the model");
  return rep;
}

AllanPlotData ComparisonPlot(const ComparisonReport& rep, const ArrayNoiseModel& model, const std::string& title) {
  AllanPlotData d;
  d.title = title;
  d.gyros = rep.gyro_adev;
  for (int i = 0; i < model.num_gyros(); ++i) {
    d.gyro_models.push_back({model.gyro_names()[static_cast<size_t>(i)], model.R_rad2_per_s()(i, i),
                             model.Q_rad2_per_s3()(i, i)});
  }
  for (const auto& c : rep.fusers) {
    d.virtual_measured.push_back(c.adev);
    d.virtual_models.push_back({c.name, c.predicted.r_rad2_per_s, c.predicted.q_rad2_per_s3});
  }
  return d;
}

std::string ComparisonToJson(const ComparisonReport& rep) {
  nlohmann::json j;
  j["format"] = "vgyro-comparison";
  j["version"] = 1;
  j["sample_period_s"] = rep.sample_period_s;
  j["num_samples"] = rep.num_samples;
  j["gyros"] = rep.gyro_names;
  nlohmann::json fusers = nlohmann::json::array();
  const int avg = rep.Find("average");
  for (const auto& c : rep.fusers) {
    nlohmann::json f;
    f["name"] = c.name;
    f["description"] = c.description;
    if (c.weights.size() > 0) f["weights"] = std::vector<double>(c.weights.data(), c.weights.data() + c.weights.size());
    f["predicted"] = Psd(c.predicted);
    nlohmann::json m = Psd({c.measured.r_rad2_per_s, c.measured.q_rad2_per_s3});
    m["R_stderr"] = c.measured.r_stderr;
    m["Q_stderr"] = c.measured.q_stderr;
    m["Q_identified"] = c.measured.q_identified;
    if (!c.measured.q_identified) m["Q_upper_bound_rad2_per_s3"] = c.measured.q_upper_bound;
    f["measured"] = m;
    if (c.truth) f["true"] = Psd(*c.truth);
    if (avg >= 0) {
      const auto& a = rep.fusers[static_cast<size_t>(avg)];
      nlohmann::json gain;
      gain["predicted"] = a.predicted.q_rad2_per_s3 / c.predicted.q_rad2_per_s3;
      gain["measured"] = a.measured.q_rad2_per_s3 / c.measured.q_rad2_per_s3;
      if (c.truth && a.truth) gain["true"] = a.truth->q_rad2_per_s3 / c.truth->q_rad2_per_s3;
      f["drift_gain_over_average"] = gain;
    }
    fusers.push_back(f);
  }
  j["fusers"] = fusers;
  j["bounds"] = {{"R_rad2_per_s", rep.bounds.r_rad2_per_s}, {"Q_rad2_per_s3", rep.bounds.q_rad2_per_s3}};
  if (rep.true_bounds) {
    j["true_bounds"] = {{"R_rad2_per_s", rep.true_bounds->r_rad2_per_s},
                        {"Q_rad2_per_s3", rep.true_bounds->q_rad2_per_s3}};
  }
  j["notes"] = rep.notes;
  return j.dump(2) + "\n";
}

namespace {

struct Row {
  std::vector<std::string> cells;
};

// Column-aligned text table; the first column left-aligned, the others right-aligned.
std::string AlignTable(const std::vector<std::string>& header, const std::vector<Row>& rows) {
  std::vector<size_t> w(header.size(), 0);
  for (size_t i = 0; i < header.size(); ++i) w[i] = header[i].size();
  for (const auto& r : rows) {
    for (size_t i = 0; i < r.cells.size() && i < w.size(); ++i) w[i] = std::max(w[i], r.cells[i].size());
  }
  std::ostringstream os;
  auto line = [&](const std::vector<std::string>& cells) {
    for (size_t i = 0; i < w.size(); ++i) {
      const std::string c = i < cells.size() ? cells[i] : "";
      if (i == 0) {
        os << c << std::string(w[i] - c.size(), ' ');
      } else {
        os << "  " << std::string(w[i] - c.size(), ' ') << c;
      }
    }
    os << "\n";
  };
  line(header);
  size_t total = 0;
  for (size_t x : w) total += x + 2;
  os << std::string(total - 2, '-') << "\n";
  for (const auto& r : rows) line(r.cells);
  return os.str();
}

std::string MarkdownTable(const std::vector<std::string>& header, const std::vector<Row>& rows) {
  std::ostringstream os;
  os << "|";
  for (const auto& h : header) os << " " << h << " |";
  os << "\n|";
  for (size_t i = 0; i < header.size(); ++i) os << (i == 0 ? "---|" : "---:|");
  os << "\n";
  for (const auto& r : rows) {
    os << "|";
    for (const auto& c : r.cells) os << " " << c << " |";
    os << "\n";
  }
  return os.str();
}

// Noise rows: ARW and RRW predicted / measured (+- se) / true, drift gain over the average.
void NoiseRows(const ComparisonReport& rep, std::vector<std::string>* header, std::vector<Row>* rows) {
  const bool has_true = rep.true_bounds.has_value();
  *header = {"fuser", "ARW pred", "ARW meas", "+-se"};
  if (has_true) header->push_back("ARW true");
  for (const char* h : {"RRW pred", "RRW meas", "+-se"}) header->push_back(h);
  if (has_true) header->push_back("RRW true");
  for (const char* h : {"gain pred", "gain meas"}) header->push_back(h);
  if (has_true) header->push_back("gain true");
  const int avg = rep.Find("average");
  for (const auto& c : rep.fusers) {
    Row r;
    r.cells.push_back(c.name);
    r.cells.push_back(Fmt("%.4f", Arw(c.predicted.r_rad2_per_s)));
    r.cells.push_back(Fmt("%.4f", Arw(c.measured.r_rad2_per_s)));
    r.cells.push_back(Fmt("%.4f", ArwStderr(c.measured.r_rad2_per_s, c.measured.r_stderr)));
    if (has_true) r.cells.push_back(c.truth ? Fmt("%.4f", Arw(c.truth->r_rad2_per_s)) : "n/a");
    r.cells.push_back(Fmt("%.4f", Rrw(c.predicted.q_rad2_per_s3)));
    if (c.measured.q_identified) {
      r.cells.push_back(Fmt("%.4f", Rrw(c.measured.q_rad2_per_s3)));
      r.cells.push_back(Fmt("%.4f", RrwStderr(c.measured.q_rad2_per_s3, c.measured.q_stderr)));
    } else {
      r.cells.push_back("< " + Fmt("%.4f", Rrw(c.measured.q_upper_bound)));
      r.cells.push_back("n/a");
    }
    if (has_true) r.cells.push_back(c.truth ? Fmt("%.4f", Rrw(c.truth->q_rad2_per_s3)) : "n/a");
    if (avg >= 0) {
      const auto& a = rep.fusers[static_cast<size_t>(avg)];
      r.cells.push_back(Fmt("%.2f", a.predicted.q_rad2_per_s3 / c.predicted.q_rad2_per_s3));
      r.cells.push_back(c.measured.q_identified && a.measured.q_identified
                            ? Fmt("%.2f", a.measured.q_rad2_per_s3 / c.measured.q_rad2_per_s3)
                            : "n/a");
      if (has_true) {
        r.cells.push_back(c.truth && a.truth ? Fmt("%.2f", a.truth->q_rad2_per_s3 / c.truth->q_rad2_per_s3) : "n/a");
      }
    }
    rows->push_back(r);
  }
  Row b;
  b.cells.push_back("bound");
  b.cells.push_back(Fmt("%.4f", Arw(rep.bounds.r_rad2_per_s)));
  b.cells.push_back("");
  b.cells.push_back("");
  if (has_true) b.cells.push_back(Fmt("%.4f", Arw(rep.true_bounds->r_rad2_per_s)));
  b.cells.push_back(Fmt("%.4f", Rrw(rep.bounds.q_rad2_per_s3)));
  rows->push_back(b);
}

void WeightRows(const ComparisonReport& rep, std::vector<std::string>* header, std::vector<Row>* rows) {
  *header = {"fuser"};
  for (const auto& n : rep.gyro_names) header->push_back(n);
  for (const auto& c : rep.fusers) {
    Row r;
    r.cells.push_back(c.name);
    if (c.weights.size() == 0) {
      r.cells.push_back("(time-varying gains: " + c.description + ")");
    } else {
      for (Eigen::Index i = 0; i < c.weights.size(); ++i) r.cells.push_back(Fmt("%.4f", c.weights[i]));
    }
    rows->push_back(r);
  }
}

const char* kLegendText =
    "ARW in deg/sqrt(h), RRW in deg/h/sqrt(h); pred = the fuser's prediction from the model, meas = fitted to its "
    "output on this record (+-se: standard error), true = its weights under the true model; gain = RRW PSD of the "
    "average / RRW PSD of the fuser; bound: 1/(1'R^-1 1) and 1/(1'Q^-1 1).";

}  // namespace

std::string FormatComparisonTable(const ComparisonReport& rep) {
  std::vector<std::string> header;
  std::vector<Row> rows;
  NoiseRows(rep, &header, &rows);
  std::ostringstream os;
  os << "Virtual gyros (" << rep.num_samples << " samples at " << 1.0 / rep.sample_period_s << " Hz):\n"
     << AlignTable(header, rows) << kLegendText << "\n\n";
  header.clear();
  rows.clear();
  WeightRows(rep, &header, &rows);
  // Weights table: the Kalman row has one long cell, so align only the static rows.
  std::vector<Row> static_rows, other_rows;
  for (auto& r : rows) (r.cells.size() > 2 || rep.gyro_names.size() <= 1 ? static_rows : other_rows).push_back(r);
  os << "Weights c (y_v = c'y, sum 1):\n" << AlignTable(header, static_rows);
  for (const auto& r : other_rows) os << r.cells[0] << "  " << r.cells[1] << "\n";
  for (const auto& n : rep.notes) os << "note: " << n << "\n";
  return os.str();
}

std::string ComparisonMarkdown(const ComparisonReport& rep) {
  std::vector<std::string> header;
  std::vector<Row> rows;
  NoiseRows(rep, &header, &rows);
  std::ostringstream os;
  os << MarkdownTable(header, rows) << "\n" << kLegendText << "\n\n";
  header.clear();
  rows.clear();
  WeightRows(rep, &header, &rows);
  os << "Weights c (y_v = c'y, sum 1):\n\n" << MarkdownTable(header, rows);
  if (!rep.notes.empty()) {
    os << "\nNotes:\n\n";
    for (const auto& n : rep.notes) os << "- " << n << "\n";
  }
  return os.str();
}

Status WriteTextFile(const std::string& path, const std::string& text) {
  if (path == "-") {
    std::cout << text << std::flush;
    return std::cout ? OkStatus() : DataLossError("<stdout>: write failed");
  }
  std::ofstream out(path, std::ios::trunc | std::ios::binary);
  if (!out) return NotFoundError(path + ": cannot create the file");
  out << text;
  out.close();
  if (!out) return DataLossError(path + ": write failed");
  return OkStatus();
}

}  // namespace vgyro::tools
