// python/src/module.cc: the `vgyro._vgyro` extension module (re-exported by the `vgyro` package):
// exception classes, array helpers, and the bindings of each layer (record.cc, model.cc, allan.cc,
// calibrate.cc, fuser.cc).
#include <sstream>

#include "common.h"

namespace vgyro::python {
namespace {

// Python exception classes, one per StatusCode; created once at import (module state of the
// interpreter, not library state).
struct ErrorClasses {
  PyObject* base = nullptr;
  PyObject* invalid_argument = nullptr;
  PyObject* out_of_range = nullptr;
  PyObject* failed_precondition = nullptr;
  PyObject* not_found = nullptr;
  PyObject* data_loss = nullptr;
  PyObject* internal = nullptr;
};
ErrorClasses& Errors() {
  static ErrorClasses e;  // filled in PYBIND11_MODULE under the GIL
  return e;
}

PyObject* NewError(py::module_& m, const char* name, PyObject* extra_base, const char* doc) {
  const std::string qualified = std::string("vgyro.") + name;
  PyObject* bases = extra_base ? PyTuple_Pack(2, Errors().base, extra_base) : PyTuple_Pack(1, Errors().base);
  PyObject* cls = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases, nullptr);
  Py_DECREF(bases);
  if (!cls) throw py::error_already_set();
  m.add_object(name, py::handle(cls));  // the module keeps a reference
  return cls;
}

std::string ShapeText(const py::array& a) {
  std::ostringstream os;
  os << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) os << (i ? ", " : "") << a.shape(i);
  os << (a.ndim() == 1 ? ",)" : ")");
  return os.str();
}

}  // namespace

RecordView ViewRecord(const py::handle& obj, const char* what) {
  RecordView v;
  v.array = CArray::ensure(obj);
  if (!v.array) {
    PyErr_Clear();
    throw py::type_error(std::string(what) + ": expected a numeric array (N x g, rad/s), got " +
                         std::string(py::str(py::type::of(obj))));
  }
  if (v.array.ndim() == 1) {
    v.num_epochs = v.array.shape(0);
    v.num_gyros = 1;
  } else if (v.array.ndim() == 2) {
    v.num_epochs = v.array.shape(0);
    v.num_gyros = v.array.shape(1);
  } else {
    throw py::value_error(std::string(what) + ": expected shape (N, g) or (N,), got " + ShapeText(v.array));
  }
  if (v.num_gyros < 1) throw py::value_error(std::string(what) + ": no gyro columns (shape " + ShapeText(v.array) + ")");
  return v;
}

CArray ViewVector(const py::handle& obj, const char* what, Eigen::Index size) {
  CArray a = CArray::ensure(obj);
  if (!a) {
    PyErr_Clear();
    throw py::type_error(std::string(what) + ": expected a numeric 1-D array");
  }
  if (a.ndim() != 1) throw py::value_error(std::string(what) + ": expected a 1-D array, got shape " + ShapeText(a));
  if (size >= 0 && a.shape(0) != size) {
    throw py::value_error(std::string(what) + ": expected " + std::to_string(size) + " entries, got " +
                          std::to_string(a.shape(0)));
  }
  return a;
}

py::array_t<double> NewRecordArray(Eigen::Index num_epochs, Eigen::Index num_gyros) {
  return py::array_t<double>({static_cast<py::ssize_t>(num_epochs), static_cast<py::ssize_t>(num_gyros)});
}

py::array_t<double> ToArray(const Eigen::MatrixXd& m) {
  py::array_t<double> a({static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())});
  auto r = a.mutable_unchecked<2>();
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) r(i, j) = m(i, j);
  return a;
}
py::array_t<double> ToArray(const Eigen::VectorXd& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.data(), v.data() + v.size(), a.mutable_data());
  return a;
}
py::array_t<double> ToArray(const std::vector<double>& v) {
  py::array_t<double> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}
py::array_t<std::int64_t> ToArray(const std::vector<std::int64_t>& v) {
  py::array_t<std::int64_t> a(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), a.mutable_data());
  return a;
}

}  // namespace vgyro::python

PYBIND11_MODULE(_vgyro, m) {
  using namespace vgyro::python;
  m.doc() = "vgyro: virtual gyro from an array of gyros (C++ core). Use the `vgyro` package.";
  auto& e = Errors();
  e.base = PyErr_NewExceptionWithDoc("vgyro.Error",
                                     "Base class of the errors reported by the vgyro library (the message is the "
                                     "library's, e.g. 'FILE:LINE: what is wrong').",
                                     PyExc_RuntimeError, nullptr);
  if (!e.base) throw py::error_already_set();
  m.add_object("Error", py::handle(e.base));
  e.invalid_argument = NewError(m, "InvalidArgumentError", PyExc_ValueError,
                                "Bad data or parameters: non-finite sample, size mismatch, period <= 0, bad file content.");
  e.out_of_range = NewError(m, "OutOfRangeError", PyExc_ValueError,
                            "The record is too short for what was asked (the message says how many samples are needed).");
  e.failed_precondition = NewError(m, "FailedPreconditionError", nullptr,
                                   "The data cannot support the result: model not PSD, singular matrix, object not ready.");
  e.not_found = NewError(m, "NotFoundError", PyExc_FileNotFoundError, "A file or a named item does not exist.");
  e.data_loss = NewError(m, "DataLossError", PyExc_OSError, "A file is truncated or corrupt.");
  e.internal = NewError(m, "InternalError", nullptr, "An invariant of the library broke (a bug: please report it).");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const StatusError& err) {
      const auto& x = Errors();
      PyObject* cls = x.internal;
      switch (err.code()) {
        case vgyro::StatusCode::kInvalidArgument: cls = x.invalid_argument; break;
        case vgyro::StatusCode::kOutOfRange: cls = x.out_of_range; break;
        case vgyro::StatusCode::kFailedPrecondition: cls = x.failed_precondition; break;
        case vgyro::StatusCode::kNotFound: cls = x.not_found; break;
        case vgyro::StatusCode::kDataLoss: cls = x.data_loss; break;
        default: break;
      }
      PyErr_SetString(cls, err.what());
    }
  });
  BindRecord(m);
  BindModel(m);
  BindAllan(m);
  BindCalibrate(m);
  BindFuser(m);
}
