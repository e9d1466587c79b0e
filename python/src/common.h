// python/src/common.h: helpers shared by the binding files of the `vgyro` Python module.
//
// Conventions (docs/python.md):
//   - arrays: a record is N x g in Python (one epoch per row). A C-contiguous float64 N x g array has the
//     same memory layout as the library's column-major g x N matrix, so it is passed without a copy.
//     Any other array (other dtype, Fortran order, strided view) is converted once by numpy.
//   - errors: a non-OK Status becomes a Python exception of the class of its code (vgyro.InvalidArgumentError
//     is a ValueError, vgyro.NotFoundError a FileNotFoundError, ...) carrying the library's message.
//   - long calls run with the GIL released; they only touch memory owned by objects kept alive on the stack.
#ifndef VGYRO_PYTHON_COMMON_H_
#define VGYRO_PYTHON_COMMON_H_

#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "vgyro/core/status.h"

namespace vgyro::python {

namespace py = pybind11;

// The C++ side of a failed Status; translated to the Python class of its code (module.cc).
class StatusError : public std::runtime_error {
 public:
  explicit StatusError(const Status& status) : std::runtime_error(status.message()), code_(status.code()) {}
  StatusCode code() const { return code_; }

 private:
  StatusCode code_;
};

inline void ThrowIfError(const Status& status) {
  if (!status.ok()) throw StatusError(status);
}

template <typename T>
T ValueOrThrow(StatusOr<T>&& v) {
  if (!v.ok()) throw StatusError(v.status());
  return std::move(v).value();
}

// A float64 array in C order (converted by numpy when it is not one already).
using CArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// A record given from Python as N x g (or N for one gyro), seen as the library's g x N column-major
// matrix without a copy. `what` names the argument in error messages.
struct RecordView {
  CArray array;  // keeps the memory alive
  Eigen::Index num_epochs = 0;
  Eigen::Index num_gyros = 0;
  Eigen::Map<const Eigen::MatrixXd> Matrix() const {
    return Eigen::Map<const Eigen::MatrixXd>(array.data(), num_gyros, num_epochs);
  }
};
RecordView ViewRecord(const py::handle& obj, const char* what);

// A 1-D float64 array of the given size (-1: any).
CArray ViewVector(const py::handle& obj, const char* what, Eigen::Index size = -1);

// A fresh C-contiguous N x g float64 array and the g x N map of its memory.
py::array_t<double> NewRecordArray(Eigen::Index num_epochs, Eigen::Index num_gyros);

// Copies of library matrices as numpy arrays.
py::array_t<double> ToArray(const Eigen::MatrixXd& m);   // rows x cols
py::array_t<double> ToArray(const Eigen::VectorXd& v);   // size
py::array_t<double> ToArray(const std::vector<double>& v);
py::array_t<std::int64_t> ToArray(const std::vector<std::int64_t>& v);

void BindRecord(py::module_& m);
void BindModel(py::module_& m);
void BindAllan(py::module_& m);
void BindCalibrate(py::module_& m);
void BindFuser(py::module_& m);

}  // namespace vgyro::python

#endif  // VGYRO_PYTHON_COMMON_H_
