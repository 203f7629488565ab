// Compiled hot paths of ffsr-pin over Pinocchio's C++ algorithms (no dynamics is written here).
//
// Python calls into Pinocchio cost about 0.4 us each in binding overhead and small NumPy calls about
// 0.3-1 us, which for a two-link robot is several times the arithmetic. This module keeps the exact
// sequence of the pure-Python reference paths (ffsr_pin.reduction, ffsr_pin.simulation) but runs it in
// one call:
//   * Kernel.inertia_and_coriolis(q, dq) -> (M*, C*): pinocchio::crba, a Cholesky factor of H,
//     pinocchio::computeCoriolisMatrix at the zero-momentum velocity, C* = S^T C S;
//   * Kernel.step(t, q_full, v, tau, h, disturbance) -> (q_full', v'): one explicit Runge-Kutta step of
//     the free-floating plant (pinocchio::aba per stage, base frozen in the stages, commutator-free
//     two-exponential base update), the same scheme as FreeFloatingPlant.step;
//   * Kernel.centroidal(q_table, v_table) -> (N, 9): pinocchio::computeCentroidalMomentum and the centre
//     of mass per logged sample (the simulator's momentum log).
// The model is rebuilt here joint by joint from the Python model (ffsr_pin.kernel checks that aba and
// crba agree with the Python model before the kernel is used).
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/centroidal.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#if __has_include(<pinocchio/multibody.hpp>)  // Pinocchio 4
#include <pinocchio/multibody.hpp>
#else  // Pinocchio 3
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#endif

#include <Eigen/Cholesky>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using VectorMap = Eigen::Map<Vector>;
using ConstVectorMap = Eigen::Map<const Vector>;
// The argument types of the algorithms libpinocchio_default instantiates (extern templates): calling
// with exactly these keeps the compile short (seconds, not minutes) and runs the library's own code.
using CRef = Eigen::Ref<const Vector>;

PyObject* kernel_error = nullptr;  // _ffsr_kernel.KernelError (a ValueError): bad input or a singular inertia
PyObject* shape_error = nullptr;   // ffsr_pin.ShapeError (set_shape_error): a disturbance of the wrong shape

struct Tableau {
  int stages = 0;
  std::vector<double> c, b, split;
  Matrix A, A2;  // strictly lower; A2 = A * A (Nystrom form of the configuration stages)
};

struct Kernel {
  PyObject_HEAD
  pinocchio::Model* model;
  pinocchio::Data* data;
  Tableau* tableau;
  int n, nq_joints;
  bool flat;  // no continuous joint: joint coordinates are q_full[7:] themselves
  // Work buffers (sized once).
  Vector* u;
  Vector* neutral;
  Matrix* rows;  // (nv, s + 1): [v_k, a_1, ..., a_s] as columns
};

// ---------------------------------------------------------------- small helpers
bool fail(const std::string& message) {
  PyErr_SetString(kernel_error, message.c_str());
  return false;
}

// A contiguous float64 view (or copy) of obj with `size` elements; nullptr and KernelError otherwise.
PyArrayObject* as_vector(PyObject* obj, npy_intp size, const char* name, bool check_finite) {
  PyArrayObject* array = reinterpret_cast<PyArrayObject*>(
      PyArray_FROM_OTF(obj, NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  if (array == nullptr) {
    PyErr_Clear();
    fail(std::string("argument '") + name + "' is not a numeric array");
    return nullptr;
  }
  if (PyArray_NDIM(array) != 1 || PyArray_DIM(array, 0) != size) {
    Py_DECREF(array);
    fail(std::string("argument '") + name + "' has the wrong shape");
    return nullptr;
  }
  if (check_finite) {
    const double* p = static_cast<const double*>(PyArray_DATA(array));
    for (npy_intp i = 0; i < size; ++i) {
      if (!std::isfinite(p[i])) {
        Py_DECREF(array);
        fail(std::string("argument '") + name + "' is not finite");
        return nullptr;
      }
    }
  }
  return array;
}

// The elements of a contiguous float64 array (from as_vector or PyArray_FROM_OTF) as an Eigen vector.
ConstVectorMap view(PyArrayObject* array) {
  return ConstVectorMap(static_cast<const double*>(PyArray_DATA(array)), PyArray_SIZE(array));
}

PyObject* new_vector(const Eigen::Ref<const Vector>& x) {
  npy_intp dims[1] = {static_cast<npy_intp>(x.size())};
  PyObject* out = PyArray_SimpleNew(1, dims, NPY_DOUBLE);
  if (out != nullptr) VectorMap(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(out))), x.size()) = x;
  return out;
}

PyObject* new_matrix(const Eigen::Ref<const Matrix>& x) {  // C order
  npy_intp dims[2] = {static_cast<npy_intp>(x.rows()), static_cast<npy_intp>(x.cols())};
  PyObject* out = PyArray_SimpleNew(2, dims, NPY_DOUBLE);
  if (out != nullptr) {
    Eigen::Map<RowMatrix>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(out))),
                          x.rows(), x.cols()) = x;
  }
  return out;
}

// ---------------------------------------------------------------- model construction
bool add_joint(pinocchio::Model& model, const std::string& kind, int parent, const pinocchio::SE3& placement,
               const Eigen::Vector3d& axis, const std::string& name) {
  using namespace pinocchio;
  JointModel joint;
  if (kind == "JointModelFreeFlyer") joint = JointModelFreeFlyer();
  else if (kind == "JointModelRX") joint = JointModelRX();
  else if (kind == "JointModelRY") joint = JointModelRY();
  else if (kind == "JointModelRZ") joint = JointModelRZ();
  else if (kind == "JointModelRUBX") joint = JointModelRUBX();
  else if (kind == "JointModelRUBY") joint = JointModelRUBY();
  else if (kind == "JointModelRUBZ") joint = JointModelRUBZ();
  else if (kind == "JointModelRevoluteUnaligned") joint = JointModelRevoluteUnaligned(axis);
  else if (kind == "JointModelRevoluteUnboundedUnaligned") joint = JointModelRevoluteUnboundedUnaligned(axis);
  else if (kind == "JointModelPX") joint = JointModelPX();
  else if (kind == "JointModelPY") joint = JointModelPY();
  else if (kind == "JointModelPZ") joint = JointModelPZ();
  else if (kind == "JointModelPrismaticUnaligned") joint = JointModelPrismaticUnaligned(axis);
  else return fail("joint type " + kind + " is not supported by the compiled kernel");
  model.addJoint(static_cast<JointIndex>(parent), joint, placement, name);
  return true;
}

// Kernel(kinds, parents, placements (nj, 4, 4), dynamic_parameters (nj, 10), axes (nj, 3), armature (nv,))
int kernel_init(Kernel* self, PyObject* args, PyObject*) {
  PyObject *kinds, *parents_obj, *placements_obj, *params_obj, *axes_obj, *armature_obj;
  if (!PyArg_ParseTuple(args, "OOOOOO", &kinds, &parents_obj, &placements_obj, &params_obj, &axes_obj,
                        &armature_obj)) {
    return -1;
  }
  if (!PyList_Check(kinds)) {
    PyErr_SetString(PyExc_TypeError, "kinds must be a list of joint short names");
    return -1;
  }
  const Py_ssize_t joints = PyList_Size(kinds);
  PyArrayObject* parents = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(parents_obj, NPY_INT64, NPY_ARRAY_IN_ARRAY));
  PyArrayObject* placements = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(placements_obj, NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  PyArrayObject* params = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(params_obj, NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  PyArrayObject* axes = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(axes_obj, NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  PyArrayObject* armature = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(armature_obj, NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  auto release = [&]() {
    Py_XDECREF(parents); Py_XDECREF(placements); Py_XDECREF(params); Py_XDECREF(axes); Py_XDECREF(armature);
  };
  if (!parents || !placements || !params || !axes || !armature || PyArray_SIZE(parents) != joints ||
      PyArray_SIZE(placements) != 16 * joints || PyArray_SIZE(params) != 10 * joints ||
      PyArray_SIZE(axes) != 3 * joints) {
    release();
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "inconsistent model description");
    return -1;
  }
  auto model = std::make_unique<pinocchio::Model>();
  const auto* parent = static_cast<const int64_t*>(PyArray_DATA(parents));
  const auto* placement = static_cast<const double*>(PyArray_DATA(placements));
  const auto* param = static_cast<const double*>(PyArray_DATA(params));
  const auto* axis = static_cast<const double*>(PyArray_DATA(axes));
  for (Py_ssize_t j = 0; j < joints; ++j) {
    const char* kind = PyUnicode_AsUTF8(PyList_GetItem(kinds, j));
    if (kind == nullptr) { release(); return -1; }
    Eigen::Map<const Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> T(placement + 16 * j);
    const pinocchio::SE3 M(T.topLeftCorner<3, 3>(), T.topRightCorner<3, 1>());
    const Eigen::Vector3d a(axis[3 * j], axis[3 * j + 1], axis[3 * j + 2]);
    if (!add_joint(*model, kind, static_cast<int>(parent[j]), M, a, "joint_" + std::to_string(j + 1))) {
      release();
      return -1;
    }
    Eigen::Matrix<double, 10, 1> p = Eigen::Map<const Eigen::Matrix<double, 10, 1>>(param + 10 * j);
    model->appendBodyToJoint(static_cast<pinocchio::JointIndex>(j + 1),
                             pinocchio::Inertia::FromDynamicParameters(p), pinocchio::SE3::Identity());
  }
  if (model->nv < 7 || PyArray_SIZE(armature) != model->nv) {
    release();
    PyErr_SetString(PyExc_ValueError, "the model needs a free-flyer base and manipulator joints");
    return -1;
  }
  model->armature = view(armature);
  model->gravity.setZero();
  release();
  delete self->model; delete self->data; delete self->tableau;  // __init__ called again: start afresh
  delete self->u; delete self->neutral; delete self->rows;
  self->model = model.release();
  self->data = new pinocchio::Data(*self->model);
  self->tableau = new Tableau();
  self->n = self->model->nv - 6;
  self->nq_joints = self->model->nq - 7;
  self->flat = self->nq_joints == self->n;
  self->u = new Vector(Vector::Zero(self->model->nv));
  self->neutral = new Vector(self->model->nq);
  pinocchio::neutral(*self->model, *self->neutral);
  self->rows = new Matrix(self->model->nv, 1);
  return 0;
}

void kernel_dealloc(Kernel* self) {
  delete self->model; delete self->data; delete self->tableau;
  delete self->u; delete self->neutral; delete self->rows;
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

PyObject* kernel_new(PyTypeObject* type, PyObject*, PyObject*) {
  Kernel* self = reinterpret_cast<Kernel*>(type->tp_alloc(type, 0));
  if (self != nullptr) {
    self->model = nullptr; self->data = nullptr; self->tableau = nullptr;
    self->u = nullptr; self->neutral = nullptr; self->rows = nullptr;
  }
  return reinterpret_cast<PyObject*>(self);
}

// ---------------------------------------------------------------- reduced dynamics
// The full configuration [identity base pose; q] (M* and C* do not depend on the base pose).
Vector with_identity_base(const Kernel* self, PyArrayObject* q) {
  Vector q_full = *self->neutral;
  q_full.tail(self->nq_joints) = view(q);
  return q_full;
}

// Factor H = L L^T; M* = L_m L_m^T; S^T = [-L_mb L_b^{-1}, I]. Returns false (KernelError) if H is not PD.
bool reduce(Kernel* self, const Eigen::Ref<const Vector>& q_full, Matrix& ST, Matrix* M_star) {
  const pinocchio::Model& model = *self->model;
  pinocchio::Data& data = *self->data;
  const int n = self->n;
  pinocchio::crba(model, data, CRef(q_full));
  data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
  Eigen::LLT<Eigen::Ref<Matrix>, Eigen::Lower> llt(data.M);  // in place: data.M holds L
  if (llt.info() != Eigen::Success) {
    return fail("the joint-space inertia H is singular or not positive definite; "
                "the system has no well-defined momentum reduction");
  }
  ST.resize(n, 6 + n);
  ST.leftCols<6>() = -data.M.bottomLeftCorner(n, 6);
  data.M.topLeftCorner<6, 6>().triangularView<Eigen::Lower>().solveInPlace<Eigen::OnTheRight>(ST.leftCols<6>());
  ST.rightCols(n).setIdentity();
  if (M_star != nullptr) {  // L_m L_m^T as a rank update: exactly symmetric
    const Matrix L_m = data.M.bottomRightCorner(n, n).triangularView<Eigen::Lower>();
    M_star->setZero(n, n);
    M_star->selfadjointView<Eigen::Lower>().rankUpdate(L_m);
    M_star->triangularView<Eigen::StrictlyUpper>() = M_star->transpose();
  }
  return true;
}

PyObject* kernel_inertia_and_coriolis(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 2) return PyErr_Format(PyExc_TypeError, "inertia_and_coriolis(q, dq) takes 2 arguments");
  PyArrayObject* q = as_vector(args[0], self->nq_joints, "q", true);
  if (q == nullptr) return nullptr;
  PyArrayObject* dq = as_vector(args[1], self->n, "dq", true);
  if (dq == nullptr) { Py_DECREF(q); return nullptr; }
  const Vector q_full = with_identity_base(self, q);
  const ConstVectorMap dq_map = view(dq);
  Matrix ST, M_star;
  PyObject* result = nullptr;
  if (reduce(self, q_full, ST, &M_star)) {
    const Vector v = ST.transpose() * dq_map;
    const Matrix& C = pinocchio::computeCoriolisMatrix(*self->model, *self->data, CRef(q_full), CRef(v));
    const Matrix C_star = ST * C * ST.transpose();
    PyObject* M_obj = new_matrix(M_star);
    PyObject* C_obj = new_matrix(C_star);
    if (M_obj && C_obj) result = PyTuple_Pack(2, M_obj, C_obj);
    Py_XDECREF(M_obj); Py_XDECREF(C_obj);
  }
  Py_DECREF(q); Py_DECREF(dq);
  return result;
}

PyObject* kernel_inertia(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 1) return PyErr_Format(PyExc_TypeError, "inertia(q) takes 1 argument");
  PyArrayObject* q = as_vector(args[0], self->nq_joints, "q", true);
  if (q == nullptr) return nullptr;
  const Vector q_full = with_identity_base(self, q);
  Py_DECREF(q);
  Matrix ST, M_star;
  if (!reduce(self, q_full, ST, &M_star)) return nullptr;
  return new_matrix(M_star);
}

// ---------------------------------------------------------------- plant step
// set_tableau(A (s, s) strictly lower, b (s,), split (s,)): the scheme of FreeFloatingPlant.
PyObject* kernel_set_tableau(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 3) return PyErr_Format(PyExc_TypeError, "set_tableau(A, b, split) takes 3 arguments");
  PyArrayObject* b = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(args[1], NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  if (b == nullptr) return nullptr;
  const npy_intp s = PyArray_SIZE(b);
  PyArrayObject* A = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(args[0], NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  PyArrayObject* split = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(args[2], NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  if (A == nullptr || split == nullptr || PyArray_SIZE(A) != s * s || PyArray_SIZE(split) != s || s < 1) {
    Py_DECREF(b); Py_XDECREF(A); Py_XDECREF(split);
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "inconsistent tableau");
    return nullptr;
  }
  Tableau& tab = *self->tableau;
  tab.stages = static_cast<int>(s);
  tab.A = Eigen::Map<const RowMatrix>(static_cast<const double*>(PyArray_DATA(A)), s, s);
  tab.A2 = tab.A * tab.A;
  tab.c.assign(s, 0.0);
  for (int i = 0; i < s; ++i) tab.c[i] = tab.A.row(i).sum();
  const double* bp = static_cast<const double*>(PyArray_DATA(b));
  const double* sp = static_cast<const double*>(PyArray_DATA(split));
  tab.b.assign(bp, bp + s);
  tab.split.assign(sp, sp + s);
  self->rows->resize(self->model->nv, s + 1);
  Py_DECREF(b); Py_DECREF(A); Py_DECREF(split);
  Py_RETURN_NONE;
}

// u[6:] = tau - d(t, coords(q_full), v[6:]); the disturbance is a Python callable or None.
bool joint_force(Kernel* self, PyObject* disturbance, double t, const Eigen::Ref<const Vector>& q_full,
                 const Eigen::Ref<const Vector>& v, const Eigen::Ref<const Vector>& tau) {
  Vector& u = *self->u;
  if (disturbance == Py_None) {
    u.tail(self->n) = tau;
    return true;
  }
  PyObject* coords;
  if (self->flat) {
    coords = new_vector(q_full.tail(self->n));
  } else {
    Vector tangent(self->model->nv);
    const Vector q(q_full);
    pinocchio::difference(*self->model, *self->neutral, q, tangent);
    coords = new_vector(tangent.tail(self->n));
  }
  PyObject* rates = new_vector(v.tail(self->n));
  PyObject* time = PyFloat_FromDouble(t);
  PyObject* d = nullptr;
  if (coords && rates && time) d = PyObject_CallFunctionObjArgs(disturbance, time, coords, rates, nullptr);
  Py_XDECREF(coords); Py_XDECREF(rates); Py_XDECREF(time);
  if (d == nullptr) return false;
  PyArrayObject* array = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(d, NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  Py_DECREF(d);
  if (array == nullptr) return false;
  if (PyArray_NDIM(array) != 1 || PyArray_DIM(array, 0) != self->n) {
    PyObject* got = PyTuple_New(PyArray_NDIM(array));
    for (int k = 0; got != nullptr && k < PyArray_NDIM(array); ++k) {
      PyTuple_SET_ITEM(got, k, PyLong_FromSsize_t(PyArray_DIM(array, k)));
    }
    Py_DECREF(array);
    if (shape_error == nullptr || got == nullptr) {
      Py_XDECREF(got);
      return fail("the disturbance returned an array of the wrong shape");
    }
    PyObject* error = PyObject_CallFunction(shape_error, "s(i)O", "disturbance", self->n, got);
    Py_DECREF(got);
    if (error != nullptr) {
      PyErr_SetObject(shape_error, error);
      Py_DECREF(error);
    }
    return false;
  }
  u.tail(self->n) = tau - view(array);
  Py_DECREF(array);
  return true;
}

// step(t, q_full, v, tau, h, disturbance[, max_joint_velocity]) -> (q_full', v'[, healthy])
// With the bound, `healthy` is false when the new state is not finite or some |dq_i| exceeds it (the
// simulator's divergence guard, without two more Python-level calls per step).
PyObject* kernel_step(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 6 && nargs != 7) {
    return PyErr_Format(PyExc_TypeError, "step(t, q_full, v, tau, h, disturbance[, max_joint_velocity]) takes 6 or 7 arguments");
  }
  const double bound = nargs == 7 ? PyFloat_AsDouble(args[6]) : 0.0;
  const Tableau& tab = *self->tableau;
  if (tab.stages == 0) return PyErr_Format(PyExc_RuntimeError, "set_tableau was not called");
  const double t = PyFloat_AsDouble(args[0]);
  const double h = PyFloat_AsDouble(args[4]);
  if (PyErr_Occurred()) return nullptr;
  const pinocchio::Model& model = *self->model;
  pinocchio::Data& data = *self->data;
  const int nv = model.nv, n = self->n, s = tab.stages;
  PyArrayObject* q_arr = as_vector(args[1], model.nq, "q_full", false);
  if (q_arr == nullptr) return nullptr;
  PyArrayObject* v_arr = as_vector(args[2], nv, "v", false);
  PyArrayObject* tau_arr = v_arr ? as_vector(args[3], n, "tau", false) : nullptr;
  if (tau_arr == nullptr) { Py_DECREF(q_arr); Py_XDECREF(v_arr); return nullptr; }
  const ConstVectorMap q = view(q_arr);
  const ConstVectorMap v = view(v_arr);
  const ConstVectorMap tau = view(tau_arr);
  PyObject* disturbance = args[5];
  Matrix& rows = *self->rows;
  PyObject* result = nullptr;
  // Stage configurations keep the base at the identity (aba does not see the base pose at zero gravity)
  // and move the joints: flat coordinates, or pinocchio::integrate with a continuous joint.
  Vector q_stage = *self->neutral;
  q_stage.tail(self->nq_joints) = q.tail(self->nq_joints);
  Vector tangent(nv), velocity(nv);
  bool ok = joint_force(self, disturbance, t, q, v, tau);
  if (ok) {
    rows.col(0) = v;
    rows.col(1) = pinocchio::aba(model, data, CRef(q_stage), CRef(v), CRef(*self->u));
    Vector q_base_frozen = q_stage;
    for (int i = 1; i < s && ok; ++i) {
      tangent = (h * tab.c[i]) * v;
      velocity = v;
      for (int j = 0; j < i; ++j) {
        tangent.noalias() += (h * h * tab.A2(i, j)) * rows.col(j + 1);
        velocity.noalias() += (h * tab.A(i, j)) * rows.col(j + 1);
      }
      if (self->flat) {
        q_stage.tail(n) = q_base_frozen.tail(n) + tangent.tail(n);
      } else {
        tangent.head<6>().setZero();
        pinocchio::integrate(model, q_base_frozen, tangent, q_stage);
      }
      ok = joint_force(self, disturbance, t + tab.c[i] * h, q_stage, velocity, tau);
      if (ok) rows.col(i + 1) = pinocchio::aba(model, data, CRef(q_stage), CRef(velocity), CRef(*self->u));
    }
  }
  if (ok) {
    // g' = g exp(h sum beta_i v_i) exp(h sum gamma_i v_i), beta/gamma = (b +- split) / 2.
    Vector early = Vector::Zero(nv), late = Vector::Zero(nv), v_new = v;
    double early_v = 0.0, late_v = 0.0;
    for (int j = 0; j < s; ++j) {
      const double beta = 0.5 * (tab.b[j] + tab.split[j]), gamma = 0.5 * (tab.b[j] - tab.split[j]);
      early_v += beta; late_v += gamma;
      double early_a = 0.0, late_a = 0.0;
      for (int k = j + 1; k < s; ++k) {  // (weights @ A)_j
        early_a += 0.5 * (tab.b[k] + tab.split[k]) * tab.A(k, j);
        late_a += 0.5 * (tab.b[k] - tab.split[k]) * tab.A(k, j);
      }
      early.noalias() += (h * h * early_a) * rows.col(j + 1);
      late.noalias() += (h * h * late_a) * rows.col(j + 1);
      v_new.noalias() += (h * tab.b[j]) * rows.col(j + 1);
    }
    early.noalias() += (h * early_v) * v;
    late.noalias() += (h * late_v) * v;
    const Vector q_start(q);
    Vector q_mid(model.nq), q_new(model.nq);
    pinocchio::integrate(model, q_start, early, q_mid);
    pinocchio::integrate(model, q_mid, late, q_new);
    PyObject* q_obj = new_vector(q_new);
    PyObject* v_obj = new_vector(v_new);
    if (q_obj && v_obj) {
      if (nargs == 7) {
        const bool healthy = q_new.allFinite() && v_new.allFinite() && v_new.tail(n).cwiseAbs().maxCoeff() <= bound;
        result = PyTuple_Pack(3, q_obj, v_obj, healthy ? Py_True : Py_False);
      } else {
        result = PyTuple_Pack(2, q_obj, v_obj);
      }
    }
    Py_XDECREF(q_obj); Py_XDECREF(v_obj);
  }
  Py_DECREF(q_arr); Py_DECREF(v_arr); Py_DECREF(tau_arr);
  return result;
}

// aba(q_full, v, u) and crba(q_full): the kernel's own model, for the consistency check against Python.
PyObject* kernel_aba(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 3) return PyErr_Format(PyExc_TypeError, "aba(q_full, v, u) takes 3 arguments");
  const pinocchio::Model& model = *self->model;
  PyArrayObject* q = as_vector(args[0], model.nq, "q_full", false);
  PyArrayObject* v = q ? as_vector(args[1], model.nv, "v", false) : nullptr;
  PyArrayObject* u = v ? as_vector(args[2], model.nv, "u", false) : nullptr;
  PyObject* result = nullptr;
  if (u != nullptr) {
    result = new_vector(pinocchio::aba(model, *self->data, CRef(view(q)), CRef(view(v)), CRef(view(u))));
  }
  Py_XDECREF(q); Py_XDECREF(v); Py_XDECREF(u);
  return result;
}

PyObject* kernel_crba(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 1) return PyErr_Format(PyExc_TypeError, "crba(q_full) takes 1 argument");
  const pinocchio::Model& model = *self->model;
  PyArrayObject* q = as_vector(args[0], model.nq, "q_full", false);
  if (q == nullptr) return nullptr;
  pinocchio::Data& data = *self->data;
  pinocchio::crba(model, data, CRef(view(q)));
  Py_DECREF(q);
  data.M.triangularView<Eigen::StrictlyLower>() = data.M.transpose();
  return new_matrix(data.M);
}

// centroidal(q_table (N, nq), v_table (N, nv)) -> (N, 9): [centroidal momentum (linear, angular) | com]
// per row, by pinocchio::computeCentroidalMomentum (the simulator's momentum log, in one call).
PyObject* kernel_centroidal(Kernel* self, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 2) return PyErr_Format(PyExc_TypeError, "centroidal(q_table, v_table) takes 2 arguments");
  const pinocchio::Model& model = *self->model;
  pinocchio::Data& data = *self->data;
  PyArrayObject* qs = reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(args[0], NPY_DOUBLE, NPY_ARRAY_IN_ARRAY));
  PyArrayObject* vs = qs ? reinterpret_cast<PyArrayObject*>(PyArray_FROM_OTF(args[1], NPY_DOUBLE, NPY_ARRAY_IN_ARRAY)) : nullptr;
  if (vs == nullptr) { Py_XDECREF(qs); return nullptr; }
  const npy_intp rows = PyArray_NDIM(qs) == 2 ? PyArray_DIM(qs, 0) : -1;
  if (rows < 0 || PyArray_DIM(qs, 1) != model.nq || PyArray_NDIM(vs) != 2 || PyArray_DIM(vs, 0) != rows ||
      PyArray_DIM(vs, 1) != model.nv) {
    Py_DECREF(qs); Py_DECREF(vs);
    fail("centroidal: tables of shapes (N, nq) and (N, nv) expected");
    return nullptr;
  }
  npy_intp dims[2] = {rows, 9};
  PyObject* out = PyArray_SimpleNew(2, dims, NPY_DOUBLE);
  if (out != nullptr) {
    double* o = static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(out)));
    const double* q = static_cast<const double*>(PyArray_DATA(qs));
    const double* v = static_cast<const double*>(PyArray_DATA(vs));
    for (npy_intp k = 0; k < rows; ++k) {
      const auto& hg = pinocchio::computeCentroidalMomentum(model, data, CRef(ConstVectorMap(q + k * model.nq, model.nq)),
                                                            CRef(ConstVectorMap(v + k * model.nv, model.nv)));
      VectorMap(o + 9 * k, 6) = hg.toVector();
      VectorMap(o + 9 * k + 6, 3) = data.com[0];
    }
  }
  Py_DECREF(qs); Py_DECREF(vs);
  return out;
}

PyMethodDef kernel_methods[] = {
    {"centroidal", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_centroidal)), METH_FASTCALL,
     "centroidal(q_table, v_table) -> (N, 9) [h_G linear, angular | com]"},
    {"inertia_and_coriolis", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_inertia_and_coriolis)),
     METH_FASTCALL, "inertia_and_coriolis(q, dq) -> (M*, C*) at zero momentum, identity base pose"},
    {"inertia", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_inertia)), METH_FASTCALL,
     "inertia(q) -> M*"},
    {"set_tableau", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_set_tableau)),
     METH_FASTCALL, "set_tableau(A, b, split)"},
    {"step", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_step)), METH_FASTCALL,
     "step(t, q_full, v, tau, h, disturbance) -> (q_full', v')"},
    {"aba", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_aba)), METH_FASTCALL,
     "aba(q_full, v, u) -> ddq"},
    {"crba", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(kernel_crba)), METH_FASTCALL,
     "crba(q_full) -> H (symmetric)"},
    {nullptr, nullptr, 0, nullptr}};

PyTypeObject kernel_type = {PyVarObject_HEAD_INIT(nullptr, 0)};

// set_shape_error(cls): the exception raised, as cls("disturbance", (n,), got), for a disturbance of the wrong shape.
PyObject* module_set_shape_error(PyObject*, PyObject* cls) {
  Py_XDECREF(shape_error);
  Py_INCREF(cls);
  shape_error = cls;
  Py_RETURN_NONE;
}

PyMethodDef module_methods[] = {
    {"set_shape_error", module_set_shape_error, METH_O, "set_shape_error(cls)"},
    {nullptr, nullptr, 0, nullptr}};

PyModuleDef module_def = {PyModuleDef_HEAD_INIT, "_ffsr_kernel", "Compiled hot paths of ffsr-pin", -1, module_methods};

}  // namespace

PyMODINIT_FUNC PyInit__ffsr_kernel(void) {
  import_array();
  kernel_type.tp_name = "_ffsr_kernel.Kernel";
  kernel_type.tp_basicsize = sizeof(Kernel);
  kernel_type.tp_flags = Py_TPFLAGS_DEFAULT;
  kernel_type.tp_doc = "A Pinocchio model rebuilt in C++ with the reduced-dynamics and plant-step hot paths";
  kernel_type.tp_new = kernel_new;
  kernel_type.tp_init = reinterpret_cast<initproc>(kernel_init);
  kernel_type.tp_dealloc = reinterpret_cast<destructor>(kernel_dealloc);
  kernel_type.tp_methods = kernel_methods;
  if (PyType_Ready(&kernel_type) < 0) return nullptr;
  PyObject* module = PyModule_Create(&module_def);
  if (module == nullptr) return nullptr;
  kernel_error = PyErr_NewException("_ffsr_kernel.KernelError", PyExc_ValueError, nullptr);
  Py_INCREF(&kernel_type);
  PyModule_AddObject(module, "Kernel", reinterpret_cast<PyObject*>(&kernel_type));
  PyModule_AddObject(module, "KernelError", kernel_error);
  return module;
}
