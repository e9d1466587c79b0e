#include "compare.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include <nlohmann/json.hpp>

#include "progress.h"
#include "report.h"
#include "text_table.h"
#include "vgyro/allan/allan.h"
#include "vgyro/allan/white_random_walk_fit.h"
#include "vgyro/core/delta_method.h"
#include "vgyro/core/units.h"
#include "vgyro/filters/kalman_allan.h"
#include "vgyro/filters/kalman_fuser.h"

namespace vgyro::tools {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr Eigen::Index kChunk = 1 << 16;


// Delta method; no SE (NaN) for a term at or below zero.
double ArwStderr(double r, double r_se) { return SqrtStderr(r, r_se, ArwPerSqrtPsdFactor(), SqrtStderrAtZero::kNaN); }
double RrwStderr(double q, double q_se) { return SqrtStderr(q, q_se, RrwPerSqrtPsdFactor(), SqrtStderrAtZero::kNaN); }
double Arw(double r) { return r >= 0 ? PsdToArwDegPerSqrtH(r) : kNaN; }
double Rrw(double q) { return q >= 0 ? PsdToRrwDegPerHPerSqrtH(q) : kNaN; }

// Runs one fuser over the record in chunks (progress), returns the fused rate as a 1-gyro rate record (no
// names: the Allan step then checks it as MeasureNoise's row does), whose storage its Allan statistics reuse.
Status RunFuser(Fuser& fuser, const GyroRecord& rate, GyroRecord* fused, bool progress) {
  const Eigen::Index n = rate.num_epochs();
  fused->samples.resize(1, n);
  fused->sample_period_s = rate.sample_period_s;
  fused->kind = InputKind::kRate;
  fused->gyro_names.clear();
  FuseBatch batch;
  Progress p("fusing with " + fuser.name(), n, progress);
  for (Eigen::Index start = 0; start < n; start += kChunk) {
    const Eigen::Index len = std::min(kChunk, n - start);
    VGYRO_RETURN_IF_ERROR(fuser.UpdateBatch(static_cast<double>(start) * rate.sample_period_s,
                                            rate.samples.middleCols(start, len), &batch));
    fused->samples.row(0).segment(start, len) = batch.rate_rad_s.transpose();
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
                                     const std::vector<std::int64_t>& m, const AllanKernelTable& table,
                                     AdevSeries* adev) {
  const Eigen::MatrixXd row = rate_rad_s.transpose();
  VGYRO_ASSIGN_OR_RETURN(AllanCovarianceSet set, ComputeAllanCovariance(row, sample_period_s, InputKind::kRate,
                                                                        AllanEstimator::kOverlapping, m, false));
  return MeasureNoiseFromSet(set, table, adev);
}

StatusOr<MeasuredNoise> MeasureNoiseFromSet(AllanCovarianceSet set, const AllanKernelTable& table, AdevSeries* adev) {
  const double sample_period_s = set.sample_period_s;
  set.gyro_names = {"fused"};
  VGYRO_ASSIGN_OR_RETURN(const MeasuredNoise out, FitWhiteAndRandomWalk(set, table));
  if (adev != nullptr) {
    adev->tau_s.clear();
    adev->adev_rad_s.clear();
    adev->lo_rad_s.clear();
    adev->hi_rad_s.clear();
    auto bounds = AllanConfidenceBounds(set, Eigen::MatrixXd::Constant(1, 1, out.r_rad2_per_s / sample_period_s),
                                        Eigen::MatrixXd::Constant(1, 1, out.q_rad2_per_s3 * sample_period_s));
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

namespace {

// CompareFusers and CompareFusersConsuming (consume == &record: after the fusers, the gyros' own Allan
// statistics reuse its storage). The fusers run first and the gyros' Allan statistics (for the plot) last, so
// that the record and one fused output (whose Allan statistics reuse its own storage) are the only large arrays
// alive together. A record with a non-finite sample keeps the order of old (the gyros' Allan step first), so
// that its error is the same.
StatusOr<ComparisonReport> CompareFusersImpl(const GyroRecord& record, GyroRecord* consume,
                                             const ArrayNoiseModel& model, const ArrayNoiseModel* truth,
                                             const CompareOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  VGYRO_RETURN_IF_ERROR(record.Validate());
  // Rate input is used where it lies (no copy of the record).
  const bool is_rate = record.kind == InputKind::kRate;
  GyroRecord differenced;
  if (!is_rate) {
    differenced = record.AsRate();
    if (consume != nullptr) *consume = GyroRecord();  // the angle record has served
    consume = &differenced;                            // a copy of our own
  }
  const GyroRecord& rate = is_rate ? record : differenced;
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

  // The gyros themselves, for the plot: overlapping Allan variances with bounds under the model.
  // consume: the record's storage is reused (it is not read afterwards).
  auto gyro_adev = [&](GyroRecord* consumed) -> Status {
    Progress::Stage("Allan variance of the " + std::to_string(g) + " gyros", options.progress);
    VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> scales,
                           MakeScales(options.taus, rate.num_epochs(), AllanEstimator::kOverlapping));
    VGYRO_ASSIGN_OR_RETURN(const AllanCovarianceSet set,
                           consumed != nullptr
                               ? ComputeAllanCovarianceConsuming(consumed, AllanEstimator::kOverlapping, scales, false)
                               : ComputeAllanCovariance(rate, AllanEstimator::kOverlapping, scales, false));
    auto bounds = AllanConfidenceBounds(set, model.R_per_sample(), model.Q_per_sample());
    for (int i = 0; i < g; ++i) {
      rep.gyro_adev.push_back(GyroAdevSeries(rep.gyro_names[static_cast<size_t>(i)], set, bounds, i));
    }
    return OkStatus();
  };
  const bool gyros_last = rate.samples.allFinite();
  if (!gyros_last) VGYRO_RETURN_IF_ERROR(gyro_adev(nullptr));

  // Every fused output has the same length and scales: one table of exact estimator covariances
  // (the expensive part of the fits) serves them all.
  VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> m,
                         MakeScales(options.taus, rate.num_epochs(), AllanEstimator::kOverlapping));
  const AllanKernelTable table = ComputeKernelTable(AllanEstimator::kOverlapping, rate.num_epochs(), m);
  struct PendingCurve {
    size_t fuser = 0;    // index in rep.fusers
    double q_w = 0.0;
    size_t note_at = 0;  // where its note goes in rep.notes (the order of the loop)
  };
  std::vector<PendingCurve> curves;
  GyroRecord fused;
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
    const auto fuse_start = std::chrono::steady_clock::now();
    VGYRO_RETURN_IF_ERROR(RunFuser(f, rate, &fused, options.progress));
    c.fuse_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - fuse_start).count();
    c.adev.label = c.name;
    // The fused output's Allan statistics over its own storage (MeasureNoise's numbers, bit for bit).
    VGYRO_ASSIGN_OR_RETURN(const AllanCovarianceSet fused_set,
                           ComputeAllanCovarianceConsuming(&fused, AllanEstimator::kOverlapping, m, false));
    VGYRO_ASSIGN_OR_RETURN(c.measured, MeasureNoiseFromSet(fused_set, table, &c.adev));
    if (!c.measured.q_identified) {
      rep.notes.push_back(c.name + ": the record is too short to identify its rate random walk (Q < " +
                          FormatNumber("%.3g", c.measured.q_upper_bound_rad2_per_s3) + " rad^2/s^3)");
    }
    if (kind == FuserKind::kKalman) {
      // Its output weights the array like R^-1 below the filter's slowest time constant and like OLC's
      // Q^-1 1 above it, so a two-term fit over every scale biases the drift (about 4x on the 6-gyro array,
      // docs/fusion.md). Measure the drift only at tau >= 4 time constants; the ARW stays from the full fit.
      const double q_w = fo.kalman_q_w_rad2_per_s3 > 0.0 ? fo.kalman_q_w_rad2_per_s3 : DefaultKalmanQw(model);
      std::vector<int> all(static_cast<size_t>(g));
      for (int i = 0; i < g; ++i) all[static_cast<size_t>(i)] = i;
      auto ss = SolveKalmanSteadyState(model, q_w, all);
      // Its exact predicted curve: after the loop, once the record has been given up.
      curves.push_back({rep.fusers.size(), q_w, rep.notes.size()});
      if (ss.ok()) {
        const double tau_min_s = 4.0 * ss->slowest_time_constant_s;
        std::vector<std::int64_t> m_long;
        for (std::int64_t mm : m) {
          if (static_cast<double>(mm) * rate.sample_period_s >= tau_min_s) m_long.push_back(mm);
        }
        if (m_long.size() >= 3) {
          const AllanKernelTable table_long = ComputeKernelTable(AllanEstimator::kOverlapping, rate.num_epochs(),
                                                                 m_long);
          auto long_fit = MeasureNoiseFromSet(SubsetOfScales(fused_set, m_long), table_long, nullptr);
          if (long_fit.ok()) {
            c.measured.q_rad2_per_s3 = long_fit->q_rad2_per_s3;
            c.measured.q_stderr_rad2_per_s3 = long_fit->q_stderr_rad2_per_s3;
            c.measured.q_identified = long_fit->q_identified;
            c.measured.q_upper_bound_rad2_per_s3 = long_fit->q_upper_bound_rad2_per_s3;
          }
          rep.notes.push_back("kalman: measured drift fitted at tau >= " + FormatNumber("%.4g", tau_min_s) +
                              " s (4 x its slowest time constant, " + std::to_string(m_long.size()) +
                              " scales); below that its Allan curve is not white noise + random walk");
        } else {
          rep.notes.push_back("kalman: the record is too short to measure its drift (needs several scales at tau >= " +
                              FormatNumber("%.4g", tau_min_s) +
                              " s, 4 x its slowest time constant); its measured RRW is from a biased all-scale fit");
        }
      }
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
  if (gyros_last) VGYRO_RETURN_IF_ERROR(gyro_adev(consume));
  // The Kalman filter's exact predicted curve (the ideal blend of the two bounds, sqrt(R_out/tau + Q_out tau/3),
  // is optimistic near the Allan minimum): 8 scales per decade. It needs two arrays of up to N doubles, so it
  // runs here, after the record has been given up (consume); it depends on the model only.
  for (auto it = curves.rbegin(); it != curves.rend(); ++it) {
    FuserComparison& c = rep.fusers[it->fuser];
    std::vector<int> all(static_cast<size_t>(g));
    for (int i = 0; i < g; ++i) all[static_cast<size_t>(i)] = i;
    std::vector<std::int64_t> mc;
    for (double lm = 0.0; std::pow(10.0, lm) <= 0.5 * static_cast<double>(rep.num_samples); lm += 0.125) {
      const auto mm = static_cast<std::int64_t>(std::llround(std::pow(10.0, lm)));
      if (mc.empty() || mm > mc.back()) mc.push_back(mm);
    }
    auto av = KalmanPredictedAllanVariance(model, it->q_w, all, mc);
    if (av.ok()) {
      for (size_t k = 0; k < mc.size(); ++k) {
        if (!((*av)[k] > 0)) continue;
        c.predicted_curve_tau_s.push_back(static_cast<double>(mc[k]) * rep.sample_period_s);
        c.predicted_curve_adev_rad_s.push_back(std::sqrt((*av)[k]));
      }
    } else {
      rep.notes.insert(rep.notes.begin() + static_cast<std::ptrdiff_t>(it->note_at),
                       "kalman: no exact predicted Allan curve (" + av.status().message() +
                           "); the plot shows the blend of its ARW and RRW");
    }
  }
  rep.wall_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return rep;
}

}  // namespace

StatusOr<ComparisonReport> CompareFusers(const GyroRecord& record, const ArrayNoiseModel& model,
                                         const ArrayNoiseModel* truth, const CompareOptions& options) {
  return CompareFusersImpl(record, nullptr, model, truth, options);
}

StatusOr<ComparisonReport> CompareFusersConsuming(GyroRecord* record, const ArrayNoiseModel& model,
                                                  const ArrayNoiseModel* truth, const CompareOptions& options) {
  if (record == nullptr) return InvalidArgumentError("compare: no record");
  StatusOr<ComparisonReport> out = CompareFusersImpl(*record, record, model, truth, options);
  *record = GyroRecord();  // released on every path
  return out;
}

AllanPlotData ComparisonPlot(const ComparisonReport& rep, const ArrayNoiseModel& model, const std::string& title,
                             const ComparisonPlotOptions& options) {
  AllanPlotData d;
  d.title = title;
  d.gyros = rep.gyro_adev;
  for (int i = 0; i < model.num_gyros(); ++i) {
    d.gyro_models.push_back({model.gyro_names()[static_cast<size_t>(i)], model.R_rad2_per_s()(i, i),
                             model.Q_rad2_per_s3()(i, i)});
  }
  for (const auto& c : rep.fusers) {
    if (!options.fusers.empty() &&
        std::find(options.fusers.begin(), options.fusers.end(), c.name) == options.fusers.end()) {
      continue;
    }
    d.virtual_measured.push_back(c.adev);
    d.virtual_models.push_back({c.name, c.predicted.r_rad2_per_s, c.predicted.q_rad2_per_s3, c.predicted_curve_tau_s,
                                c.predicted_curve_adev_rad_s});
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
  if (!rep.model_override.empty()) j["model_override"] = rep.model_override;
  nlohmann::json fusers = nlohmann::json::array();
  const int avg = rep.Find("average");
  for (const auto& c : rep.fusers) {
    nlohmann::json f;
    f["name"] = c.name;
    f["description"] = c.description;
    if (c.weights.size() > 0) f["weights"] = std::vector<double>(c.weights.data(), c.weights.data() + c.weights.size());
    f["predicted"] = Psd(c.predicted);
    if (!c.predicted_curve_tau_s.empty()) {
      f["predicted_adev_curve"] = {{"tau_s", c.predicted_curve_tau_s}, {"adev_rad_s", c.predicted_curve_adev_rad_s}};
    }
    nlohmann::json m = Psd({c.measured.r_rad2_per_s, c.measured.q_rad2_per_s3});
    m["R_stderr"] = c.measured.r_stderr_rad2_per_s;
    m["Q_stderr"] = c.measured.q_stderr_rad2_per_s3;
    m["Q_identified"] = c.measured.q_identified;
    if (!c.measured.q_identified) m["Q_upper_bound_rad2_per_s3"] = c.measured.q_upper_bound_rad2_per_s3;
    f["measured"] = m;
    if (c.truth) f["true"] = Psd(*c.truth);
    f["fuse_time_s"] = c.fuse_time_s;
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
  j["wall_time_s"] = rep.wall_time_s;
  // Names are validated as UTF-8 where they are read; `replace` keeps a bad byte from throwing here.
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
}

namespace {

std::string MeasCell(double v, double se, const char* fmt) {
  if (!std::isfinite(v)) return "n/a";
  std::string s = FormatNumber(fmt, v);
  if (std::isfinite(se) && se > 0) s += " \u00b1 " + FormatNumber(fmt, se);
  return s;
}

// Noise rows: ARW and RRW predicted / measured (+- se) / true, drift gain over the average.
void NoiseRows(const ComparisonReport& rep, TableRow* groups, TableRow* header, std::vector<TableRow>* rows) {
  const bool has_true = rep.true_bounds.has_value();
  *header = {"fuser"};
  *groups = {""};
  auto group = [&](const std::string& g, const char* measured) {
    header->push_back("predicted");
    header->push_back(measured);
    groups->push_back(g);
    groups->push_back(g);
    if (has_true) {
      header->push_back("true");
      groups->push_back(g);
    }
  };
  group("ARW [deg/\u221ah]", "measured \u00b1 se");
  group("RRW [deg/h/\u221ah]", "measured \u00b1 se");
  group("drift gain over average", "measured");
  const int avg = rep.Find("average");
  const FuserComparison* a = avg >= 0 ? &rep.fusers[static_cast<size_t>(avg)] : nullptr;
  for (const auto& c : rep.fusers) {
    TableRow r = {c.name};
    r.push_back(FormatNumber("%.4f", Arw(c.predicted.r_rad2_per_s)));
    r.push_back(MeasCell(Arw(c.measured.r_rad2_per_s), ArwStderr(c.measured.r_rad2_per_s, c.measured.r_stderr_rad2_per_s), "%.4f"));
    if (has_true) r.push_back(c.truth ? FormatNumber("%.4f", Arw(c.truth->r_rad2_per_s)) : "n/a");
    r.push_back(FormatNumber("%.3f", Rrw(c.predicted.q_rad2_per_s3)));
    r.push_back(c.measured.q_identified
                    ? MeasCell(Rrw(c.measured.q_rad2_per_s3), RrwStderr(c.measured.q_rad2_per_s3, c.measured.q_stderr_rad2_per_s3), "%.3f")
                    : "< " + FormatNumber("%.3f", Rrw(c.measured.q_upper_bound_rad2_per_s3)));
    if (has_true) r.push_back(c.truth ? FormatNumber("%.3f", Rrw(c.truth->q_rad2_per_s3)) : "n/a");
    if (a != nullptr) {
      r.push_back(FormatNumber("%.2f", a->predicted.q_rad2_per_s3 / c.predicted.q_rad2_per_s3));
      r.push_back(c.measured.q_identified && a->measured.q_identified
                      ? FormatNumber("%.2f", a->measured.q_rad2_per_s3 / c.measured.q_rad2_per_s3)
                      : "n/a");
      if (has_true) {
        r.push_back(c.truth && a->truth ? FormatNumber("%.2f", a->truth->q_rad2_per_s3 / c.truth->q_rad2_per_s3) : "n/a");
      }
    } else {
      r.resize(header->size(), "n/a");
    }
    rows->push_back(r);
  }
  TableRow b = {"bound"};
  b.push_back(FormatNumber("%.4f", Arw(rep.bounds.r_rad2_per_s)));
  b.push_back("");
  if (has_true) b.push_back(FormatNumber("%.4f", Arw(rep.true_bounds->r_rad2_per_s)));
  b.push_back(FormatNumber("%.3f", Rrw(rep.bounds.q_rad2_per_s3)));
  b.push_back("");
  if (has_true) b.push_back(FormatNumber("%.3f", Rrw(rep.true_bounds->q_rad2_per_s3)));
  if (a != nullptr) {
    b.push_back(FormatNumber("%.2f", a->predicted.q_rad2_per_s3 / rep.bounds.q_rad2_per_s3));
    b.push_back("");
    if (has_true && a->truth) b.push_back(FormatNumber("%.2f", a->truth->q_rad2_per_s3 / rep.true_bounds->q_rad2_per_s3));
  }
  rows->push_back(b);
}

void WeightRows(const ComparisonReport& rep, TableRow* header, std::vector<TableRow>* rows,
                std::vector<std::string>* others) {
  *header = {"weights c"};
  for (const auto& n : rep.gyro_names) header->push_back(n);
  for (const auto& c : rep.fusers) {
    if (c.weights.size() == 0) {
      others->push_back(c.name + ": no static weights (" + c.description + ")");
      continue;
    }
    TableRow r = {c.name};
    for (Eigen::Index i = 0; i < c.weights.size(); ++i) r.push_back(FormatNumber("%+.4f", c.weights[i]));
    rows->push_back(r);
  }
}

const char* kLegendText =
    "predicted: from the model the fuser was designed on; measured: Allan fit of the fused output of this record "
    "(\u00b1 one standard error); true: the same fuser under the true model. Drift gain = RRW PSD of the average / "
    "RRW PSD of the fuser. bound: 1/(1'R\u207b\u00b91) (ARW) and 1/(1'Q\u207b\u00b91) (RRW, the OLC drift).";

}  // namespace

std::string FormatComparisonTable(const ComparisonReport& rep) {
  TableRow groups, header;
  std::vector<TableRow> rows;
  NoiseRows(rep, &groups, &header, &rows);
  std::ostringstream os;
  os << AlignTable(header, rows, groups) << WrapText(kLegendText) << "\n";
  header.clear();
  rows.clear();
  std::vector<std::string> others;
  WeightRows(rep, &header, &rows, &others);
  os << AlignTable(header, rows);
  for (const auto& o : others) os << o << "\n";
  for (const auto& n : rep.notes) os << "note: " << n << "\n";
  return os.str();
}

std::string ComparisonMarkdown(const ComparisonReport& rep) {
  TableRow groups, header;
  std::vector<TableRow> rows;
  NoiseRows(rep, &groups, &header, &rows);
  // Markdown has no grouped headers: prefix each column with its group.
  for (size_t i = 1; i < header.size(); ++i) header[i] = groups[i] + " " + header[i];
  std::ostringstream os;
  os << MarkdownTable(header, rows) << "\n" << kLegendText << "\n\n";
  header.clear();
  rows.clear();
  std::vector<std::string> others;
  WeightRows(rep, &header, &rows, &others);
  os << MarkdownTable(header, rows);
  for (const auto& o : others) os << "\n" << o << "\n";
  if (!rep.notes.empty()) {
    os << "\nNotes:\n\n";
    std::vector<std::string> seen;  // each note once
    for (const auto& n : rep.notes) {
      if (std::find(seen.begin(), seen.end(), n) != seen.end()) continue;
      seen.push_back(n);
      os << "- " << n << "\n";
    }
  }
  return os.str();
}

}  // namespace vgyro::tools
