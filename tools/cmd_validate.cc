// `vgyro validate REC`: the promised gain checked on held-out data (docs/segments.md). The first
// (1 - holdout) of the record calibrates the model (joint fit); the rest is fused with every fuser and with
// the empirical SVO-style baseline (weights c = AC^-1 1 / 1'AC^-1 1 minimizing the measured Allan covariance
// AC(tau_target) of the calibration part, no model); each output's ARW and RRW are measured (Allan fit with
// standard errors) and set against the prediction, with the realized drift gain over the plain average.
// A fuser whose realized drift is worse than the average's (by more than 2 combined SE) is warned about.
#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

#include <Eigen/Cholesky>

#include "commands.h"
#include "compare.h"
#include "input_options.h"
#include "segments.h"
#include "text_table.h"
#include "vgyro/calib/allan.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/core/units.h"

namespace vgyro::tools {
namespace {

struct ValidateArgs {
  std::string input;
  InputArgs in;
  double holdout = 0.5;
  double target_tau_s = 0.0;  // 0: the longest calibration scale
  bool full_r = false;
  bool allow_unidentified = false;
  std::string report_md;
  bool quiet = false;
};

std::string Num(double v, int digits = 4) {
  std::ostringstream os;
  os.precision(digits);
  os << v;
  return os.str();
}

Status RunValidate(const ValidateArgs& a) {
  VGYRO_ASSIGN_OR_RETURN(const GyroRecord rec, ReadInput(a.input, a.in, !a.quiet));
  const std::int64_t N = rec.num_epochs();
  const std::int64_t n_cal = static_cast<std::int64_t>(std::floor((1.0 - a.holdout) * static_cast<double>(N)));
  if (n_cal < 64 || N - n_cal < 64) {
    return OutOfRangeError("--holdout " + Num(a.holdout) + " leaves " + std::to_string(n_cal) + " calibration and " +
                           std::to_string(N - n_cal) + " held-out epochs; both need at least 64");
  }
  GyroRecord cal_rec = rec, test_rec = rec;
  cal_rec.samples = rec.samples.leftCols(n_cal);
  test_rec.samples = rec.samples.rightCols(N - n_cal);
  cal_rec.time_s.resize(0);
  test_rec.time_s.resize(0);
  // The not-static check on the whole record first (a rotation is no basis for a promise).
  {
    PreparedRecord p;
    p.gyro = rec;
    RealRecordArgs ra;
    VGYRO_ASSIGN_OR_RETURN(const SegmentFinding f, FindSegments(p, ra));
    VGYRO_RETURN_IF_ERROR(CheckStatic(f, p, ra));
  }
  CalibrationOptions opt;
  opt.joint.full_r = a.full_r;
  opt.require_identified_q = !a.allow_unidentified;
  VGYRO_ASSIGN_OR_RETURN(const CalibrationResult cal, CalibrateRecord(cal_rec, opt));

  CompareOptions co;
  co.progress = !a.quiet;
  VGYRO_ASSIGN_OR_RETURN(ComparisonReport rep, CompareFusers(test_rec, cal.model, nullptr, co));

  // Empirical baseline: the measured Allan covariance of the calibration part at the target scale.
  const AllanCovarianceSet& set = cal.acov;
  size_t k_star = set.num_scales() - 1;
  if (a.target_tau_s > 0.0) {
    double best = 1e300;
    for (size_t k = 0; k < set.num_scales(); ++k) {
      const double d = std::abs(std::log(set.tau_s(k) / a.target_tau_s));
      if (d < best) {
        best = d;
        k_star = k;
      }
    }
  }
  const int g = rec.num_gyros();
  const Eigen::MatrixXd ac = 0.5 * (set.ac[k_star] + set.ac[k_star].transpose());
  Eigen::LDLT<Eigen::MatrixXd> ldlt(ac);
  Eigen::VectorXd c = ldlt.solve(Eigen::VectorXd::Ones(g));
  std::string svo_note;
  bool svo_ok = ldlt.info() == Eigen::Success && c.allFinite() && std::abs(c.sum()) > 0.0;
  MeasuredNoise svo;
  if (svo_ok) {
    c /= c.sum();
    const Eigen::VectorXd fused = test_rec.samples.transpose() * c;
    VGYRO_ASSIGN_OR_RETURN(const std::vector<std::int64_t> m,
                           MakeScales(co.taus, test_rec.num_epochs(), AllanEstimator::kOverlapping));
    const AllanKernelTable table = ComputeKernelTable(AllanEstimator::kOverlapping, test_rec.num_epochs(), m);
    auto meas = MeasureNoise(fused, rec.sample_period_s, m, table, nullptr);
    svo_ok = meas.ok();
    if (meas.ok()) svo = *meas;
  }

  const int ia = rep.Find("average");
  const double q_avg = ia >= 0 ? rep.fusers[static_cast<size_t>(ia)].measured.q_rad2_per_s3 : 0.0;
  const double q_avg_se = ia >= 0 ? rep.fusers[static_cast<size_t>(ia)].measured.q_stderr : 0.0;
  std::vector<TableRow> rows;
  std::vector<std::string> warnings;
  auto row = [&](const std::string& name, const NoisePsd* pred, const MeasuredNoise& m, const std::string& w) {
    const double arw = PsdToArwDegPerSqrtH(m.r_rad2_per_s);
    const double arw_se = m.r_rad2_per_s > 0 ? arw * 0.5 * m.r_stderr / m.r_rad2_per_s : 0.0;
    const double rrw = PsdToRrwDegPerHPerSqrtH(std::max(m.q_rad2_per_s3, 0.0));
    const double rrw_se = m.q_rad2_per_s3 > 0 ? rrw * 0.5 * m.q_stderr / m.q_rad2_per_s3 : 0.0;
    const double gain = m.q_rad2_per_s3 > 0 && q_avg > 0 ? q_avg / m.q_rad2_per_s3 : std::nan("");
    rows.push_back({name, pred ? Num(PsdToArwDegPerSqrtH(pred->r_rad2_per_s)) : "n/a", Num(arw) + " ± " + Num(arw_se, 2),
                    pred ? Num(PsdToRrwDegPerHPerSqrtH(pred->q_rad2_per_s3)) : "n/a",
                    m.q_identified ? Num(rrw) + " ± " + Num(rrw_se, 2) : "not identified",
                    pred && pred->q_rad2_per_s3 > 0 && q_avg > 0 && ia >= 0
                        ? Num(rep.fusers[static_cast<size_t>(ia)].predicted.q_rad2_per_s3 / pred->q_rad2_per_s3, 3)
                        : "n/a",
                    std::isfinite(gain) ? Num(gain, 3) : "n/a", w});
    if (name != "average" && m.q_identified && q_avg > 0 &&
        m.q_rad2_per_s3 - q_avg > 2.0 * std::hypot(m.q_stderr, q_avg_se)) {
      warnings.push_back(name + " drifts more than the plain average on the held-out part (RRW " + Num(rrw) +
                         " vs " + Num(PsdToRrwDegPerHPerSqrtH(q_avg)) + " deg/h/sqrt(h), beyond 2 combined SE)");
    }
  };
  for (const auto& f : rep.fusers) row(f.name, &f.predicted, f.measured, "");
  if (svo_ok) {
    row("svo (empirical, tau " + Num(set.tau_s(k_star), 3) + " s)", nullptr, svo, "");
  } else {
    warnings.push_back("no empirical baseline: the measured Allan covariance at the target scale is singular");
  }
  std::ostringstream os;
  os << "vgyro validate: calibrated on the first " << n_cal << " epochs, held out " << N - n_cal << " ("
     << Num(a.holdout, 3) << ")\n";
  const TableRow header = {"fuser", "ARW pred", "ARW held-out ± se", "RRW pred", "RRW held-out ± se",
                           "drift gain pred", "drift gain held-out", ""};
  os << AlignTable(header, rows);
  for (const auto& n : rep.notes) os << "note: " << n << "\n";
  for (const auto& w : warnings) os << "warning: " << w << "\n";
  std::cout << os.str();
  if (!a.report_md.empty()) {
    std::ostringstream md;
    md << "# vgyro validate: " << a.input << "\n\nCalibrated on the first " << n_cal << " epochs, fused on the held-out "
       << N - n_cal << ". ARW in deg/√h, RRW in deg/h/√h; gains are drift PSD ratios over the plain average.\n\n"
       << MarkdownTable(header, rows);
    if (!warnings.empty()) {
      md << "\n## Warnings\n\n";
      for (const auto& w : warnings) md << "- " << w << "\n";
    }
    const std::string tmp = a.report_md + ".tmp";
    {
      std::ofstream f(tmp);
      f << md.str();
      if (!f) return InvalidArgumentError(a.report_md + ": write failed");
    }
    if (std::rename(tmp.c_str(), a.report_md.c_str()) != 0) return InvalidArgumentError(a.report_md + ": rename failed");
  }
  return OkStatus();
}

}  // namespace

void RegisterValidate(CLI::App& app, int* result) {
  auto args = std::make_shared<ValidateArgs>();
  CLI::App* sub = app.add_subcommand(
      "validate",
      "Check the promised gain on held-out data: calibrate on the first part of the record, fuse the rest with every "
      "fuser and an empirical (Allan-covariance-minimizing) baseline, report realized ARW/RRW against predicted");
  sub->add_option("input", args->input, "record (static, contiguous)")->required();
  sub->add_option("--holdout", args->holdout, "fraction of the record held out (at its end)")
      ->check(CLI::Range(0.05, 0.95))
      ->capture_default_str();
  sub->add_option("--target-tau", args->target_tau_s,
                  "scale of the empirical baseline's Allan covariance, s (default: the longest calibration scale)")
      ->check(CLI::NonNegativeNumber);
  sub->add_flag("--full-r", args->full_r, "fit a full white-noise matrix");
  sub->add_flag("--allow-unidentified", args->allow_unidentified, "go on when RRW is not identified");
  sub->add_option("--report", args->report_md, "also write the table and warnings as Markdown to this file");
  AddInputOptions(sub, &args->in);
  sub->add_flag("-q,--quiet", args->quiet, "no progress on stderr");
  sub->callback([args, result]() {
    const Status s = RunValidate(*args);
    *result = s.ok() ? kExitOk : ReportError(s);
  });
}

}  // namespace vgyro::tools
