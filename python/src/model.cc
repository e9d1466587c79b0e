// python/src/model.cc: vgyro.Model (ArrayNoiseModel + model_io + theory) and vgyro.simulate.
#include <cmath>

#include "common.h"
#include "model_py.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"
#include "vgyro/models/theory.h"

namespace vgyro::python {
namespace {

Eigen::MatrixXd SquareMatrix(const py::handle& obj, const char* what) {
  CArray a = CArray::ensure(obj);
  if (!a) {
    PyErr_Clear();
    throw py::type_error(std::string(what) + ": expected a numeric g x g array");
  }
  if (a.ndim() != 2 || a.shape(0) != a.shape(1)) {
    throw py::value_error(std::string(what) + ": expected a square g x g array, got ndim " + std::to_string(a.ndim()) +
                          (a.ndim() >= 1 ? " and shape[0] " + std::to_string(a.shape(0)) : std::string()));
  }
  // Row-major Python data into the column-major library matrix.
  return Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      a.data(), a.shape(0), a.shape(1));
}

py::dict TermsDict(const ExtraNoiseTerms& t) {
  py::dict d;
  d["quantization_rad"] = t.quantization_rad;
  d["bias_instability_rad_s"] = t.bias_instability_rad_s;
  d["gauss_markov_sigma_rad_s"] = t.gauss_markov_sigma_rad_s;
  d["gauss_markov_tau_s"] = t.gauss_markov_tau_s;
  return d;
}

std::vector<double> TauList(const py::handle& tau_s) {
  CArray a = CArray::ensure(tau_s);
  if (!a) {
    PyErr_Clear();
    throw py::type_error("tau_s: expected numbers (s)");
  }
  std::vector<double> out(a.data(), a.data() + a.size());
  for (double t : out) {
    if (!(t > 0) || !std::isfinite(t)) throw py::value_error("tau_s: every tau must be finite and > 0 s");
  }
  return out;
}

}  // namespace

py::dict FitInfoDict(const ModelFitInfo& f) {
  py::dict d;
  d["method"] = f.method;
  d["estimator"] = f.estimator;
  d["scales_m"] = f.scales_m;
  d["iterations"] = f.iterations;
  d["termination"] = f.termination;
  d["cost"] = f.cost;
  d["chi2_per_dof"] = f.chi2_per_dof;
  d["stderr_by_param"] = f.stderr_by_param;
  d["notes"] = f.notes;
  return d;
}

void BindModel(py::module_& m) {
  py::class_<ArrayNoiseModel>(m, "Model", R"doc(
The noise model of an array of g gyros on one axis (MATH.md §1):
    y_k = w_k 1 + b_k + v_k,  b_{k+1} = b_k + u_k,  v_k ~ N(0, R/T),  u_k ~ N(0, Q T)
R_rad2_per_s: g x g two-sided PSD of the white rate noise (angle random walk), rad^2/s.
Q_rad2_per_s3: g x g PSD of the rate random walk (drift), rad^2/s^3. T = sample_period_s, s.

Model(sample_period_s, R_rad2_per_s, Q_rad2_per_s3, names=None, allow_non_psd=False) validates as the
C++ ArrayNoiseModel::Create does: T finite > 0; R, Q square g x g, finite, symmetric (relative 1e-9),
positive semidefinite (unless allow_non_psd); names of size g (default g0..g{g-1}).
Raises vgyro.InvalidArgumentError or vgyro.FailedPreconditionError (not PSD).
)doc")
      .def(py::init([](double T, const py::object& R, const py::object& Q, std::vector<std::string> names,
                       bool allow_non_psd) {
             Eigen::MatrixXd r = SquareMatrix(R, "R_rad2_per_s"), q = SquareMatrix(Q, "Q_rad2_per_s3");
             return ValueOrThrow(allow_non_psd ? ArrayNoiseModel::CreateUnchecked(T, r, q, std::move(names))
                                               : ArrayNoiseModel::Create(T, r, q, std::move(names)));
           }),
           py::arg("sample_period_s"), py::arg("R_rad2_per_s"), py::arg("Q_rad2_per_s3"),
           py::arg("names") = std::vector<std::string>{}, py::arg("allow_non_psd") = false)
      .def_static(
          "from_per_sample",
          [](double T, const py::object& Rd, const py::object& Qd, std::vector<std::string> names) {
            return ValueOrThrow(ArrayNoiseModel::FromPerSample(T, SquareMatrix(Rd, "R_d_rad2_per_s2"),
                                                               SquareMatrix(Qd, "Q_d_rad2_per_s2"), std::move(names)));
          },
          py::arg("sample_period_s"), py::arg("R_d_rad2_per_s2"), py::arg("Q_d_rad2_per_s2"),
          py::arg("names") = std::vector<std::string>{},
          "From per-sample variances R_d = R/T and Q_d = Q T, both (rad/s)^2.")
      .def_static(
          "load",
          [](const std::string& path, bool allow_non_psd) {
            ModelReadOptions o;
            o.allow_non_psd = allow_non_psd;
            return ValueOrThrow(LoadModel(path, o));
          },
          py::arg("path"), py::arg("allow_non_psd") = false,
          "Reads a `vgyro-model` JSON file (validated as in C++; errors name the file and key).")
      .def_static(
          "from_json",
          [](const std::string& text, const std::string& source, bool allow_non_psd) {
            ModelReadOptions o;
            o.allow_non_psd = allow_non_psd;
            return ValueOrThrow(ModelFromJson(text, source, o));
          },
          py::arg("text"), py::arg("source") = "<model>", py::arg("allow_non_psd") = false,
          "Parses `vgyro-model` JSON text; `source` names it in error messages.")
      .def_static("reference_six_gyro", &ReferenceSixGyroModel,
                  "The 6-gyro reference array of MATH.md §8 (T = 1 s, R diagonal, full Q), names g0..g5.")
      .def(
          "save", [](const ArrayNoiseModel& self, const std::string& path) { ThrowIfError(SaveModel(self, path)); },
          py::arg("path"), "Writes the `vgyro-model` JSON file (replaced atomically).")
      .def("to_json", &ModelToJson, "The `vgyro-model` JSON text.")
      .def_property_readonly("num_gyros", &ArrayNoiseModel::num_gyros)
      .def_property_readonly("sample_period_s", &ArrayNoiseModel::sample_period_s, "T, s")
      .def_property_readonly("names", &ArrayNoiseModel::gyro_names, "gyro names, in matrix order")
      .def_property_readonly("R_rad2_per_s", [](const ArrayNoiseModel& s) { return ToArray(s.R_rad2_per_s()); },
                             "g x g white-noise (ARW) PSD, rad^2/s (a copy)")
      .def_property_readonly("Q_rad2_per_s3", [](const ArrayNoiseModel& s) { return ToArray(s.Q_rad2_per_s3()); },
                             "g x g rate-random-walk PSD, rad^2/s^3 (a copy)")
      .def_property_readonly("R_d_rad2_per_s2", [](const ArrayNoiseModel& s) { return ToArray(s.R_per_sample()); },
                             "per-sample white-noise covariance R/T, (rad/s)^2")
      .def_property_readonly("Q_d_rad2_per_s2", [](const ArrayNoiseModel& s) { return ToArray(s.Q_per_sample()); },
                             "per-sample random-walk increment covariance Q T, (rad/s)^2")
      .def_property_readonly("is_psd", &ArrayNoiseModel::is_psd)
      .def_property_readonly("fit", [](const ArrayNoiseModel& s) { return FitInfoDict(s.fit_info()); },
                             "how the model was obtained (method, estimator, scales, termination, standard errors by "
                             "parameter name, notes); method '' when not fitted")
      .def_property_readonly(
          "extra_terms",
          [](const ArrayNoiseModel& s) {
            py::list l;
            for (const auto& t : s.extra_terms()) l.append(TermsDict(t));
            return l;
          },
          "extra per-gyro terms (quantization_rad, bias_instability_rad_s, gauss_markov_sigma_rad_s, "
          "gauss_markov_tau_s), empty when absent")
      .def(
          "drift_bound_rad2_per_s3", [](const ArrayNoiseModel& s) { return ValueOrThrow(s.DriftBound()); },
          "1/(1'Q^-1 1): the OLC virtual gyro's drift PSD, rad^2/s^3 (FailedPreconditionError when singular)")
      .def(
          "arw_bound_rad2_per_s", [](const ArrayNoiseModel& s) { return ValueOrThrow(s.ArwBound()); },
          "1/(1'R^-1 1): the best white-noise PSD of any combination, rad^2/s")
      .def(
          "subset", [](const ArrayNoiseModel& s, const std::vector<int>& idx) { return ValueOrThrow(s.Subset(idx)); },
          py::arg("indices"), "The sub-model of the given gyro indices, in that order.")
      .def(
          "allan_covariance_rad2_per_s2",
          [](const ArrayNoiseModel& s, const py::object& tau_s, bool point_sampled, bool extra) {
            const std::vector<double> taus = TauList(tau_s);
            const py::ssize_t g = s.num_gyros();
            py::array_t<double> out({static_cast<py::ssize_t>(taus.size()), g, g});
            auto o = out.mutable_unchecked<3>();
            TheoryOptions to;
            to.point_sampled_random_walk = point_sampled;
            to.include_extra_terms = extra;
            for (size_t k = 0; k < taus.size(); ++k) {
              const Eigen::MatrixXd ac = TheoreticalAllanCovariance(s, taus[k] / s.sample_period_s(), to);
              for (py::ssize_t i = 0; i < g; ++i)
                for (py::ssize_t j = 0; j < g; ++j) o(k, i, j) = ac(i, j);
            }
            return out;
          },
          py::arg("tau_s"), py::arg("point_sampled_random_walk") = false, py::arg("include_extra_terms") = true,
          "Predicted Allan covariance E[AC(tau)] = R/tau + Q tau/3 (+ extra terms), K x g x g, (rad/s)^2, "
          "for each tau in tau_s (s).")
      .def(
          "adev_rad_s",
          [](const ArrayNoiseModel& s, const py::object& tau_s) {
            const std::vector<double> taus = TauList(tau_s);
            const py::ssize_t g = s.num_gyros();
            py::array_t<double> out({static_cast<py::ssize_t>(taus.size()), g});
            auto o = out.mutable_unchecked<2>();
            for (size_t k = 0; k < taus.size(); ++k) {
              const Eigen::MatrixXd ac = TheoreticalAllanCovariance(s, taus[k] / s.sample_period_s());
              for (py::ssize_t i = 0; i < g; ++i) o(k, i) = std::sqrt(ac(i, i));
            }
            return out;
          },
          py::arg("tau_s"), "Predicted Allan deviation of each gyro, K x g, rad/s, at tau_s (s).")
      .def(
          "virtual_adev_rad_s",
          [](const ArrayNoiseModel& s, const py::object& weights, const py::object& tau_s) {
            CArray w = ViewVector(weights, "weights", s.num_gyros());
            const Eigen::VectorXd c = Eigen::Map<const Eigen::VectorXd>(w.data(), w.shape(0));
            const std::vector<double> taus = TauList(tau_s);
            std::vector<double> out;
            for (double t : taus) out.push_back(std::sqrt(TheoreticalVirtualAllanVariance(s, c, t / s.sample_period_s())));
            return ToArray(out);
          },
          py::arg("weights"), py::arg("tau_s"),
          "Predicted Allan deviation (rad/s) of the virtual gyro c'y with the given weights, at tau_s (s).")
      .def("__repr__", [](const ArrayNoiseModel& s) {
        return "<vgyro.Model g=" + std::to_string(s.num_gyros()) + " T=" + std::to_string(s.sample_period_s()) +
               " s" + (s.fit_info().empty() ? "" : " fit=" + s.fit_info().method) + (s.is_psd() ? "" : " NOT PSD") + ">";
      });

  m.def(
      "simulate",
      [](const ArrayNoiseModel& model, std::int64_t n, std::uint64_t seed, const std::string& rate,
         const std::string& sampling, bool return_true_rate) -> py::object {
        if (n < 1) throw py::value_error("n: the number of epochs must be >= 1 (got " + std::to_string(n) + ")");
        SimulatorOptions so;
        so.seed = seed;
        so.profile = ValueOrThrow(RateProfile::Parse(rate));
        if (sampling == "interval-average") {
          so.sampling = RandomWalkSampling::kIntervalAverage;
        } else if (sampling == "point") {
          so.sampling = RandomWalkSampling::kPoint;
        } else {
          throw py::value_error("sampling: expected 'interval-average' or 'point', got '" + sampling + "'");
        }
        ArraySimulator sim = ValueOrThrow(ArraySimulator::Create(model, so));
        py::array_t<double> out = NewRecordArray(n, model.num_gyros());
        Eigen::VectorXd truth;
        {
          py::gil_scoped_release release;
          Eigen::Map<Eigen::MatrixXd> y(out.mutable_data(), model.num_gyros(), n);
          sim.Generate(y, return_true_rate ? &truth : nullptr);
        }
        if (return_true_rate) return py::make_tuple(out, ToArray(truth));
        return std::move(out);
      },
      py::arg("model"), py::arg("n"), py::arg("seed") = 1, py::arg("rate") = "zero",
      py::arg("sampling") = "interval-average", py::arg("return_true_rate") = false,
      R"doc(
Simulates n epochs of the array (models/simulator.h): correlated white noise (full R), correlated rate
random walk (full Q, starting at 0), the model's extra terms, plus the true rate profile `rate`
("zero", "const:W", "sin:AMP:FREQ_HZ", "steps:SIZE:PERIOD_S"; rad/s, Hz, s).
Returns an n x g float64 array of rates in rad/s (and the n true rates, rad/s, if return_true_rate).
Deterministic for a seed; the same numbers as `vgyro simulate --seed` and `vgyro demo --seed`.
sampling: "interval-average" (each sample averages the random walk over its interval, the default) or "point".
)doc");
}

}  // namespace vgyro::python
