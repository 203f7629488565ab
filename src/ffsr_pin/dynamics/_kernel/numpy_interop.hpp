// The shared ground of the compiled kernel (kernel.cpp includes it first): the Eigen types of the
// algorithms' arguments, the errors this module raises, and the NumPy interop, the one home of every
// array the module creates, reads or checks (NumPy's C API through eigenpy's table; bp::object owns
// every reference). Arrays are read and written in place.
#pragma once

#include <boost/python.hpp>
#include <eigenpy/eigenpy.hpp>

#include <Eigen/Core>

#include <algorithm>
#include <initializer_list>
#include <stdexcept>

namespace ffsr {

namespace bp = boost::python;

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// The argument types of the algorithms libpinocchio_default instantiates (extern templates): calling
// with exactly these keeps the compile short and runs the library's own code.
using CRef = Eigen::Ref<const Vector>;
using CRowRef = Eigen::Ref<const RowMatrix>;

// The Python classes raised for a singular inertia and a disturbance of the wrong shape (set_errors).
inline bp::object singular_error;
inline bp::object shape_error;

struct SingularInertia : std::runtime_error {
  using std::runtime_error::runtime_error;
};

inline void translate_singular(const SingularInertia& error) {
  PyErr_SetString(singular_error.is_none() ? PyExc_ValueError : singular_error.ptr(), error.what());
}

inline void require(bool condition, const char* message) {
  if (!condition) throw std::invalid_argument(message);
}

// ---- NumPy interop

// A new (uninitialized) C-contiguous float64 array of shape (rows,), or (rows, cols) when cols >= 0.
inline bp::object new_array(npy_intp rows, npy_intp cols = -1) {
  npy_intp dims[2] = {rows, cols};
  return bp::object(bp::handle<>(PyArray_SimpleNew(cols < 0 ? 1 : 2, dims, NPY_DOUBLE)));
}

// An array whose buffer can be read as it is: float64, aligned, C-contiguous, native byte order.
inline bool is_float64_carray(const bp::object& obj) {
  if (!PyArray_Check(obj.ptr())) return false;
  auto* a = reinterpret_cast<PyArrayObject*>(obj.ptr());
  return PyArray_TYPE(a) == NPY_DOUBLE && PyArray_ISCARRAY_RO(a) && PyArray_ISNOTSWAPPED(a);
}

// Whether a NumPy array has exactly this shape (no allocation: the reduction's hot path asks it).
inline bool has_shape(const bp::object& array, std::initializer_list<npy_intp> shape) {
  auto* a = reinterpret_cast<PyArrayObject*>(array.ptr());
  return PyArray_NDIM(a) == static_cast<int>(shape.size()) && std::equal(shape.begin(), shape.end(), PyArray_DIMS(a));
}

// The buffer of an array from new_array or one is_float64_carray accepts, as a (size,) vector or a
// row-major (rows, cols) matrix.
inline Eigen::Map<Vector> vector_of(const bp::object& array, Eigen::Index size) {
  return Eigen::Map<Vector>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(array.ptr()))), size);
}
inline Eigen::Map<RowMatrix> matrix_of(const bp::object& array, Eigen::Index rows, Eigen::Index cols) {
  return Eigen::Map<RowMatrix>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(array.ptr()))),
                               rows, cols);
}

// What a Python callback returned, as an array is_float64_carray accepts of exactly `shape`: itself, or
// np.asarray(value, float64) made contiguous (a list, another dtype or byte order, a strided view: as NumPy
// takes it; a scalar stays 0-D, so its shape is refused). Another shape raises the library's ShapeError
// naming `what`.
inline bp::object checked_array(const bp::object& value, const char* what, std::initializer_list<npy_intp> shape) {
  bp::object array = value;
  if (!is_float64_carray(array)) {
    static const bp::object* numpy = new bp::object(bp::import("numpy"));  // kept: no destructor after Python
    array = numpy->attr("asarray")(value, "float64");
    if (!is_float64_carray(array)) array = numpy->attr("ascontiguousarray")(array);
  }
  if (!has_shape(array, shape)) {
    bp::list expected;
    for (const npy_intp d : shape) expected.append(d);
    PyErr_SetObject(shape_error.ptr(), shape_error(what, bp::tuple(expected), bp::object(array.attr("shape"))).ptr());
    bp::throw_error_already_set();
  }
  return array;
}

inline void set_errors(bp::object singular, bp::object shape) {
  singular_error = singular;
  shape_error = shape;
}

}  // namespace ffsr
