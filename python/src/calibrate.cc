// python/src/calibrate.cc: vgyro.calibrate -> vgyro.Calibration (calib/calibrate.h, as `vgyro calibrate`).
#include <cmath>
#include <limits>
#include <optional>

#include "calibration_summary.h"
#include "common.h"
#include "model_py.h"
#include "vgyro/calib/calibrate.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro::python {
namespace {

// Standard errors of the model's R or Q entries from the fit block ("R_rad2_per_s[i][j]"), NaN where none.
Eigen::MatrixXd StderrMatrix(const ArrayNoiseModel& model, const char* name) {
  const int g = model.num_gyros();
  Eigen::MatrixXd se = Eigen::MatrixXd::Constant(g, g, std::numeric_limits<double>::quiet_NaN());
  const auto& map = model.fit_info().stderr_by_param;
  for (int i = 0; i < g; ++i) {
    for (int j = i; j < g; ++j) {
      auto it = map.find(std::string(name) + "[" + std::to_string(i) + "][" + std::to_string(j) + "]");
      if (it != map.end()) se(i, j) = se(j, i) = it->second;
    }
  }
  return se;
}

py::dict SummaryDict(const FitSummary& s) {
  py::dict d;
  d["method"] = s.method;
  d["termination"] = FitTerminationName(s.termination);
  d["message"] = s.message;
  d["reweightings"] = s.reweightings;
  d["solver_iterations"] = s.solver_iterations;
  d["initial_cost"] = s.initial_cost;
  d["final_cost"] = s.final_cost;
  d["chi2"] = s.chi2;
  d["num_residuals"] = s.num_residuals;
  d["num_parameters"] = s.num_parameters;
  d["chi2_per_dof"] = s.chi2_per_dof;
  d["last_relative_change"] = s.last_relative_change;
  d["fit_time_s"] = s.fit_time_s;
  d["q_is_psd"] = s.q_is_psd;
  d["usable"] = s.IsSolutionUsable();
  d["brief_report"] = s.BriefReport();
  return d;
}

py::list GyrosList(const std::vector<GyroCalibration>& gyros) {
  py::list l;
  for (const auto& g : gyros) {
    py::dict d;
    d["name"] = g.name;
    d["arw_deg_per_sqrt_h"] = g.arw_deg_per_sqrt_h;
    d["arw_stderr_deg_per_sqrt_h"] = g.arw_stderr_deg_per_sqrt_h;
    d["rrw_deg_per_h_per_sqrt_h"] = g.rrw_deg_per_h_per_sqrt_h;
    d["rrw_deg_per_h_sqrt_h"] = g.rrw_deg_per_h_per_sqrt_h;  // the first spelling, kept
    d["rrw_stderr_deg_per_h_per_sqrt_h"] = g.rrw_stderr_deg_per_h_per_sqrt_h;
    d["rrw_stderr_deg_per_h_sqrt_h"] = g.rrw_stderr_deg_per_h_per_sqrt_h;  // the first spelling, kept
    d["q_identified"] = g.q_identified;
    d["rrw_upper_bound_deg_per_h_per_sqrt_h"] = g.rrw_upper_bound_deg_per_h_per_sqrt_h;
    d["rrw_upper_bound_deg_per_h_sqrt_h"] = g.rrw_upper_bound_deg_per_h_per_sqrt_h;  // the first spelling, kept
    l.append(d);
  }
  return l;
}

CalibrationResult Calibrate(const py::object& rates, double T, const std::string& method,
                            const std::optional<std::string>& estimator, const std::string& taus, bool full_r,
                            bool extra_terms, bool exact_weights, bool exact_kernels, bool require_identified_q,
                            int max_reweightings, double reweight_tolerance, bool compute_standard_errors,
                            bool lift_unresolved, bool shrink_correlations, const std::string& input,
                            std::vector<std::string> names) {
  RecordView v = ViewRecord(rates, input == "angle" ? "angles_rad" : "rates_rad_s");
  CalibrationOptions opt;
  opt.method = ValueOrThrow(ParseCalibrationMethod(method));
  if (estimator) opt.estimator = ValueOrThrow(ParseAllanEstimator(*estimator));
  opt.taus = taus;
  opt.joint.full_r = full_r;
  opt.joint.extra_terms = extra_terms;
  opt.joint.max_reweightings = max_reweightings;
  opt.joint.reweight_tolerance = reweight_tolerance;
  opt.joint.compute_standard_errors = compute_standard_errors;
  opt.joint.lift_unresolved = lift_unresolved;
  opt.joint.shrink_correlations = shrink_correlations;
  opt.paper.exact_weights = exact_weights;
  opt.paper.exact_kernels = exact_kernels;
  opt.joint.paper = opt.paper;
  opt.require_identified_q = require_identified_q;
  ThrowIfError(opt.Validate());
  GyroRecord rec;
  rec.kind = ValueOrThrow(ParseInputKind(input));
  rec.sample_period_s = T;
  if (names.empty()) {
    names = DefaultGyroNames(v.num_gyros);
  }
  rec.gyro_names = std::move(names);
  StatusOr<CalibrationResult> r = Status(StatusCode::kInternal, "not run");
  {
    py::gil_scoped_release release;
    rec.samples = v.Matrix();  // the library's GyroRecord owns its samples: one copy
    r = CalibrateRecord(rec, opt);
  }
  return ValueOrThrow(std::move(r));
}

}  // namespace

void BindCalibrate(py::module_& m) {
  py::class_<CalibrationResult>(m, "Calibration", R"doc(
The result of vgyro.calibrate (the same as `vgyro calibrate`):
  model               vgyro.Model with R, Q and its fit block (save it with model.save(path))
  R_rad2_per_s, Q_rad2_per_s3              g x g fitted PSDs (rad^2/s, rad^2/s^3)
  R_stderr_rad2_per_s, Q_stderr_rad2_per_s3  their standard errors (NaN where the fit gives none)
  gyros               per gyro: ARW [deg/sqrt(h)] and RRW [deg/h/sqrt(h)] with standard errors, whether Q is
                      identified and, if not, its 2-sigma upper bound
  olc_drift_rad2_per_s3, olc_drift_stderr_rad2_per_s3, olc_weights   OLC virtual gyro (when available);
                      the drift 1/(1'Q^-1 1) of the fitted Q: the in-sample minimum, biased low
  olc_drift_predicted_rad2_per_s3, olc_drift_predicted_stderr_rad2_per_s3   the drift the OLC weights will
                      have under the true Q, and its standard error (0 when unknown)
  summary             fit summary (termination, chi2, chi2_per_dof, usable, brief_report, ...)
  notes               findings for the user (identifiability, PSD projection, ...): read them
  report()            the text `vgyro calibrate` prints
)doc")
      .def_property_readonly("model", [](const CalibrationResult& r) { return r.model; })
      .def_property_readonly("R_rad2_per_s", [](const CalibrationResult& r) { return ToArray(r.model.R_rad2_per_s()); })
      .def_property_readonly("Q_rad2_per_s3", [](const CalibrationResult& r) { return ToArray(r.model.Q_rad2_per_s3()); })
      .def_property_readonly("R_stderr_rad2_per_s",
                             [](const CalibrationResult& r) { return ToArray(StderrMatrix(r.model, "R_rad2_per_s")); })
      .def_property_readonly("Q_stderr_rad2_per_s3",
                             [](const CalibrationResult& r) { return ToArray(StderrMatrix(r.model, "Q_rad2_per_s3")); })
      .def_property_readonly("gyros", [](const CalibrationResult& r) { return GyrosList(r.gyros); })
      .def_property_readonly("olc_available", [](const CalibrationResult& r) { return r.olc_available; })
      .def_property_readonly("olc_drift_rad2_per_s3", [](const CalibrationResult& r) { return r.olc_drift_rad2_per_s3; })
      .def_property_readonly("olc_drift_stderr_rad2_per_s3",
                             [](const CalibrationResult& r) { return r.olc_drift_stderr_rad2_per_s3; })
      .def_property_readonly("olc_drift_predicted_rad2_per_s3",
                             [](const CalibrationResult& r) { return r.olc_drift_predicted_rad2_per_s3; })
      .def_property_readonly("olc_drift_predicted_stderr_rad2_per_s3",
                             [](const CalibrationResult& r) { return r.olc_drift_predicted_stderr_rad2_per_s3; })
      .def_property_readonly("olc_weights", [](const CalibrationResult& r) { return ToArray(r.olc_weights); })
      .def_property_readonly("summary", [](const CalibrationResult& r) { return SummaryDict(r.summary); })
      .def_property_readonly("notes", [](const CalibrationResult& r) { return r.notes; })
      .def_property_readonly("fit", [](const CalibrationResult& r) { return FitInfoDict(r.model.fit_info()); },
                             "the model file's fit block (as Model.fit)")
      .def("report", &tools::FormatCalibrationSummary, "per gyro ARW and RRW with standard errors, OLC drift, fit, notes")
      .def("__repr__", [](const CalibrationResult& r) {
        return "<vgyro.Calibration " + r.summary.method + ", " + std::to_string(r.model.num_gyros()) + " gyros, " +
               r.summary.BriefReport() + ">";
      });

  m.def("calibrate", &Calibrate, py::arg("rates_rad_s"), py::arg("sample_period_s"), py::arg("method") = "joint",
        py::arg("estimator") = py::none(), py::arg("taus") = "octave", py::arg("full_r") = false,
        py::arg("extra_terms") = false, py::arg("exact_weights") = false, py::arg("exact_kernels") = false,
        py::arg("require_identified_q") = true, py::arg("max_reweightings") = 20,
        py::arg("reweight_tolerance") = 1e-4, py::arg("compute_standard_errors") = true,
        py::arg("lift_unresolved") = true, py::arg("shrink_correlations") = true, py::arg("input") = "rate",
        py::arg("names") = std::vector<std::string>{},
        R"doc(
Fits the array noise model (R and Q, full g x g) to a record, as `vgyro calibrate` does.

rates_rad_s: N x g array, rad/s (input="angle": integrated rate, rad). sample_period_s: T, s.
method: "joint" (one whitened, reweighted fit of all Allan covariances, Q PSD by construction, standard
  errors) or "paper" (the paper's Algorithms 1-2, Q may be indefinite: model.is_psd says so).
estimator: "overlapping" | "nonoverlapping" | None (the method's default: overlapping for joint,
  non-overlapping for paper). taus: scale spec ("octave", "decade", "K/decade", "m1,m2,...").
full_r: full white-noise matrix (default diagonal); extra_terms: also fit quantization and bias
  instability; exact_weights / exact_kernels: the paper mode's options (PaperOptions);
require_identified_q: refuse (vgyro.OutOfRangeError) when no gyro's rate random walk is identified;
max_reweightings, reweight_tolerance, compute_standard_errors, lift_unresolved, shrink_correlations:
  JointFitOptions (docs/calibration.md).
Returns a vgyro.Calibration. Runs with the GIL released.
)doc");
}

}  // namespace vgyro::python
