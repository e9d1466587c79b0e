// python/src/allan.cc: vgyro.allan -> vgyro.AllanResult (calib/allan.h; the statistics of `vgyro allan`).
#include <cmath>
#include <memory>

#include "common.h"
#include "vgyro/allan/allan.h"
#include "vgyro/allan/allan_types.h"
#include "vgyro/core/gyro_names.h"

namespace vgyro::python {
namespace {

struct AllanResultPy {
  AllanCovarianceSet set;
  AllanDeviationBounds bounds;
  std::string input;
};

// Cluster sizes from `taus`: a MakeScales spec string, or a sequence of tau values in seconds (each an
// integer multiple of T to 1e-9 relative).
std::vector<std::int64_t> ScalesFromTaus(const py::object& taus, std::int64_t n, double T, AllanEstimator est) {
  if (py::isinstance<py::str>(taus)) return ValueOrThrow(MakeScales(taus.cast<std::string>(), n, est));
  if (!(T > 0) || !std::isfinite(T)) throw py::value_error("sample_period_s must be finite and > 0 s");
  CArray t = ViewVector(taus, "taus");
  std::vector<std::int64_t> m;
  for (py::ssize_t k = 0; k < t.shape(0); ++k) {
    const double r = t.data()[k] / T;
    const double mk = std::round(r);
    if (!std::isfinite(r) || mk < 1 || std::abs(r - mk) > 1e-9 * mk) {
      throw py::value_error("taus: " + std::to_string(t.data()[k]) + " s is not a positive integer multiple of "
                            "sample_period_s = " + std::to_string(T) + " s");
    }
    m.push_back(static_cast<std::int64_t>(mk));
  }
  if (m.empty()) throw py::value_error("taus: no scale given");
  std::string spec;
  for (auto x : m) spec += (spec.empty() ? "" : ",") + std::to_string(x);
  return ValueOrThrow(MakeScales(spec, n, est));  // sorts, removes duplicates, checks N >= 2m
}

AllanResultPy Allan(const py::object& rates, double T, const std::string& estimator, const py::object& taus,
                    bool covariance, const std::string& input, std::vector<std::string> names) {
  RecordView v = ViewRecord(rates, input == "angle" ? "angles_rad" : "rates_rad_s");
  const AllanEstimator est = ValueOrThrow(ParseAllanEstimator(estimator));
  const InputKind kind = ValueOrThrow(ParseInputKind(input));
  if (!names.empty() && static_cast<Eigen::Index>(names.size()) != v.num_gyros) {
    throw py::value_error("names: " + std::to_string(names.size()) + " names for " + std::to_string(v.num_gyros) +
                          " gyro columns");
  }
  const std::int64_t n = kind == InputKind::kAngle ? v.num_epochs - 1 : v.num_epochs;
  const std::vector<std::int64_t> m = ScalesFromTaus(taus, n, T, est);
  auto out = std::make_unique<AllanResultPy>();
  out->input = input;
  Status st;
  {
    py::gil_scoped_release release;
    StatusOr<AllanCovarianceSet> s = ComputeAllanCovariance(v.Matrix(), T, kind, est, m, covariance);
    if (s.ok()) {
      out->set = std::move(s).value();
      StatusOr<AllanDeviationBounds> b = AllanConfidenceBounds(out->set);
      if (b.ok()) out->bounds = std::move(b).value(); else st = b.status();
    } else {
      st = s.status();
    }
  }
  ThrowIfError(st);
  if (names.empty()) {
    names = DefaultGyroNames(v.num_gyros);
  }
  out->set.gyro_names = std::move(names);
  return std::move(*out);
}

}  // namespace

void BindAllan(py::module_& m) {
  py::class_<AllanResultPy>(m, "AllanResult", R"doc(
Allan statistics of an array record (vgyro.allan). K scales (rows) x g gyros (columns):
  m, tau_s             cluster sizes (samples) and tau = m T (s), length K
  count                number of terms in each estimate (M - 1 non-overlapping, N - 2m + 1 overlapping)
  avar_rad2_per_s2     Allan variance, K x g, (rad/s)^2 (in the input's unit squared)
  adev_rad_s           Allan deviation, K x g, rad/s
  adev_lo_rad_s, adev_hi_rad_s   68.3 % chi-square bounds of the deviation (edf degrees of freedom), K x g
  edf                  equivalent degrees of freedom 2 E[AV]^2 / Var(AV), K x g
  avar_sigma_rad2_per_s2  model standard deviation of each AV estimate, K x g
  acov_rad2_per_s2     with covariance=True: the signed Allan covariances, K x g x g ((rad/s)^2); else None
The bounds and edf come from the estimator's exact covariance under a per-gyro white + random-walk fit
of the curve (as `vgyro allan`). `avar` and `adev` are the same arrays as avar_rad2_per_s2 and adev_rad_s.
)doc")
      .def_property_readonly("estimator", [](const AllanResultPy& r) { return AllanEstimatorName(r.set.estimator); })
      .def_property_readonly("sample_period_s", [](const AllanResultPy& r) { return r.set.sample_period_s; })
      .def_property_readonly("num_samples", [](const AllanResultPy& r) { return r.set.num_samples; },
                             "N rate samples used")
      .def_property_readonly("names", [](const AllanResultPy& r) { return r.set.gyro_names; })
      .def_property_readonly("m", [](const AllanResultPy& r) { return ToArray(r.set.m); }, "cluster sizes (samples)")
      .def_property_readonly("tau_s",
                             [](const AllanResultPy& r) {
                               std::vector<double> t;
                               for (size_t k = 0; k < r.set.num_scales(); ++k) t.push_back(r.set.tau_s(k));
                               return ToArray(t);
                             },
                             "tau = m T, s")
      .def_property_readonly("count", [](const AllanResultPy& r) { return ToArray(r.set.count); })
      .def_property_readonly("avar_rad2_per_s2",
                             [](const AllanResultPy& r) {
                               Eigen::MatrixXd av(r.set.num_scales(), r.set.num_gyros());
                               for (size_t k = 0; k < r.set.num_scales(); ++k)
                                 av.row(static_cast<Eigen::Index>(k)) = r.set.ac[k].diagonal().transpose();
                               return ToArray(av);
                             })
      .def_property_readonly("adev_rad_s", [](const AllanResultPy& r) { return ToArray(r.bounds.adev); })
      .def_property_readonly("adev_lo_rad_s", [](const AllanResultPy& r) { return ToArray(r.bounds.adev_lo); })
      .def_property_readonly("adev_hi_rad_s", [](const AllanResultPy& r) { return ToArray(r.bounds.adev_hi); })
      .def_property_readonly("edf", [](const AllanResultPy& r) { return ToArray(r.bounds.edf); })
      .def_property_readonly("avar_sigma_rad2_per_s2", [](const AllanResultPy& r) { return ToArray(r.bounds.av_sigma); })
      .def_property_readonly(
          "acov_rad2_per_s2",
          [](const AllanResultPy& r) -> py::object {
            if (r.set.diagonal_only) return py::none();
            const py::ssize_t g = r.set.num_gyros();
            py::array_t<double> out({static_cast<py::ssize_t>(r.set.num_scales()), g, g});
            auto o = out.mutable_unchecked<3>();
            for (size_t k = 0; k < r.set.num_scales(); ++k)
              for (py::ssize_t i = 0; i < g; ++i)
                for (py::ssize_t j = 0; j < g; ++j) o(k, i, j) = r.set.ac[k](i, j);
            return std::move(out);
          })
      .def("__repr__", [](const AllanResultPy& r) {
        return "<vgyro.AllanResult " + std::string(AllanEstimatorName(r.set.estimator)) + ", " +
               std::to_string(r.set.num_gyros()) + " gyros, " + std::to_string(r.set.num_scales()) + " scales, N=" +
               std::to_string(r.set.num_samples) + ">";
      });

  m.def("allan", &Allan, py::arg("rates_rad_s"), py::arg("sample_period_s"), py::arg("estimator") = "overlapping",
        py::arg("taus") = "octave", py::arg("covariance") = false, py::arg("input") = "rate",
        py::arg("names") = std::vector<std::string>{},
        R"doc(
Allan variance of every gyro of a record, and with covariance=True the g x g Allan covariances.

rates_rad_s: N x g array (one epoch per row; a 1-D array is one gyro), rad/s. With input="angle" it is
  the integrated rate in rad (N + 1 angles give N rates). C-contiguous float64 input is used without a copy.
sample_period_s: T, s.
estimator: "overlapping" (allantools' oadev) or "nonoverlapping" (allantools' adev).
taus: a scale spec ("octave", "decade", "all", "K/decade", "m1,m2,...": cluster sizes) or a sequence of
  tau values in seconds, each an integer multiple of T.
names: gyro names (default g0..g{g-1}).
Returns a vgyro.AllanResult. Raises vgyro.InvalidArgumentError (NaN or infinite sample: names the epoch and
gyro), vgyro.OutOfRangeError (record too short for a scale: says how many samples are needed).
The computation runs with the GIL released.
)doc");
}

}  // namespace vgyro::python
