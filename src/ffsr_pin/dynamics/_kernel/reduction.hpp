// The reduction of one robot (Backend): M* and (M*, C*) at zero momentum at joint coordinates, and the
// momentum log, on a copy of the pinocchio::Model held by the Python pin.Model (Boost.Python extracts it,
// so every joint type Pinocchio has works), with its own pinocchio::Data. factor_inertia is the one C++
// home of H = L L^T (shared with the task-space observation, observation.hpp).
#pragma once

#include "numpy_interop.hpp"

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

namespace ffsr {

// H (nv, nv) from crba (upper triangle) made symmetric and factored in place, H = L L^T (base rows
// first): H holds L in its lower triangle. Raises SingularInertia when H is not positive definite.
inline void factor_inertia(Matrix& H) {
  H.triangularView<Eigen::StrictlyLower>() = H.transpose();
  Eigen::LLT<Eigen::Ref<Matrix>, Eigen::Lower> llt(H);  // in place: H holds L
  if (llt.info() != Eigen::Success) {
    throw SingularInertia("the joint-space inertia H is singular or not positive definite; "
                          "the system has no well-defined momentum reduction");
  }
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
    factor_inertia(data_.M);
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

}  // namespace ffsr
