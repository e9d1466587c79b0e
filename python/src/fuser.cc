// python/src/fuser.cc: vgyro.Fuser (filters/fuser.h), vgyro.FusedBatch and vgyro.to_kalibr.
#include <memory>
#include <mutex>
#include <vector>

#include "common.h"
#include "kalibr_export.h"
#include "vgyro/filters/fuser.h"

namespace vgyro::python {
namespace {

// Output buffers handed back by FusedBatch objects nobody references any more, for the next update_batch
// of the same length: fresh memory costs a page fault per 4 KiB on first touch, which at 25 bytes per
// epoch is slower than the fusion itself (docs/python.md, speed).
struct BatchPool {
  std::mutex mu;
  std::vector<FuseBatch> free;
  static constexpr size_t kMax = 2;
  bool Take(Eigen::Index n, FuseBatch* out) {
    std::lock_guard<std::mutex> lock(mu);
    for (size_t i = 0; i < free.size(); ++i) {
      if (free[i].size() == n) {
        *out = std::move(free[i]);
        free.erase(free.begin() + static_cast<std::ptrdiff_t>(i));
        return true;
      }
    }
    return false;
  }
  void Give(FuseBatch&& b) {
    std::lock_guard<std::mutex> lock(mu);
    if (free.size() >= kMax) free.erase(free.begin());
    free.push_back(std::move(b));
  }
};

// Outputs of one update_batch. The numpy arrays handed out view this object's buffers (no copy) and keep
// it alive; when it dies its buffers go back to the fuser's pool.
struct FusedBatchPy {
  FuseBatch batch;
  std::weak_ptr<BatchPool> pool;
  FusedBatchPy() = default;
  FusedBatchPy(const FusedBatchPy&) = delete;
  FusedBatchPy& operator=(const FusedBatchPy&) = delete;
  ~FusedBatchPy() {
    if (auto p = pool.lock()) {
      if (batch.size() > 0) p->Give(std::move(batch));
    }
  }
};

class FuserPy {
 public:
  FuserPy(const ArrayNoiseModel& model, const FuserOptions& options)
      : fuser_(ValueOrThrow(MakeFuser(options, model))) {}

  py::dict Update(double t_s, const py::object& rates) {
    CArray y = ViewVector(rates, "rates_rad_s", fuser_->num_gyros());
    StatusOr<FuseResult> r = Status(StatusCode::kInternal, "not run");
    {
      std::lock_guard<std::mutex> lock(mu_);
      r = fuser_->Update(t_s, Eigen::Map<const Eigen::VectorXd>(y.data(), y.shape(0)));
      if (r.ok()) next_t_s_ = t_s + fuser_->sample_period_s();
    }
    const FuseResult f = ValueOrThrow(std::move(r));
    py::dict d;
    d["rate_rad_s"] = f.rate_rad_s;
    d["variance_rad2_per_s2"] = f.variance_rad2_per_s2;
    d["gyros_used_mask"] = f.gyros_used_mask;
    d["gyros_used"] = f.gyros_used;
    d["status"] = FuseStatusName(f.status);
    return d;
  }

  std::shared_ptr<FusedBatchPy> UpdateBatch(const py::object& rates, const py::object& t0_s, const py::object& t_s,
                                            const std::shared_ptr<FusedBatchPy>& out_in) {
    RecordView v = ViewRecord(rates, "rates_rad_s");
    if (v.num_gyros != fuser_->num_gyros()) {
      throw py::value_error("rates_rad_s: expected " + std::to_string(fuser_->num_gyros()) +
                            " gyro columns (the model's), got " + std::to_string(v.num_gyros));
    }
    if (!t0_s.is_none() && !t_s.is_none()) throw py::value_error("give t0_s or t_s, not both");
    const bool explicit_times = !t_s.is_none();
    CArray t;
    if (explicit_times) t = ViewVector(t_s, "t_s", v.num_epochs);
    // Reusing `out` is allowed only at the same length: a resize would free the buffers that arrays taken
    // from it still view.
    if (out_in && out_in->batch.size() != v.num_epochs) {
      throw py::value_error("out: a FusedBatch of " + std::to_string(out_in->batch.size()) +
                            " epochs cannot take " + std::to_string(v.num_epochs) + " epochs");
    }
    std::shared_ptr<FusedBatchPy> out = out_in;
    if (!out) {
      out = std::make_shared<FusedBatchPy>();
      out->pool = pool_;
      pool_->Take(v.num_epochs, &out->batch);
    }
    Status st;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mu_);
      const Eigen::Map<const Eigen::MatrixXd> y = v.Matrix();
      const double T = fuser_->sample_period_s();
      if (explicit_times) {
        st = fuser_->UpdateBatch(Eigen::Map<const Eigen::VectorXd>(t.data(), t.shape(0)), y, &out->batch);
        if (st.ok() && v.num_epochs > 0) next_t_s_ = t.data()[v.num_epochs - 1] + T;
      } else {
        const double t0 = t0_s.is_none() ? next_t_s_ : t0_s.cast<double>();
        st = fuser_->UpdateBatch(t0, y, &out->batch);
        if (st.ok()) next_t_s_ = t0 + static_cast<double>(v.num_epochs) * T;
      }
    }
    ThrowIfError(st);
    return out;
  }

  void Reset() {
    std::lock_guard<std::mutex> lock(mu_);
    fuser_->Reset();
    next_t_s_ = 0.0;
  }

  const Fuser& fuser() const { return *fuser_; }
  Fuser& fuser() { return *fuser_; }
  double next_t_s() const { return next_t_s_; }

 private:
  std::unique_ptr<Fuser> fuser_;
  std::shared_ptr<BatchPool> pool_ = std::make_shared<BatchPool>();
  std::mutex mu_;           // update_batch runs without the GIL
  double next_t_s_ = 0.0;   // default time of the next batch's first epoch
};

py::dict PredictedDict(const PredictedNoise& p) {
  py::dict d;
  d["arw_psd_rad2_per_s"] = p.arw_psd_rad2_per_s;
  d["rrw_psd_rad2_per_s3"] = p.rrw_psd_rad2_per_s3;
  return d;
}

FuserOptions MakeOptions(const std::string& kind, int pinv_drop, double regularization, double q_w,
                         bool steady_state, double initial_rate_std, double initial_bias_std, int max_cached) {
  FuserOptions o;
  o.kind = ValueOrThrow(ParseFuserKind(kind));
  o.pinv_drop = pinv_drop;
  o.regularization = regularization;
  o.kalman_q_w_rad2_per_s3 = q_w;
  o.kalman_steady_state = steady_state;
  o.initial_rate_std_rad_s = initial_rate_std;
  o.initial_bias_std_rad_s = initial_bias_std;
  o.max_cached_subsets = max_cached;
  ThrowIfError(o.Validate());
  return o;
}

// A 1-D array viewing memory owned by `owner` (kept alive as the array's base).
template <typename T>
py::array View(const T* data, Eigen::Index n, const py::object& owner) {
  return py::array(py::dtype::of<T>(), {static_cast<py::ssize_t>(n)}, {static_cast<py::ssize_t>(sizeof(T))}, data,
                   owner);
}

}  // namespace

void BindFuser(py::module_& m) {
  py::class_<FusedBatchPy, std::shared_ptr<FusedBatchPy>>(m, "FusedBatch", R"doc(
Outputs of Fuser.update_batch, one entry per epoch (numpy arrays viewing this object's buffers, no copy):
  rate_rad_s            fused rate, rad/s (NaN where every gyro was missing)
  variance_rad2_per_s2  predicted variance of (fused - true rate), (rad/s)^2
  gyros_used_mask       uint64, bit i set when gyro i contributed
  status                uint8: 0 all gyros, 1 subset, 2 fallback (plain average of a subset), 3 no gyros
Passing a FusedBatch as `out=` to the next update_batch of the same length reuses its buffers (the arrays
taken from it before are then overwritten). Without `out=`, the buffers of results that are no longer
referenced (nor any array taken from them) are recycled for the next batch of the same length.
)doc")
      .def_property_readonly("rate_rad_s",
                             [](py::object self) {
                               auto& b = self.cast<FusedBatchPy&>().batch;
                               return View(b.rate_rad_s.data(), b.size(), self);
                             })
      .def_property_readonly("variance_rad2_per_s2",
                             [](py::object self) {
                               auto& b = self.cast<FusedBatchPy&>().batch;
                               return View(b.variance_rad2_per_s2.data(), b.size(), self);
                             })
      .def_property_readonly("gyros_used_mask",
                             [](py::object self) {
                               auto& b = self.cast<FusedBatchPy&>().batch;
                               return View(b.gyros_used_mask.data(), b.size(), self);
                             })
      .def_property_readonly("status",
                             [](py::object self) {
                               auto& b = self.cast<FusedBatchPy&>().batch;
                               static_assert(sizeof(FuseStatus) == 1, "FuseStatus is one byte");
                               return View(reinterpret_cast<const std::uint8_t*>(b.status.data()), b.size(), self);
                             })
      .def("__len__", [](const FusedBatchPy& b) { return b.batch.size(); });

  py::class_<FuserPy>(m, "Fuser", R"doc(
The virtual gyro (filters/fuser.h): one fused rate per epoch from the g gyro rates.

Fuser(model, kind="olc", pinv_drop=1, regularization=1e-3, kalman_q_w_rad2_per_s3=0.0,
      kalman_steady_state=False, initial_rate_std_rad_s=0.0, initial_bias_std_rad_s=0.0, max_cached_subsets=1024)
kind: "average", "diagonal", "olc", "olc-pinv", "olc-reg", "kalman". A NaN rate marks a missing gyro.
Raises vgyro.FailedPreconditionError when the model cannot support the fuser (e.g. OLC on a singular Q).
)doc")
      .def(py::init([](const ArrayNoiseModel& model, const std::string& kind, int pinv_drop, double regularization,
                       double q_w, bool steady_state, double initial_rate_std, double initial_bias_std,
                       int max_cached) {
             return std::make_unique<FuserPy>(model, MakeOptions(kind, pinv_drop, regularization, q_w, steady_state,
                                                                 initial_rate_std, initial_bias_std, max_cached));
           }),
           py::arg("model"), py::arg("kind") = "olc", py::arg("pinv_drop") = 1, py::arg("regularization") = 1e-3,
           py::arg("kalman_q_w_rad2_per_s3") = 0.0, py::arg("kalman_steady_state") = false,
           py::arg("initial_rate_std_rad_s") = 0.0, py::arg("initial_bias_std_rad_s") = 0.0,
           py::arg("max_cached_subsets") = 1024)
      .def("update", &FuserPy::Update, py::arg("t_s"), py::arg("rates_rad_s"),
           "One epoch at time t_s (s, increasing): rates_rad_s has g entries (rad/s, NaN = missing). Returns a dict "
           "with rate_rad_s, variance_rad2_per_s2, gyros_used_mask, gyros_used and status.")
      .def("update_batch", &FuserPy::UpdateBatch, py::arg("rates_rad_s"), py::kw_only(), py::arg("t0_s") = py::none(),
           py::arg("t_s") = py::none(), py::arg("out") = std::shared_ptr<FusedBatchPy>(),
           R"doc(
A block of N epochs: rates_rad_s is N x g (rad/s, NaN = missing). A C-contiguous float64 array is read
in place (no copy); other arrays are converted once. Times: t_s (N increasing values, s), or t0_s + k T,
or by default continuing after the previous epoch (t0 = 0 for the first). Returns a vgyro.FusedBatch
(reusing `out` if given). Runs with the GIL released.
)doc")
      .def("reset", &FuserPy::Reset, "back to the state right after construction")
      .def("predicted", [](const FuserPy& f) { return PredictedDict(f.fuser().Predicted()); },
           "output noise as a virtual gyro with every gyro available: arw_psd_rad2_per_s (R_out, rad^2/s) and "
           "rrw_psd_rad2_per_s3 (Q_out, rad^2/s^3)")
      .def(
          "predicted_for_subset",
          [](FuserPy& f, std::uint64_t mask) { return PredictedDict(ValueOrThrow(f.fuser().PredictedForSubset(mask))); },
          py::arg("gyros_used_mask"), "output noise when only the gyros in the mask (bit i = gyro i) are available")
      .def_property_readonly("weights", [](const FuserPy& f) { return ToArray(f.fuser().weights()); },
                             "static combiners: the weights c (sum 1); Kalman: empty")
      .def_property_readonly("name", [](const FuserPy& f) { return f.fuser().name(); })
      .def("describe", [](const FuserPy& f) { return f.fuser().Describe(); })
      .def_property_readonly("num_gyros", [](const FuserPy& f) { return f.fuser().num_gyros(); })
      .def_property_readonly("sample_period_s", [](const FuserPy& f) { return f.fuser().sample_period_s(); })
      .def_property_readonly("model", [](const FuserPy& f) { return f.fuser().model(); })
      .def_property_readonly("epochs", [](const FuserPy& f) { return f.fuser().epochs(); })
      .def_property_readonly("epochs_without_gyros", [](const FuserPy& f) { return f.fuser().epochs_without_gyros(); })
      .def_property_readonly("next_t_s", &FuserPy::next_t_s, "default time of the next batch's first epoch, s");

  m.def(
      "to_kalibr",
      [](const ArrayNoiseModel& model, const std::string& fuser, const std::string& path, const std::string& rostopic,
         const std::string& source) {
        FuserOptions o;
        o.kind = ValueOrThrow(ParseFuserKind(fuser));
        tools::KalibrGyro k = ValueOrThrow(tools::KalibrForFuser(model, o, source));
        k.rostopic = rostopic;
        std::string text = ValueOrThrow(tools::KalibrYaml(k));
        if (!path.empty()) ThrowIfError(tools::WriteKalibrYaml(k, path));
        return text;
      },
      py::arg("model"), py::arg("fuser") = "olc", py::arg("path") = "", py::arg("rostopic") = "/imu0",
      py::arg("source") = "",
      R"doc(
The Kalibr / OpenVINS imu.yaml of the virtual gyro `fuser` built on `model` (as `vgyro calibrate --kalibr`):
gyroscope_noise_density = sqrt(R_v) [rad/s/sqrt(Hz)], gyroscope_random_walk = sqrt(Q_v) [rad/s^2/sqrt(Hz)],
update_rate = 1/T [Hz], plus per-sample sigmas. Returns the YAML text and writes it to `path` if given.
The accelerometer keys Kalibr also needs are left for the user (the file says so).
)doc");
}

}  // namespace vgyro::python
