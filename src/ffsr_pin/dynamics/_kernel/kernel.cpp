// The compiled dynamics backend of ffsr-pin: Pinocchio's C++ algorithms called on the pin.Model itself.
//
// Python calls into Pinocchio cost about 0.4 us each in binding overhead and small NumPy calls about
// 0.3-1 us, which for a two-link robot is several times the arithmetic. This module runs the sequence of
// Pinocchio calls of the pure-Python backend (ffsr_pin.backend.PythonBackend) in one call each:
//   * Backend(model): a copy of the pinocchio::Model held by the Python pin.Model (Boost.Python extracts
//     it, so every joint type Pinocchio has works), with its own pinocchio::Data;
//   * Backend.inertia(q), Backend.inertia_and_coriolis(q, dq) at joint coordinates q (n,): the full
//     configuration with the base at the identity, pinocchio::crba, a Cholesky factor of H,
//     pinocchio::computeCoriolisMatrix at the zero-momentum velocity, C* = S^T C S;
//   * Backend.centroidal(q_table, v_table) -> (N, 9): pinocchio::computeCentroidalMomentum and the centre
//     of mass per logged sample;
//   * Stepper(backend, load): the plant step. Its coefficients (which combination of [v_k, a_1..a_s]
//     gives each stage's configuration increment and velocity, and the two base exponentials and new
//     velocity) are computed in Python (ffsr_pin.dynamics.backend.StepCoefficients, by ffsr_pin.sim.plant.step_coefficients) and handed over with
//     set_coefficients; nothing of the Runge-Kutta scheme is written here. RunStep is the step's
//     sequence of Pinocchio calls for one plant, the one C++ copy of it;
//   * BatchStepper(models, load): B plants (a campaign's perturbed models) stepped together, each by
//     its RunStep, stage by stage, so that the joint load is one Python call per stage for the batch;
//   * batch_inertia_and_coriolis(backend, Q, DQ): (M*, C*) of B states (a batched controller's nominal model). Stepper.set_wrenches adds
//     external wrenches on frames (ffsr_pin.wrenches.WrenchSet): their values come from Python (once
//     when constant, else one callback per stage); their transformation into Pinocchio's fext (one
//     force per joint, LOCAL frame) at the stage's TRUE configuration is done here.
// Arguments are validated in Python before dispatch; the size checks below only guard memory. The
// reduction's q, dq are checked once: what is already a finite float64 (n,) array is read as it is, anything
// else goes to the Python check handed to Backend (the library's messages and exceptions).
#include <boost/python.hpp>
#include <eigenpy/eigenpy.hpp>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/centroidal.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#if __has_include(<pinocchio/multibody.hpp>)  // Pinocchio 4
#include <pinocchio/multibody.hpp>
#else  // Pinocchio 3
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#endif

#include <Eigen/Cholesky>

#include <algorithm>
#include <initializer_list>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace bp = boost::python;

namespace {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// The argument types of the algorithms libpinocchio_default instantiates (extern templates): calling
// with exactly these keeps the compile short and runs the library's own code.
using CRef = Eigen::Ref<const Vector>;
using CRowRef = Eigen::Ref<const RowMatrix>;

// The Python classes raised for a singular inertia and a disturbance of the wrong shape (set_errors).
bp::object singular_error;
bp::object shape_error;

struct SingularInertia : std::runtime_error {
  using std::runtime_error::runtime_error;
};

void translate_singular(const SingularInertia& error) {
  PyErr_SetString(singular_error.is_none() ? PyExc_ValueError : singular_error.ptr(), error.what());
}

void require(bool condition, const char* message) {
  if (!condition) throw std::invalid_argument(message);
}

// ---- NumPy interop: the one home of every array this module creates, reads or checks (NumPy's C API
// through eigenpy's table; bp::object owns every reference). Arrays are read and written in place.

// A new (uninitialized) C-contiguous float64 array of shape (rows,), or (rows, cols) when cols >= 0.
bp::object new_array(npy_intp rows, npy_intp cols = -1) {
  npy_intp dims[2] = {rows, cols};
  return bp::object(bp::handle<>(PyArray_SimpleNew(cols < 0 ? 1 : 2, dims, NPY_DOUBLE)));
}

// An array whose buffer can be read as it is: float64, aligned, C-contiguous, native byte order.
bool is_float64_carray(const bp::object& obj) {
  if (!PyArray_Check(obj.ptr())) return false;
  auto* a = reinterpret_cast<PyArrayObject*>(obj.ptr());
  return PyArray_TYPE(a) == NPY_DOUBLE && PyArray_ISCARRAY_RO(a) && PyArray_ISNOTSWAPPED(a);
}

// Whether a NumPy array has exactly this shape (no allocation: the reduction's hot path asks it).
bool has_shape(const bp::object& array, std::initializer_list<npy_intp> shape) {
  auto* a = reinterpret_cast<PyArrayObject*>(array.ptr());
  return PyArray_NDIM(a) == static_cast<int>(shape.size()) && std::equal(shape.begin(), shape.end(), PyArray_DIMS(a));
}

// The buffer of an array from new_array or one is_float64_carray accepts, as a (size,) vector or a
// row-major (rows, cols) matrix.
Eigen::Map<Vector> vector_of(const bp::object& array, Eigen::Index size) {
  return Eigen::Map<Vector>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(array.ptr()))), size);
}
Eigen::Map<RowMatrix> matrix_of(const bp::object& array, Eigen::Index rows, Eigen::Index cols) {
  return Eigen::Map<RowMatrix>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(array.ptr()))),
                               rows, cols);
}

// What a Python callback returned, as an array is_float64_carray accepts of exactly `shape`: itself, or
// np.asarray(value, float64) made contiguous (a list, another dtype or byte order, a strided view: as NumPy
// takes it; a scalar stays 0-D, so its shape is refused). Another shape raises the library's ShapeError
// naming `what`.
bp::object checked_array(const bp::object& value, const char* what, std::initializer_list<npy_intp> shape) {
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

class Backend {
 public:
  // coordinates(q), rates(dq): the library's Python checks (ffsr_pin.kernel), called only for what is not
  // already a finite float64 (n,) array; they raise its ShapeError / NonFiniteError or return such an array.
  Backend(const pinocchio::Model& model, bp::object coordinates, bp::object rates)
      : model_(std::make_shared<const pinocchio::Model>(model)), data_(*model_), n_(model.nv - 6),
        flat_(model.nq - 7 == model.nv - 6), coordinates_(coordinates), rates_(rates) {
    require(model.nv > 6 && model.nq >= 7, "the model needs a free-flyer base and manipulator joints");
    q_full_.resize(model.nq);
    pinocchio::neutral(*model_, q_full_);  // the base stays at the identity: M*, C* do not depend on its pose
    neutral_ = q_full_;
    tangent_ = Vector::Zero(model.nv);
  }

  // M* (n, n) at joint coordinates q (n,).
  bp::object inertia(const bp::object& q) {
    bp::object q_checked;
    configure(checked(q, coordinates_, q_checked));
    reduce(CRef(q_full_), false);
    bp::object M_star = new_array(n_, n_);
    write_inertia(matrix_of(M_star, n_, n_));
    return M_star;
  }

  // (M*, C*) (n, n) each at zero momentum, at joint coordinates q (n,) and rates dq (n,).
  bp::tuple inertia_and_coriolis(const bp::object& q, const bp::object& dq) {
    bp::object q_checked, dq_checked;
    const double* q_data = checked(q, coordinates_, q_checked);
    const Eigen::Map<const Vector> rates(checked(dq, rates_, dq_checked), n_);
    configure(q_data);
    bp::object M_star = new_array(n_, n_), C_star = new_array(n_, n_);
    pair(CRef(q_full_), CRef(rates), matrix_of(M_star, n_, n_), matrix_of(C_star, n_, n_));
    return bp::make_tuple(M_star, C_star);
  }

  // (M*, C*) at zero momentum at joint coordinates q (n,) and rates dq (n,), into M_star, C_star (n, n): the
  // path of batch_inertia_and_coriolis, whose tables are checked in Python.
  void reduced_pair(const CRef& q, const CRef& dq, Matrix& M_star, Matrix& C_star) {
    require(q.size() == n_ && dq.size() == n_, "reduced_pair: q (n,) and dq (n,) expected");
    configure(q.data());
    M_star.resize(n_, n_);
    C_star.resize(n_, n_);
    pair(CRef(q_full_), dq, Eigen::Ref<Matrix>(M_star), Eigen::Ref<Matrix>(C_star));
  }

  int joints() const { return n_; }

  // (N, 9): [centroidal momentum (linear, angular) | centre of mass] per row of the tables.
  Matrix centroidal(const CRowRef& q_table, const CRowRef& v_table) {
    require(q_table.cols() == model_->nq && v_table.cols() == model_->nv && q_table.rows() == v_table.rows(),
            "centroidal: tables of shapes (N, nq) and (N, nv) expected");
    Matrix out(q_table.rows(), 9);
    Vector q(model_->nq), v(model_->nv);
    for (Eigen::Index k = 0; k < q_table.rows(); ++k) {
      q = q_table.row(k).transpose();
      v = v_table.row(k).transpose();
      const auto& hg = pinocchio::computeCentroidalMomentum(*model_, data_, CRef(q), CRef(v));
      out.row(k).head<6>() = hg.toVector().transpose();
      out.row(k).tail<3>() = data_.com[0].transpose();
    }
    return out;
  }

  const std::shared_ptr<const pinocchio::Model>& model() const { return model_; }

 private:
  // The n doubles of `value` when it is what the Python check returns unchanged (an aligned, contiguous,
  // native-order float64 array of shape (n,), every entry finite); else nullptr.
  const double* accepted(const bp::object& value) const {
    if (!is_float64_carray(value) || !has_shape(value, {n_})) return nullptr;
    const Eigen::Map<Vector> data = vector_of(value, n_);
    return data.allFinite() ? data.data() : nullptr;
  }

  // Input checked once: accepted() here, or else the Python check (which names the problem and raises, or
  // returns the converted array, kept alive in `holder`).
  const double* checked(const bp::object& value, const bp::object& check, bp::object& holder) const {
    if (const double* data = accepted(value)) return data;
    holder = check(value);
    const double* data = accepted(holder);
    require(data != nullptr, "the input check returned no finite contiguous float64 vector");
    return data;
  }

  // q_full_ = [identity base; configuration of q]: q itself (flat joints) or integrate(neutral, [0_6; q]).
  void configure(const double* q) {
    const Eigen::Map<const Vector> coordinates(q, n_);
    if (flat_) {
      q_full_.tail(n_) = coordinates;
    } else {
      tangent_.tail(n_) = coordinates;
      pinocchio::integrate(*model_, neutral_, tangent_, q_full_);
    }
  }

  // crba at q_full, H = L L^T in place (base rows first), L_m_ = the trailing factor (M* = L_m L_m^T);
  // with_selection: ST_ = S^T = [-L_mb L_b^{-1}, I].
  void reduce(const CRef& q_full, bool with_selection) {
    pinocchio::crba(*model_, data_, q_full);
    data_.M.triangularView<Eigen::StrictlyLower>() = data_.M.transpose();
    Eigen::LLT<Eigen::Ref<Matrix>, Eigen::Lower> llt(data_.M);  // in place: data_.M holds L
    if (llt.info() != Eigen::Success) {
      throw SingularInertia("the joint-space inertia H is singular or not positive definite; "
                            "the system has no well-defined momentum reduction");
    }
    const Eigen::Index n = n_;
    L_m_ = data_.M.bottomRightCorner(n, n).triangularView<Eigen::Lower>();
    if (with_selection) {
      ST_.resize(n, 6 + n);
      ST_.leftCols<6>() = -data_.M.bottomLeftCorner(n, 6);
      data_.M.topLeftCorner<6, 6>().triangularView<Eigen::Lower>().solveInPlace<Eigen::OnTheRight>(ST_.leftCols<6>());
      ST_.rightCols(n).setIdentity();
    }
  }

  // M* = L_m L_m^T as a rank update: exactly symmetric. Out: an (n, n) Eigen::Map or Eigen::Ref.
  template <typename Out>
  void write_inertia(Out M_star) const {
    M_star.setZero();
    M_star.template selfadjointView<Eigen::Lower>().rankUpdate(L_m_);
    M_star.template triangularView<Eigen::StrictlyUpper>() = M_star.transpose();
  }

  // The one implementation of the pair: M* and C* = S^T C(q, S dq) S at q_full (nq,), dq (n,).
  template <typename MOut, typename COut>
  void pair(const CRef& q_full, const CRef& dq, MOut M_star, COut C_star) {
    reduce(q_full, true);
    write_inertia(M_star);
    v_.noalias() = ST_.transpose() * dq;
    const Matrix& C = pinocchio::computeCoriolisMatrix(*model_, data_, q_full, CRef(v_));
    STC_.noalias() = ST_ * C;
    C_star.noalias() = STC_ * ST_.transpose();
  }

  std::shared_ptr<const pinocchio::Model> model_;
  pinocchio::Data data_;
  int n_;
  bool flat_;
  bp::object coordinates_, rates_;
  Vector q_full_, neutral_, tangent_, v_;
  Matrix L_m_, ST_, STC_;
};

// The plant scheme's coefficients (ffsr_pin.dynamics.backend.StepCoefficients, computed in Python): row i of
// tangent, velocity (s, s + 1) combines [v_k, a_1..a_s] into stage i's configuration increment and velocity
// (row 0 unused: stage 0 is the state itself); offsets (s,): stage times after t; final (3, s + 1): the two
// base exponentials and the new velocity.
struct Coefficients {
  void set(const CRowRef& tangent_in, const CRowRef& velocity_in, const CRef& offsets_in, const CRowRef& final_in) {
    const Eigen::Index s = offsets_in.size();
    require(s >= 1 && tangent_in.rows() == s && tangent_in.cols() == s + 1 && velocity_in.rows() == s &&
                velocity_in.cols() == s + 1 && final_in.rows() == 3 && final_in.cols() == s + 1,
            "inconsistent step coefficients");
    tangent = tangent_in;
    velocity = velocity_in;
    offsets = offsets_in;
    final_map = final_in;
    h = final_map.row(2).tail(s).sum();  // the new velocity is v_k + h sum_j b_j a_j
  }
  Eigen::Index stages() const { return offsets.size(); }
  RowMatrix tangent, velocity, final_map;
  Vector offsets;
  double h = 0.0;  // the step size [s]
};

// One explicit step of ONE plant, stage by stage: the only C++ home of the step's sequence, used by Stepper
// (one plant) and BatchStepper (B plants, stage-synchronous). The caller sets the stage's generalized force
// u (and external forces) between stage() and accelerate(). Stage configurations keep the base at the
// identity (aba does not see the base pose at zero gravity) and move the joints: flat coordinates, or
// pinocchio::integrate otherwise; with true_configuration, q_true is the stage's TRUE configuration (its
// increment including the base part: the base pose g_k exp(Theta_i)), for the wrenches.
class RunStep {
 public:
  explicit RunStep(const pinocchio::Model& model)
      : n_(model.nv - 6), flat_(model.nq - 7 == model.nv - 6), u(Vector::Zero(model.nv)), neutral(model.nq),
        q_frozen(model.nq), q_stage(model.nq), q_true(model.nq), increment(model.nv), velocity(model.nv) {
    pinocchio::neutral(model, neutral);
  }

  void resize(Eigen::Index stages, Eigen::Index nv) { rows_.resize(nv, stages + 1); }

  // stage 0: the state (q, v) itself
  void begin(const CRef& q, const CRef& v) {
    q_start_ = q;
    q_frozen = neutral;
    q_frozen.tail(q.size() - 7) = q.tail(q.size() - 7);
    q_stage = q_frozen;
    velocity = v;
    rows_.col(0) = v;
  }

  // stage i >= 1: increment and velocity from [v_k, a_1..a_i]
  void stage(const pinocchio::Model& model, const Coefficients& c, Eigen::Index i, bool true_configuration) {
    increment.noalias() = rows_.leftCols(i + 1) * c.tangent.row(i).head(i + 1).transpose();
    velocity.noalias() = rows_.leftCols(i + 1) * c.velocity.row(i).head(i + 1).transpose();
    if (true_configuration) pinocchio::integrate(model, q_start_, increment, q_true);
    if (flat_) {
      q_stage.tail(n_) = q_frozen.tail(n_) + increment.tail(n_);
    } else {
      increment.head<6>().setZero();
      pinocchio::integrate(model, q_frozen, increment, q_stage);
    }
  }

  // a_{i+1} = aba at stage i with the force u (and the joints' external forces, when given)
  void accelerate(const pinocchio::Model& model, pinocchio::Data& data, Eigen::Index i,
                  const pinocchio::container::aligned_vector<pinocchio::Force>* fext) {
    if (fext != nullptr) {
      rows_.col(i + 1) = pinocchio::aba(model, data, CRef(q_stage), CRef(velocity), CRef(u), *fext);
    } else {
      rows_.col(i + 1) = pinocchio::aba(model, data, CRef(q_stage), CRef(velocity), CRef(u));
    }
  }

  // the new state; false when it is not finite or some |dq_i| exceeds the bound (the divergence guard)
  bool finish(const pinocchio::Model& model, const Coefficients& c, double bound, Vector& q_new, Vector& v_new) {
    combined_.noalias() = rows_ * c.final_map.transpose();  // (nv, 3): early and late exponents, new velocity
    q_mid_.resize(model.nq);
    q_new.resize(model.nq);
    pinocchio::integrate(model, q_start_, combined_.col(0), q_mid_);
    pinocchio::integrate(model, q_mid_, combined_.col(1), q_new);
    v_new = combined_.col(2);
    return q_new.allFinite() && v_new.allFinite() && v_new.tail(n_).cwiseAbs().maxCoeff() <= bound;
  }

 private:
  Eigen::Index n_;
  bool flat_;

 public:
  Vector u, neutral, q_frozen, q_stage, q_true, increment, velocity;

 private:
  Vector q_start_, q_mid_;
  Matrix rows_;      // (nv, s + 1): [v_k, a_1, ..., a_s] as columns
  Matrix combined_;  // (nv, 3)
};

// One plant of a robot: the backend's model (shared, not copied), its own data and buffers.
class Stepper {
 public:
  Stepper(const Backend& backend, bp::object load)
      : model_(backend.model()), data_(*model_), load_(load), n_(model_->nv - 6),
        flat_(model_->nq - 7 == model_->nv - 6), run_(*model_) {}

  // the step's coefficients (see Coefficients)
  void set_coefficients(const CRowRef& tangent, const CRowRef& velocity, const CRef& offsets,
                        const CRowRef& final_map) {
    coefficients_.set(tangent, velocity, offsets, final_map);
    run_.resize(coefficients_.stages(), model_->nv);
  }

  // frames (m,) frame indices, world (m,) bools (world-expressed, else local), values: a callable
  // values(t, side, q_full, v) -> (m, 6) [f; tau] per wrench in its own axes, or None to use constant (m, 6).
  void set_wrenches(bp::object frames, bp::object world, bp::object values, const CRowRef& constant) {
    const pinocchio::Model& model = *model_;
    const long m = bp::len(frames);
    require(bp::len(world) == m && constant.rows() == m && constant.cols() == 6, "set_wrenches: inconsistent sizes");
    wrench_joints_.clear();
    wrench_placements_.clear();
    wrench_world_.clear();
    needs_kinematics_ = false;
    for (long i = 0; i < m; ++i) {
      const int frame = bp::extract<int>(frames[i]);
      require(frame >= 0 && frame < static_cast<int>(model.nframes), "set_wrenches: frame index out of range");
      wrench_joints_.push_back(static_cast<int>(model.frames[frame].parentJoint));
      wrench_placements_.push_back(model.frames[frame].placement);
      const bool in_world = bp::extract<bool>(world[i]);
      wrench_world_.push_back(in_world);
      needs_kinematics_ = needs_kinematics_ || in_world;
    }
    wrench_values_ = values;
    wrench_constant_ = constant;
    fext_.assign(model.njoints, pinocchio::Force::Zero());
    has_wrenches_ = m > 0;
  }

  // step(t, q_full, v, tau, max_joint_velocity) -> (q_full', v', healthy): healthy is false when the
  // new state is not finite or some |dq_i| exceeds the bound (the simulator's divergence guard).
  // With wrenches, each stage's TRUE configuration gives the frames' placements; fext is local to the
  // joints, so aba still runs on the frozen base.
  bp::tuple step(double t, const CRef& q, const CRef& v, const CRef& tau, double bound) {
    const pinocchio::Model& model = *model_;
    const Eigen::Index s = coefficients_.stages();
    require(s >= 1, "set_coefficients was not called");
    require(q.size() == model.nq && v.size() == model.nv && tau.size() == n_, "step: wrong argument sizes");
    const auto* fext = has_wrenches_ ? &fext_ : nullptr;
    run_.begin(q, v);
    joint_force(t, run_.q_stage, run_.velocity, tau);
    if (has_wrenches_) {
      run_.q_true = q;
      external_forces(t, 1.0, run_.velocity);
    }
    run_.accelerate(model, data_, 0, fext);
    for (Eigen::Index i = 1; i < s; ++i) {
      const double t_i = t + coefficients_.offsets[i];
      run_.stage(model, coefficients_, i, has_wrenches_);
      joint_force(t_i, run_.q_stage, run_.velocity, tau);
      // at a pulse edge, the value from inside the step: after the stage time in the first half
      if (has_wrenches_) external_forces(t_i, 2.0 * coefficients_.offsets[i] <= coefficients_.h ? 1.0 : -1.0,
                                         run_.velocity);
      run_.accelerate(model, data_, i, fext);
    }
    Vector q_new, v_new;
    const bool healthy = run_.finish(model, coefficients_, bound, q_new, v_new);
    return bp::make_tuple(q_new, v_new, healthy);
  }

 private:
  // fext_ (one force per joint, in the joint's LOCAL frame) from the wrenches at time t, the stage's true
  // configuration run_.q_true and velocity v. World-expressed [f; tau] at the frame origin p: [f; tau + p x f]
  // about the world origin, then oMi^-1; local-expressed: jMf.act(w).
  void external_forces(double t, double side, const CRef& v) {
    const Eigen::Index m = static_cast<Eigen::Index>(wrench_joints_.size());
    bp::object held;  // keeps the callback's array alive while mapped
    const double* values = wrench_constant_.data();
    if (!wrench_values_.is_none()) {
      bp::object q_arr = new_array(model_->nq), v_arr = new_array(model_->nv);
      vector_of(q_arr, model_->nq) = run_.q_true;
      vector_of(v_arr, model_->nv) = v;
      held = checked_array(wrench_values_(t, side, q_arr, v_arr), "wrench values", {m, 6});
      values = matrix_of(held, m, 6).data();
    }
    if (needs_kinematics_) pinocchio::forwardKinematics(*model_, data_, CRef(run_.q_true));
    for (const int j : wrench_joints_) fext_[j].setZero();
    for (Eigen::Index i = 0; i < m; ++i) {
      const Eigen::Map<const Eigen::Vector3d> f(values + 6 * i), tau(values + 6 * i + 3);
      const int j = wrench_joints_[i];
      if (wrench_world_[i]) {
        const pinocchio::SE3& oMi = data_.oMi[j];
        const Eigen::Vector3d p = oMi.act(wrench_placements_[i].translation());
        fext_[j] += oMi.actInv(pinocchio::Force(f, tau + p.cross(f)));
      } else {
        fext_[j] += wrench_placements_[i].act(pinocchio::Force(f, tau));
      }
    }
  }

  // u[6:] = tau - load(t, coordinates(q_full), v[6:]); the load is a Python callable or None.
  void joint_force(double t, const CRef& q_full, const CRef& v, const CRef& tau) {
    if (load_.is_none()) {
      run_.u.tail(n_) = tau;
      return;
    }
    bp::object coords = new_array(n_), rates = new_array(n_);
    if (flat_) {
      vector_of(coords, n_) = q_full.tail(n_);
    } else {
      tangent_buffer_.resize(model_->nv);
      pinocchio::difference(*model_, run_.neutral, q_full, tangent_buffer_);
      vector_of(coords, n_) = tangent_buffer_.tail(n_);
    }
    vector_of(rates, n_) = v.tail(n_);
    const bp::object d = checked_array(load_(t, coords, rates), "disturbance", {n_});
    run_.u.tail(n_) = tau - vector_of(d, n_);
  }

  std::shared_ptr<const pinocchio::Model> model_;
  pinocchio::Data data_;
  bp::object load_;
  int n_;
  bool flat_;
  RunStep run_;
  Coefficients coefficients_;
  Vector tangent_buffer_;
  // External wrenches (set_wrenches): parent joint, frame placement in it, world-expressed or local.
  bool has_wrenches_ = false, needs_kinematics_ = false;
  std::vector<int> wrench_joints_;
  std::vector<bool> wrench_world_;
  pinocchio::container::aligned_vector<pinocchio::SE3> wrench_placements_;
  pinocchio::container::aligned_vector<pinocchio::Force> fext_;
  bp::object wrench_values_;  // values(t, side, q_full, v) -> (m, 6), or None: wrench_constant_
  RowMatrix wrench_constant_;
};


// B plants of one robot family (a campaign's perturbed models: same topology, a copy of each) stepped
// together, stage by stage, so that the joint load is ONE Python call per stage for the whole batch,
// load(t, coordinates (B, n), rates (B, n)) -> (B, n), and the rest is a C++ loop over the runs. Per run it
// is the sequence of Stepper::step (same coefficients, same Pinocchio calls in the same order). The runs
// share one pinocchio::Data (aba recomputes everything it reads; the topology, which Data is sized and
// indexed by, is the same): one scratch space stays in cache instead of B.
class BatchStepper {
 public:
  BatchStepper(bp::list models, bp::object load) : load_(load) {
    const auto count = bp::len(models);
    require(count >= 1, "BatchStepper: at least one model");
    for (bp::ssize_t b = 0; b < count; ++b) {
      const pinocchio::Model& model = bp::extract<const pinocchio::Model&>(models[b]);
      models_.push_back(std::make_shared<const pinocchio::Model>(model));  // a copy per run, as a Backend's
      runs_.emplace_back(*models_.back());
    }
    const pinocchio::Model& first = *models_.front();
    nq_ = first.nq;
    nv_ = first.nv;
    n_ = nv_ - 6;
    for (const auto& pointer : models_) {
      const pinocchio::Model& model = *pointer;
      bool same = model.nq == nq_ && model.nv == nv_ && model.njoints == first.njoints;
      for (int j = 1; same && j < model.njoints; ++j) {
        same = model.parents[j] == first.parents[j] && model.joints[j].shortname() == first.joints[j].shortname();
      }
      require(same, "BatchStepper: the models differ in topology (joints, parents)");
    }
    flat_ = nq_ - 7 == nv_ - 6;
    data_ = std::make_unique<pinocchio::Data>(first);
  }

  void set_coefficients(const CRowRef& tangent, const CRowRef& velocity, const CRef& offsets,
                        const CRowRef& final_map) {
    coefficients_.set(tangent, velocity, offsets, final_map);
    for (RunStep& run : runs_) run.resize(coefficients_.stages(), nv_);
  }

  // step(t, Q (B, nq), V (B, nv), TAU (B, n), active (B,), bound) -> (Q', V', healthy (B,), all_healthy):
  // runs with active[b] == 0 are not stepped (their rows are returned unchanged, healthy). Per run the
  // sequence of Stepper::step (RunStep), stage by stage across the runs.
  bp::tuple step(double t, const CRowRef& Q, const CRowRef& V, const CRowRef& TAU, const CRef& active,
                 double bound) {
    const Eigen::Index B = static_cast<Eigen::Index>(runs_.size()), s = coefficients_.stages();
    require(s >= 1, "set_coefficients was not called");
    require(Q.rows() == B && Q.cols() == nq_ && V.rows() == B && V.cols() == nv_ && TAU.rows() == B &&
                TAU.cols() == n_ && active.size() == B,
            "step: wrong argument sizes");
    RowMatrix Q_new = Q, V_new = V;
    Vector healthy = Vector::Ones(B), q(nq_), v(nv_), q_next, v_next;
    for (Eigen::Index b = 0; b < B; ++b) {
      q = Q.row(b).transpose();
      v = V.row(b).transpose();
      runs_[b].begin(q, v);
    }
    joint_forces(t, TAU);
    for (Eigen::Index b = 0; b < B; ++b) {
      if (active[b] != 0.0) runs_[b].accelerate(*models_[b], *data_, 0, nullptr);
    }
    for (Eigen::Index i = 1; i < s; ++i) {
      for (Eigen::Index b = 0; b < B; ++b) {
        if (active[b] != 0.0) runs_[b].stage(*models_[b], coefficients_, i, false);
      }
      joint_forces(t + coefficients_.offsets[i], TAU);
      for (Eigen::Index b = 0; b < B; ++b) {
        if (active[b] != 0.0) runs_[b].accelerate(*models_[b], *data_, i, nullptr);
      }
    }
    bool all_healthy = true;
    for (Eigen::Index b = 0; b < B; ++b) {
      if (active[b] == 0.0) continue;
      const bool ok = runs_[b].finish(*models_[b], coefficients_, bound, q_next, v_next);
      Q_new.row(b) = q_next.transpose();
      V_new.row(b) = v_next.transpose();
      healthy[b] = ok ? 1.0 : 0.0;
      all_healthy = all_healthy && ok;
    }
    return bp::make_tuple(Q_new, V_new, healthy, all_healthy);
  }

 private:
  // u_b[6:] = tau_b - load(t, coordinates (B, n), rates (B, n))[b] for every run, one Python call, at each
  // run's stage configuration and velocity (an inactive run's are its frozen state: finite, unused).
  void joint_forces(double t, const CRowRef& TAU) {
    const Eigen::Index B = static_cast<Eigen::Index>(runs_.size());
    if (load_.is_none()) {
      for (Eigen::Index b = 0; b < B; ++b) runs_[b].u.tail(n_) = TAU.row(b).transpose();
      return;
    }
    bp::object coords = new_array(B, n_), rates = new_array(B, n_);
    Eigen::Map<RowMatrix> C = matrix_of(coords, B, n_), R = matrix_of(rates, B, n_);
    for (Eigen::Index b = 0; b < B; ++b) {
      RunStep& run = runs_[b];
      if (flat_) {
        C.row(b) = run.q_stage.tail(n_).transpose();
      } else {
        tangent_.resize(nv_);
        pinocchio::difference(*models_[b], run.neutral, run.q_stage, tangent_);
        C.row(b) = tangent_.tail(n_).transpose();
      }
      R.row(b) = run.velocity.tail(n_).transpose();
    }
    const bp::object d = checked_array(load_(t, coords, rates), "batched disturbance", {B, n_});
    const Eigen::Map<RowMatrix> D = matrix_of(d, B, n_);
    for (Eigen::Index b = 0; b < B; ++b) runs_[b].u.tail(n_) = (TAU.row(b) - D.row(b)).transpose();
  }

  std::vector<std::shared_ptr<const pinocchio::Model>> models_;
  std::vector<RunStep> runs_;
  std::unique_ptr<pinocchio::Data> data_;  // shared by the runs (see the class comment)
  bp::object load_;
  Eigen::Index nq_ = 0, nv_ = 0, n_ = 0;
  bool flat_ = true;
  Coefficients coefficients_;
  Vector tangent_;
};

// (M*, C*) of B states of one robot: ((B, n * n), (B, n * n)), rows the row-major (n, n) matrices.
bp::tuple batch_inertia_and_coriolis(Backend& backend, const CRowRef& Q, const CRowRef& DQ) {
  const Eigen::Index B = Q.rows(), n = backend.joints();
  require(DQ.rows() == B && DQ.cols() == n, "batch_inertia_and_coriolis: DQ must be (B, n)");
  RowMatrix M_out(B, n * n), C_out(B, n * n);
  Matrix M, C;
  Vector q, dq;
  for (Eigen::Index b = 0; b < B; ++b) {
    q = Q.row(b).transpose();
    dq = DQ.row(b).transpose();
    backend.reduced_pair(CRef(q), CRef(dq), M, C);
    for (Eigen::Index i = 0; i < n; ++i) {
      M_out.row(b).segment(i * n, n) = M.row(i);
      C_out.row(b).segment(i * n, n) = C.row(i);
    }
  }
  return bp::make_tuple(M_out, C_out);
}

void set_errors(bp::object singular, bp::object shape) {
  singular_error = singular;
  shape_error = shape;
}

}  // namespace

BOOST_PYTHON_MODULE(_ffsr_kernel) {
  bp::import("pinocchio");  // registers the converters of pin.Model (and eigenpy's) first
  eigenpy::enableEigenPy();
  eigenpy::enableEigenPySpecific<RowMatrix>();
  singular_error = bp::object();
  shape_error = bp::object();
  bp::register_exception_translator<SingularInertia>(&translate_singular);
  bp::def("set_errors", &set_errors, (bp::arg("singular"), bp::arg("shape")),
          "The Python classes raised for a singular inertia and a disturbance of the wrong shape.");
  bp::class_<Backend, boost::noncopyable>(
      "Backend", "Reduced dynamics and the momentum log of a copy of a pin.Model (free flyer, zero gravity).",
      bp::init<const pinocchio::Model&, bp::object, bp::object>(
          (bp::arg("model"), bp::arg("coordinates"), bp::arg("rates"))))
      .def("inertia", &Backend::inertia, bp::arg("q"), "M* (n, n) at joint coordinates q (n,)")
      .def("inertia_and_coriolis", &Backend::inertia_and_coriolis, (bp::arg("q"), bp::arg("dq")),
           "(M*, C*) at zero momentum, joint coordinates q (n,) and rates dq (n,)")
      .def("centroidal", &Backend::centroidal, (bp::arg("q_table"), bp::arg("v_table")),
           "(N, 9): [h_G linear, angular | com] per row");
  bp::class_<Stepper, boost::noncopyable>(
      "Stepper", "The plant step over a Backend's model with its own buffers and joint load (callable or None).",
      bp::init<const Backend&, bp::object>((bp::arg("backend"), bp::arg("load"))))
      .def("set_coefficients", &Stepper::set_coefficients,
           (bp::arg("tangent"), bp::arg("velocity"), bp::arg("offsets"), bp::arg("final")),
           "the step's coefficients, computed in Python (ffsr_pin.dynamics.backend.StepCoefficients)")
      .def("set_wrenches", &Stepper::set_wrenches,
           (bp::arg("frames"), bp::arg("world"), bp::arg("values"), bp::arg("constant")),
           "external wrenches on frames: values(t, side, q_full, v) -> (m, 6) per stage, or None and constant (m, 6)")
      .def("step", &Stepper::step, (bp::arg("t"), bp::arg("q_full"), bp::arg("v"), bp::arg("tau"), bp::arg("bound")),
           "step(t, q_full, v, tau, max_joint_velocity) -> (q_full', v', healthy)");
  bp::class_<BatchStepper, boost::noncopyable>(
      "BatchStepper", "The plant step of B plants (one pin.Model each) together; the load is one call per stage.",
      bp::init<bp::list, bp::object>((bp::arg("models"), bp::arg("load"))))
      .def("set_coefficients", &BatchStepper::set_coefficients,
           (bp::arg("tangent"), bp::arg("velocity"), bp::arg("offsets"), bp::arg("final")),
           "the step's coefficients, computed in Python (ffsr_pin.dynamics.backend.StepCoefficients)")
      .def("step", &BatchStepper::step,
           (bp::arg("t"), bp::arg("Q"), bp::arg("V"), bp::arg("TAU"), bp::arg("active"), bp::arg("bound")),
           "step(t, Q, V, TAU, active, bound) -> (Q', V', healthy, all_healthy)");
  bp::def("batch_inertia_and_coriolis", &batch_inertia_and_coriolis,
          (bp::arg("backend"), bp::arg("Q"), bp::arg("DQ")), "((B, n n), (B, n n)): M*, C* per row");
}
