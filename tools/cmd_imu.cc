// `vgyro fuse --array` (the virtual IMU) and `vgyro align`.
//
// fuse --array output CSV columns: t_s, omega_x_rad_s, omega_y_rad_s, omega_z_rad_s (the fused body rate),
// var_x_rad2_per_s2, var_y_rad2_per_s2, var_z_rad2_per_s2 (diagonal of its predicted error covariance),
// gyros_used, gyros_used_mask, status (all | subset | rank-deficient | none); with --fdi also
// fdi_statistic, fdi_threshold, fdi_alarm (0/1), fdi_isolated (record column name or empty).
// Every output is written to a temporary file in its folder and renamed into place when complete
// (vgyro/core/output_file.h, atomic_file.h): a failed write leaves nothing under the final name.
#include "cmd_imu.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "column_match.h"
#include "commands.h"
#include "kalibr_export.h"
#include "model_guard.h"
#include "text_table.h"
#include "vgyro/core/output_file.h"
#include "vgyro/core/record_io.h"
#include "vgyro/core/units.h"
#include "vgyro/filters/imu_fdi.h"
#include "vgyro/filters/imu_fuser.h"
#include "vgyro/models/array_geometry_io.h"
#include "vgyro/models/imu_alignment.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"
#include <Eigen/Geometry>

namespace vgyro::tools {
namespace {

std::string Mat3(const Eigen::Matrix3d& M) {
  std::ostringstream os;
  os.precision(4);
  for (int i = 0; i < 3; ++i) os << (i ? "; " : "[") << M(i, 0) << ' ' << M(i, 1) << ' ' << M(i, 2);
  os << ']';
  return os.str();
}

std::string Vec3(const Eigen::Vector3d& v) {
  std::ostringstream os;
  os.precision(4);
  os << '[' << v(0) << ' ' << v(1) << ' ' << v(2) << ']';
  return os.str();
}

// The signed axis permutation nearest to C, e.g. "[-y, -x, -z]", and its angle from C (deg).
std::string NearestAxes(const Eigen::Matrix3d& C, double* angle_deg) {
  Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
  std::string out = "[";
  for (int a = 0; a < 3; ++a) {
    Eigen::Index k = 0;
    C.row(a).cwiseAbs().maxCoeff(&k);
    P(a, k) = C(a, k) < 0 ? -1.0 : 1.0;
    out += std::string(a ? ", " : "") + (C(a, k) < 0 ? "-" : "") + "xyz"[k];
  }
  *angle_deg = RotationAngleDeg(P, C);
  return out + "]";
}

}  // namespace

int RunFuseImu(const ImuFuseArgs& a) {
  auto unit = ParseRateUnit(a.rate_unit);
  if (!unit.ok()) {
    std::cerr << "vgyro fuse: --rate-unit: " << unit.status().message() << "\n";
    return kExitUsage;
  }
  auto geo = LoadArrayGeometry(a.array_path);
  if (!geo.ok()) return ReportError(geo.status());
  if (geo->dimension() != 3) {
    std::cerr << "vgyro fuse: " << a.array_path
              << ": a single-axis array (rank 1) is fused by plain `vgyro fuse` without --array\n";
    return kExitUsage;
  }
  ModelReadOptions mo;
  mo.allow_non_psd = true;
  auto model = LoadModel(a.model_path, mo);
  if (!model.ok()) return ReportError(model.status());
  // The guard of plain fuse: a misfit or unidentified model is refused unless --allow-misfit.
  if (Status guard = CheckModelForFusion(*model, a.model_path, a.allow_misfit, "vgyro fuse --array"); !guard.ok()) {
    return ReportError(guard);
  }
  const std::string model_flag = ModelOverrideFlag(*model);
  if (model->num_gyros() != geo->num_gyros()) {
    return ReportError(InvalidArgumentError(a.array_path + ": describes " + std::to_string(geo->num_gyros()) +
                                            " gyros, the model " + a.model_path + " has " +
                                            std::to_string(model->num_gyros())));
  }
  // The model's gyros by name, in the array file's order (a calibrate run names them after the record's
  // columns); a model without names is taken in the array's order.
  if (!model->gyro_names().empty()) {
    std::vector<int> order;
    bool identity = true;
    for (const std::string& name : geo->gyro_names()) {
      const auto& mn = model->gyro_names();
      const auto it = std::find(mn.begin(), mn.end(), name);
      if (it == mn.end()) {
        std::string have;
        for (const auto& n : mn) have += (have.empty() ? "" : ", ") + n;
        return ReportError(InvalidArgumentError(a.array_path + ": gyro '" + name + "' is not in the model " +
                                                a.model_path + " (its gyros: " + have +
                                                "): the model was calibrated on other columns"));
      }
      order.push_back(static_cast<int>(it - mn.begin()));
      identity = identity && order.back() == static_cast<int>(order.size()) - 1;
    }
    if (!identity) {
      auto reordered = model->Subset(order);
      if (!reordered.ok()) return ReportError(reordered.status());
      model = std::move(reordered);
    }
  }
  // Every record column must be described by the array file (and the other way round); the record is read
  // in the array's order.
  ReadOptions probe;
  probe.sample_rate_hz = a.sample_rate_hz;
  probe.rate_unit = *unit;
  probe.allow_missing = a.allow_missing;
  {
    auto rd0 = RecordReader::Open(a.input, probe);
    if (!rd0.ok()) return ReportError(rd0.status());
    Status s = CheckColumnsAccountedFor(*geo, (*rd0)->gyro_names(), a.array_path);
    if (!s.ok()) return ReportError(s);
  }
  ReadOptions ro = probe;
  ro.columns = geo->gyro_names();
  if (!a.skip_noise_check) {
    if (Status ns = CheckRecordNoiseLevel(a.input, ro, *model); !ns.ok()) return ReportError(ns);
  }
  auto reader = RecordReader::Open(a.input, ro);
  if (!reader.ok()) return ReportError(reader.status());
  RecordReader& rd = **reader;
  const int m = geo->num_gyros();
  const double T = model->sample_period_s();
  if (std::abs(rd.sample_period_s() - T) > 0.01 * T) {
    return ReportError(InvalidArgumentError(a.input + ": sample period differs from the model's by more than 1 %"));
  }
  auto fuser = MakeImuFuser(a.fuser, *model, geo->H());
  if (!fuser.ok()) {
    if (fuser.status().code() == StatusCode::kFailedPrecondition) {
      std::cerr << "vgyro fuse: error: " << fuser.status().message() << "\n";
      return kExitUnsupported;
    }
    return ReportError(fuser.status());
  }
  ImuFuser& f = **fuser;
  std::unique_ptr<ParityFdi> fdi;
  if (a.fdi) {
    FdiOptions fo;
    fo.false_alarm_per_epoch = a.fdi_false_alarm;
    fo.window_epochs = a.fdi_window;
    auto p = ParityFdi::Create(*model, geo->H(), fo);
    if (!p.ok()) {
      std::cerr << "vgyro fuse: --fdi: " << p.status().message() << "\n";
      return p.status().code() == StatusCode::kFailedPrecondition ? kExitUnsupported : kExitUsage;
    }
    fdi = std::make_unique<ParityFdi>(std::move(*p));
  }

  auto opened = OutputFile::Open(a.out, {});
  if (!opened.ok()) return ReportError(opened.status());
  OutputFile& out = **opened;
  std::ostringstream os;  // one chunk of rows; appended to `out` (checked writes) after each chunk
  os.precision(a.precision);
  os << "t_s,omega_x_rad_s,omega_y_rad_s,omega_z_rad_s,var_x_rad2_per_s2,var_y_rad2_per_s2,var_z_rad2_per_s2,"
        "gyros_used,gyros_used_mask,status";
  if (fdi) os << ",fdi_statistic,fdi_threshold,fdi_alarm,fdi_isolated";
  os << "\n";
  const auto start = std::chrono::steady_clock::now();
  Eigen::MatrixXd chunk;
  Eigen::VectorXd times;
  ImuFuseBatch batch;
  std::int64_t k_total = 0, rank_deficient = 0, alarms = 0;
  std::vector<std::int64_t> isolated(static_cast<size_t>(m), 0);
  while (true) {
    auto n = rd.Next(&chunk, static_cast<Eigen::Index>(a.chunk), &times);
    if (!n.ok()) return ReportError(n.status());
    if (*n == 0) break;
    const bool has_time = rd.timing().has_time_column && times.size() >= *n;
    const Eigen::VectorXd t = has_time ? Eigen::VectorXd(times.head(*n))
                                       : Eigen::VectorXd((Eigen::ArrayXd::LinSpaced(*n, 0, static_cast<double>(*n - 1)) +
                                                          static_cast<double>(k_total)) * T);
    for (Eigen::Index k = 0; k < *n; ++k) {
      std::string fdi_cols;
      if (fdi && chunk.col(k).allFinite()) {
        auto fr = fdi->Update(chunk.col(k));
        if (!fr.ok()) return ReportError(fr.status().WithPrefix(a.input + ": "));
        std::ostringstream fs;
        fs.precision(6);
        fs << ',' << fr->statistic << ',' << fr->threshold << ',' << (fr->alarm ? 1 : 0) << ',';
        if (fr->alarm) ++alarms;
        if (fr->isolated_gyro >= 0) {
          fs << geo->gyro_names()[static_cast<size_t>(fr->isolated_gyro)];
          ++isolated[static_cast<size_t>(fr->isolated_gyro)];
          if (a.fdi_exclude) f.SetExcluded(f.excluded() | (std::uint64_t{1} << fr->isolated_gyro));
        }
        fdi_cols = fs.str();
      } else if (fdi) {
        fdi_cols = ",nan,nan,0,";
      }
      auto r = f.Update(t(k), chunk.col(k));
      if (!r.ok()) return ReportError(r.status().WithPrefix(a.input + ": "));
      if (r->status == ImuFuseStatus::kRankDeficient) ++rank_deficient;
      os << t(k) << ',' << r->rate_rad_s(0) << ',' << r->rate_rad_s(1) << ',' << r->rate_rad_s(2) << ','
         << r->covariance_rad2_per_s2(0, 0) << ',' << r->covariance_rad2_per_s2(1, 1) << ','
         << r->covariance_rad2_per_s2(2, 2) << ',' << r->gyros_used << ',' << r->gyros_used_mask << ','
         << ImuFuseStatusName(r->status) << fdi_cols << '\n';
    }
    if (!os) return ReportError(InternalError(a.out + ": formatting the output failed"));
    if (Status w = out.Append(os.str()); !w.ok()) return ReportError(w);
    os.str(std::string());
    k_total += *n;
  }
  if (k_total == 0) return ReportError(OutOfRangeError(a.input + ": no epochs to fuse"));
  Status c = out.Commit();
  if (!c.ok()) return ReportError(c);
  const ImuPredictedNoise p = f.Predicted();
  if (!a.kalibr.empty()) {
    // Kalibr takes one isotropic density: the largest eigenvalue of each 3 x 3 PSD (conservative).
    KalibrGyro k;
    k.fuser = f.Describe() + ", virtual IMU; largest eigenvalue of the 3 x 3 noise PSDs";
    k.r_rad2_per_s = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(p.arw_psd_rad2_per_s).eigenvalues().maxCoeff();
    k.q_rad2_per_s3 = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(p.rrw_psd_rad2_per_s3).eigenvalues().maxCoeff();
    k.sample_period_s = T;
    k.source = a.model_path + " + " + a.array_path;
    k.model_override = model_flag;
    Status s = WriteKalibrYaml(k, a.kalibr);
    if (!s.ok()) return ReportError(s);
  }
  if (!a.quiet) {
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    std::cerr << "vgyro fuse: " << f.Describe() << ": " << m << " gyros, " << k_total << " epochs in " << secs
              << " s\nvgyro fuse: predicted ARW PSD (rad^2/s) " << Mat3(p.arw_psd_rad2_per_s) << ", RRW PSD (rad^2/s^3) "
              << Mat3(p.rrw_psd_rad2_per_s3) << "\nvgyro fuse: rank-deficient epochs (fewer than 3 axes left) "
              << rank_deficient << "\n";
    if (a.fuser.kind == FuserKind::kOlcTau) {
      // What the design buys at its tau: the output's Allan deviation per axis there, against the 3-axis OLC.
      const auto* st = dynamic_cast<const StaticImuFuser*>(&f);
      FuserOptions olc_opt = a.fuser;
      olc_opt.kind = FuserKind::kOlc;
      auto olc = StaticImuFuser::Create(olc_opt, *model, geo->H());
      if (st != nullptr) {
        std::cerr << "vgyro fuse: predicted ADEV at tau = " << a.fuser.target_tau_s << " s per axis (rad/s) "
                  << Vec3(st->PredictedAllanCovarianceAtTarget().diagonal().cwiseSqrt());
        if (olc.ok()) std::cerr << " (olc " << Vec3((*olc)->PredictedAllanCovarianceAtTarget().diagonal().cwiseSqrt()) << ")";
        std::cerr << "\n";
      }
    }
    if (!model_flag.empty()) std::cerr << "vgyro fuse: model_override = " << model_flag << " (--allow-misfit)\n";
    if (fdi) {
      std::cerr << "vgyro fuse: fdi: " << alarms << " alarm epochs at a false-alarm rate of " << a.fdi_false_alarm
                << " per epoch (window " << a.fdi_window << ")";
      for (int i = 0; i < m; ++i) {
        if (isolated[static_cast<size_t>(i)] > 0) std::cerr << "; " << geo->gyro_names()[static_cast<size_t>(i)] << " isolated " << isolated[static_cast<size_t>(i)] << "x";
      }
      if (f.excluded()) std::cerr << "; excluded mask " << f.excluded();
      std::cerr << "\n";
    }
  }
  return kExitOk;
}

namespace {

struct AlignArgs {
  std::string input, array_path, reference, out;
  double sample_rate_hz = 62.5;
  double min_rate = 0.0;
  std::string rate_unit = "rad/s";
  bool fit_scale = false;
};

int RunAlign(const AlignArgs& a) {
  auto unit = ParseRateUnit(a.rate_unit);
  if (!unit.ok()) {
    std::cerr << "vgyro align: --rate-unit: " << unit.status().message() << "\n";
    return kExitUsage;
  }
  auto geo = LoadArrayGeometry(a.array_path);
  if (!geo.ok()) return ReportError(geo.status());
  if (geo->imus().size() < 2) {
    std::cerr << "vgyro align: " << a.array_path << ": needs at least two 3-axis IMUs (\"imus\")\n";
    return kExitUsage;
  }
  ReadOptions ro;
  ro.sample_rate_hz = a.sample_rate_hz;
  ro.rate_unit = *unit;
  ro.columns = geo->gyro_names();
  auto rec = ReadRecord(a.input, ro);
  if (!rec.ok()) return ReportError(rec.status());
  std::vector<std::array<int, 3>> imus;
  int ref = 0;
  for (size_t i = 0; i < geo->imus().size(); ++i) {
    const ImuMounting& mnt = geo->imus()[i];
    imus.push_back({mnt.rows[0], mnt.rows[1], mnt.rows[2]});
    if (mnt.name == a.reference) ref = static_cast<int>(i);
  }
  if (!a.reference.empty() && geo->imus()[static_cast<size_t>(ref)].name != a.reference) {
    std::cerr << "vgyro align: --reference: no IMU named '" << a.reference << "' in " << a.array_path << "\n";
    return kExitUsage;
  }
  AlignmentOptions opt;
  opt.min_rate = a.min_rate;
  opt.fit_scale = a.fit_scale;
  auto al = AlignImus(rec->samples, imus, ref, opt);
  if (!al.ok()) return ReportError(al.status());
  // The estimated body_from_chip of IMU i is C_ref' C_i relative to the reference's stated mounting:
  // chip_from_body_i = C_i,ref * chip_from_body_ref.
  const Eigen::Matrix3d C_ref = geo->imus()[static_cast<size_t>(ref)].chip_from_body;
  std::vector<ImuMounting> est = geo->imus();
  std::ostringstream rep;
  rep.precision(4);
  rep << "vgyro align: " << a.input << ": " << (*al)[0].epochs_used << " epochs, reference "
      << geo->imus()[static_cast<size_t>(ref)].name << "\n";
  for (size_t i = 0; i < est.size(); ++i) {
    const ImuAlignment& r = (*al)[i];
    est[i].chip_from_body = r.chip_from_reference * C_ref;
    const double diff = RotationAngleDeg(geo->imus()[i].chip_from_body, est[i].chip_from_body);
    double perm_angle = 0.0;
    const std::string axes = NearestAxes(est[i].chip_from_body, &perm_angle);
    rep << "  " << est[i].name << ": axes " << axes << " (" << std::fixed << perm_angle << " deg from them), " << diff
        << " deg from the array file's mounting; SE "
        << r.angle_se_deg.transpose() << " deg (about the reference axes; white-residual assumption)";
    if (a.fit_scale && static_cast<int>(i) != ref) {
      rep << "; scale " << r.scale.transpose() << " +- " << r.scale_se.transpose() << ", non-orthogonality (xy xz yz) "
          << r.nonorthogonality_deg.transpose() << " deg";
    }
    rep << std::defaultfloat << "\n";
  }
  std::cerr << rep.str();
  // The array file with the estimated mountings (the free gyros, if any, are kept as they are).
  Eigen::MatrixXd H = geo->H();
  for (const ImuMounting& mnt : est) {
    for (int ax = 0; ax < 3; ++ax) H.row(mnt.rows[ax]) = mnt.chip_from_body.row(ax);
  }
  auto g2 = ArrayGeometry::Create(geo->gyro_names(), H, est);
  if (!g2.ok()) return ReportError(g2.status());
  const std::string text = ArrayGeometryToJson(*g2);
  if (a.out.empty()) return kExitOk;
  // "-": stdout, checked; a file: temporary file in its folder, checked writes, rename (atomic_file.h).
  Status s = WriteTextFile(a.out, text);
  if (!s.ok()) return ReportError(s);
  return kExitOk;
}

}  // namespace

StatusOr<std::string> VirtualImuDemoSection(std::uint64_t seed) {
  const int n_imu = 4, m = 12;
  const double T = 0.01;
  NormalRng rng(seed);
  Eigen::MatrixXd H(m, 3), R = Eigen::MatrixXd::Zero(m, m), Q = Eigen::MatrixXd::Zero(m, m);
  for (int i = 0; i < n_imu; ++i) {
    Eigen::Quaterniond q(rng.Normal(), rng.Normal(), rng.Normal(), rng.Normal());
    H.middleRows(3 * i, 3) = q.normalized().toRotationMatrix();
  }
  for (int a = 0; a < m; ++a) {
    for (int b = 0; b < m; ++b) {
      const double s = (1.0 + 0.3 * (a % 5)) * (1.0 + 0.3 * (b % 5));
      R(a, b) = (a == b ? 1.0 : (a / 3 == b / 3 ? 0.2 : 0.0)) * 1e-6 * std::sqrt(s);
      Q(a, b) = (a == b ? 1.0 : (a / 3 == b / 3 ? 0.6 : 0.1)) * 1e-5 * s;
    }
  }
  VGYRO_ASSIGN_OR_RETURN(ArrayNoiseModel model, ArrayNoiseModel::Create(T, R, Q));
  const Eigen::Index N = 1000000, L = 10000;
  SimulatorOptions so;
  so.seed = seed;
  so.sampling = RandomWalkSampling::kPoint;
  VGYRO_ASSIGN_OR_RETURN(ArraySimulator sim, ArraySimulator::Create(model, so));
  Eigen::MatrixXd y(m, N);
  sim.Generate(y);
  const Eigen::VectorXd t = Eigen::VectorXd::LinSpaced(N, 0.0, static_cast<double>(N - 1) * T);
  std::vector<TableRow> rows;
  for (FuserKind k : {FuserKind::kAverage, FuserKind::kOlc, FuserKind::kKalman}) {
    FuserOptions fo;
    fo.kind = k;
    fo.kalman_steady_state = true;
    VGYRO_ASSIGN_OR_RETURN(std::unique_ptr<ImuFuser> f, MakeImuFuser(fo, model, H));
    ImuFuseBatch out;
    VGYRO_RETURN_IF_ERROR(f->UpdateBatch(t, y, &out));
    const Eigen::Index nb = (N - 1) / L;
    Eigen::Vector3d var = Eigen::Vector3d::Zero();
    for (Eigen::Index i = 0; i < nb; ++i) {
      var += (out.rate_rad_s.col((i + 1) * L) - out.rate_rad_s.col(i * L)).array().square().matrix();
    }
    // E[D^2] = L T Q_out + 2 R_out / T per axis: remove the white part with the predicted R_out (exact for
    // the static fusers, the Nyquist level for the Kalman filter; it is ~20 % of E[D^2] here).
    var /= static_cast<double>(nb);
    var -= 2.0 * f->Predicted().arw_psd_rad2_per_s.diagonal() / T;
    var /= static_cast<double>(L) * T;
    const Eigen::Vector3d pred = f->Predicted().rrw_psd_rad2_per_s3.diagonal();
    TableRow row{FuserKindName(k)};
    for (int a = 0; a < 3; ++a) {
      row.push_back(FormatNumber("%.3f", PsdToRrwDegPerHPerSqrtH(pred(a))) + " / " +
                    FormatNumber("%.3f", PsdToRrwDegPerHPerSqrtH(var(a))));
    }
    rows.push_back(row);
  }
  std::ostringstream os;
  os << "Virtual IMU: 4 randomly mounted 3-axis IMUs (m = 12, correlated drift inside each chip), " << N
     << " epochs at 100 Hz. RRW per body axis, predicted / measured (lag " << L * T
     << " s differences, ~" << FormatNumber("%.0f", 50.0 * std::sqrt(2.0 / static_cast<double>((N - 1) / L)))
     << " % SE), deg/h/sqrt(h):\n"
     << AlignTable({"fuser", "x", "y", "z"}, rows);
  return os.str();
}

void RegisterAlign(CLI::App& app, int* result) {
  auto args = std::make_shared<AlignArgs>();
  CLI::App* cmd = app.add_subcommand(
      "align",
      "Mounting of each 3-axis IMU relative to a reference IMU from a record with rotations (Wahba / Procrustes "
      "on the rates), with standard errors; optionally scale factors and non-orthogonality. Prints how far each "
      "estimate is from the array file's mounting and writes the array file with the estimated mountings.");
  cmd->add_option("input", args->input, "record with rotations (CSV or binary, optionally .gz)")->required();
  cmd->add_option("--array", args->array_path, "vgyro-array JSON naming the IMUs' columns (and nominal mountings)")
      ->required();
  cmd->add_option("--reference", args->reference, "name of the reference IMU (default: the first)");
  cmd->add_option("-o,--output", args->out, "array file with the estimated mountings ('-' = stdout)");
  cmd->add_option("--sample-rate", args->sample_rate_hz, "Hz, for records without a time column (not used by the fit)")
      ->capture_default_str();
  cmd->add_option("--rate-unit", args->rate_unit, "rad/s, deg/s or deg/h (rotations do not depend on it)")
      ->capture_default_str();
  cmd->add_option("--min-rate", args->min_rate, "use epochs where the reference rate norm exceeds this (record units)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--scale", args->fit_scale, "also fit a general 3 x 3 map: scale factors and non-orthogonality");
  cmd->callback([args, result]() { *result = RunAlign(*args); });
}

}  // namespace vgyro::tools
