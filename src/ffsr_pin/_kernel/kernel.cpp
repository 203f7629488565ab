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
//     velocity) are computed in Python (ffsr_pin.simulation.StepCoefficients) and handed over with
//     set_coefficients; nothing of the Runge-Kutta scheme is written here.
// Arguments are validated in Python before dispatch; the size checks below only guard memory. The
// reduction's q, dq are checked once: what is already a finite float64 (n,) array is read as it is, anything
// else goes to the Python check handed to Backend (the library's messages and exceptions).
#include <boost/python.hpp>
#include <eigenpy/eigenpy.hpp>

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

#include <memory>
#include <stdexcept>
#include <string>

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
    reduce(false);
    bp::object M_star = new_matrix();
    write_inertia(matrix_of(M_star));
    return M_star;
  }

  // (M*, C*) (n, n) each at zero momentum, at joint coordinates q (n,) and rates dq (n,).
  bp::tuple inertia_and_coriolis(const bp::object& q, const bp::object& dq) {
    bp::object q_checked, dq_checked;
    const double* q_data = checked(q, coordinates_, q_checked);
    const Eigen::Map<const Vector> rates(checked(dq, rates_, dq_checked), n_);
    configure(q_data);
    reduce(true);
    bp::object M_star = new_matrix(), C_star = new_matrix();
    write_inertia(matrix_of(M_star));
    v_.noalias() = ST_.transpose() * rates;
    const Matrix& C = pinocchio::computeCoriolisMatrix(*model_, data_, CRef(q_full_), CRef(v_));
    STC_.noalias() = ST_ * C;
    matrix_of(C_star).noalias() = STC_ * ST_.transpose();
    return bp::make_tuple(M_star, C_star);
  }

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
    if (!PyArray_Check(value.ptr())) return nullptr;
    auto* a = reinterpret_cast<PyArrayObject*>(value.ptr());
    if (PyArray_TYPE(a) != NPY_DOUBLE || PyArray_NDIM(a) != 1 || PyArray_DIM(a, 0) != n_ ||
        !PyArray_ISCARRAY_RO(a) || !PyArray_ISNOTSWAPPED(a)) {
      return nullptr;
    }
    const auto* data = static_cast<const double*>(PyArray_DATA(a));
    return Eigen::Map<const Vector>(data, n_).allFinite() ? data : nullptr;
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

  // crba at q_full_, H = L L^T in place (base rows first), L_m_ = the trailing factor (M* = L_m L_m^T);
  // with_selection: ST_ = S^T = [-L_mb L_b^{-1}, I].
  void reduce(bool with_selection) {
    pinocchio::crba(*model_, data_, CRef(q_full_));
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

  // M* = L_m L_m^T as a rank update: exactly symmetric.
  void write_inertia(Eigen::Map<RowMatrix> M_star) const {
    M_star.setZero();
    M_star.selfadjointView<Eigen::Lower>().rankUpdate(L_m_);
    M_star.triangularView<Eigen::StrictlyUpper>() = M_star.transpose();
  }

  // A new NumPy array (n, n), written in place through matrix_of.
  bp::object new_matrix() const {
    npy_intp dims[2] = {n_, n_};
    return bp::object(bp::handle<>(PyArray_SimpleNew(2, dims, NPY_DOUBLE)));
  }

  Eigen::Map<RowMatrix> matrix_of(const bp::object& array) const {
    return Eigen::Map<RowMatrix>(static_cast<double*>(PyArray_DATA(reinterpret_cast<PyArrayObject*>(array.ptr()))),
                                 n_, n_);
  }

  std::shared_ptr<const pinocchio::Model> model_;
  pinocchio::Data data_;
  int n_;
  bool flat_;
  bp::object coordinates_, rates_;
  Vector q_full_, neutral_, tangent_, v_;
  Matrix L_m_, ST_, STC_;
};

// One plant of a robot: the backend's model (shared, not copied), its own data and buffers.
class Stepper {
 public:
  Stepper(const Backend& backend, bp::object load)
      : model_(backend.model()), data_(*model_), load_(load), n_(model_->nv - 6),
        flat_(model_->nq - 7 == model_->nv - 6), u_(Vector::Zero(model_->nv)), neutral_(model_->nq) {
    pinocchio::neutral(*model_, neutral_);
  }

  // tangent, velocity (s, s + 1): row i combines [v_k, a_1..a_s] into stage i's configuration increment
  // and velocity (row 0 unused: stage 1 is the state itself); offsets (s,): stage times after t;
  // final (3, s + 1): the two base exponentials and the new velocity.
  void set_coefficients(const CRowRef& tangent, const CRowRef& velocity, const CRef& offsets,
                        const CRowRef& final_map) {
    const Eigen::Index s = offsets.size();
    require(s >= 1 && tangent.rows() == s && tangent.cols() == s + 1 && velocity.rows() == s &&
                velocity.cols() == s + 1 && final_map.rows() == 3 && final_map.cols() == s + 1,
            "inconsistent step coefficients");
    tangent_ = tangent;
    velocity_ = velocity;
    offsets_ = offsets;
    final_ = final_map;
    rows_.resize(model_->nv, s + 1);
  }

  // step(t, q_full, v, tau, max_joint_velocity) -> (q_full', v', healthy): healthy is false when the
  // new state is not finite or some |dq_i| exceeds the bound (the simulator's divergence guard).
  bp::tuple step(double t, const CRef& q, const CRef& v, const CRef& tau, double bound) {
    const pinocchio::Model& model = *model_;
    const Eigen::Index nv = model.nv, s = offsets_.size();
    require(s >= 1, "set_coefficients was not called");
    require(q.size() == model.nq && v.size() == nv && tau.size() == n_, "step: wrong argument sizes");
    // Stage configurations keep the base at the identity (aba does not see the base pose at zero
    // gravity) and move the joints: flat coordinates, or pinocchio::integrate otherwise.
    Vector q_frozen = neutral_;
    q_frozen.tail(model.nq - 7) = q.tail(model.nq - 7);
    Vector q_stage = q_frozen, increment(nv), velocity(nv);
    joint_force(t, q, v, tau);
    rows_.col(0) = v;
    rows_.col(1) = pinocchio::aba(model, data_, CRef(q_frozen), v, CRef(u_));
    for (Eigen::Index i = 1; i < s; ++i) {
      increment.noalias() = rows_.leftCols(i + 1) * tangent_.row(i).head(i + 1).transpose();
      velocity.noalias() = rows_.leftCols(i + 1) * velocity_.row(i).head(i + 1).transpose();
      if (flat_) {
        q_stage.tail(n_) = q_frozen.tail(n_) + increment.tail(n_);
      } else {
        increment.head<6>().setZero();
        pinocchio::integrate(model, q_frozen, increment, q_stage);
      }
      joint_force(t + offsets_[i], q_stage, velocity, tau);
      rows_.col(i + 1) = pinocchio::aba(model, data_, CRef(q_stage), CRef(velocity), CRef(u_));
    }
    const Matrix combined = rows_ * final_.transpose();  // (nv, 3): early and late exponents, new velocity
    Vector q_mid(model.nq), q_new(model.nq);
    pinocchio::integrate(model, q, combined.col(0), q_mid);
    pinocchio::integrate(model, q_mid, combined.col(1), q_new);
    const Vector v_new = combined.col(2);
    const bool healthy = q_new.allFinite() && v_new.allFinite() && v_new.tail(n_).cwiseAbs().maxCoeff() <= bound;
    return bp::make_tuple(q_new, v_new, healthy);
  }

 private:
  // u[6:] = tau - load(t, coordinates(q_full), v[6:]); the load is a Python callable or None.
  // NumPy's C API (through eigenpy's table) keeps the four callbacks per step cheap; bp::object owns
  // every reference.
  void joint_force(double t, const CRef& q_full, const CRef& v, const CRef& tau) {
    if (load_.is_none()) {
      u_.tail(n_) = tau;
      return;
    }
    bp::object coords = new_array(n_), rates = new_array(n_);
    if (flat_) {
      data_of(coords) = q_full.tail(n_);
    } else {
      tangent_buffer_.resize(model_->nv);
      pinocchio::difference(*model_, neutral_, q_full, tangent_buffer_);
      data_of(coords) = tangent_buffer_.tail(n_);
    }
    data_of(rates) = v.tail(n_);
    bp::object d = load_(t, coords, rates);
    if (!is_contiguous_double(d)) d = as_contiguous_double(d);  // a list, another dtype: as NumPy takes it
    auto* array = reinterpret_cast<PyArrayObject*>(d.ptr());
    if (PyArray_NDIM(array) != 1 || PyArray_DIM(array, 0) != n_) {
      PyErr_SetObject(shape_error.ptr(), shape_error("disturbance", bp::make_tuple(n_), bp::object(d.attr("shape"))).ptr());
      bp::throw_error_already_set();
    }
    u_.tail(n_) = tau - Eigen::Map<const Vector>(static_cast<const double*>(PyArray_DATA(array)), n_);
  }

  static bp::object new_array(int size) {
    npy_intp dims[1] = {size};
    return bp::object(bp::handle<>(PyArray_SimpleNew(1, dims, NPY_DOUBLE)));
  }

  static Eigen::Map<Vector> data_of(const bp::object& array) {
    auto* a = reinterpret_cast<PyArrayObject*>(array.ptr());
    return Eigen::Map<Vector>(static_cast<double*>(PyArray_DATA(a)), PyArray_SIZE(a));
  }

  static bool is_contiguous_double(const bp::object& obj) {
    if (!PyArray_Check(obj.ptr())) return false;
    auto* a = reinterpret_cast<PyArrayObject*>(obj.ptr());
    return PyArray_TYPE(a) == NPY_DOUBLE && PyArray_IS_C_CONTIGUOUS(a);
  }

  // np.asarray(obj, float64) (a scalar stays 0-D, so its shape is refused), contiguous.
  static bp::object as_contiguous_double(const bp::object& obj) {
    static const bp::object* numpy = new bp::object(bp::import("numpy"));  // kept: no destructor after Python
    bp::object array = numpy->attr("asarray")(obj, "float64");
    return is_contiguous_double(array) ? array : numpy->attr("ascontiguousarray")(array);
  }

  std::shared_ptr<const pinocchio::Model> model_;
  pinocchio::Data data_;
  bp::object load_;
  int n_;
  bool flat_;
  Vector u_, neutral_, offsets_, tangent_buffer_;
  RowMatrix tangent_, velocity_, final_;
  Matrix rows_;  // (nv, s + 1): [v_k, a_1, ..., a_s] as columns
};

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
           "the step's coefficients, computed in Python (ffsr_pin.simulation.StepCoefficients)")
      .def("step", &Stepper::step, (bp::arg("t"), bp::arg("q_full"), bp::arg("v"), bp::arg("tau"), bp::arg("bound")),
           "step(t, q_full, v, tau, max_joint_velocity) -> (q_full', v', healthy)");
}
