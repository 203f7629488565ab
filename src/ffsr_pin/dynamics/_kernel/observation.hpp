// The task-space observation of one robot in one call (Observer): what
// ffsr_pin.dynamics.reduction.task_space_terms and ffsr_pin.control.task_space.observation.observe
// compute through Pinocchio's Python bindings, in the same sequence of Pinocchio calls, at the plant's
// full state (q_full, v) (TRUE base pose, any momentum):
//   * crba and H = L L^T (factor_inertia): M* = L_m L_m^T, X = H_b^{-1} H_bm = (L_mb L_b^{-1})^T,
//     the base Jacobian J_b* = -X (LOCAL base frame);
//   * c = rnea(q, v, 0): c* = c_m - X^T c_b, and the base acceleration at ddq = 0, -H_b^{-1} c_b;
//   * computeJointJacobians, forwardKinematics(q, v, a = [-H_b^{-1} c_b; 0]), updateFramePlacements:
//     per frame its placement, its twist, J* = J_m - J_b X and its drift (the classical acceleration at
//     ddq = 0, so that xddot = J* ddq + drift), all LOCAL_WORLD_ALIGNED [linear; angular].
// The inputs are checked in Python (observe) before the call; the sizes here only guard memory.
#pragma once

#include "numpy_interop.hpp"
#include "reduction.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include <Eigen/Geometry>

#include <memory>

namespace ffsr {

// The observation of a Backend's model (shared, not copied) with its own data and buffers.
class Observer {
 public:
  explicit Observer(const Backend& backend)
      : model_(backend.model()), data_(*model_), n_(model_->nv - 6), a_(Vector::Zero(model_->nv)),
        zero_(Vector::Zero(model_->nv)), J_(Matrix::Zero(6, model_->nv)) {}

  // observe(q_full (nq,), v (nv,), frames: sequence of frame indices) -> (M* (n, n), c* (n,),
  // J_b* (6, n), R_base (3, 3), [(position (3,), rotation (3, 3), twist (6,), J* (6, n), drift (6,))
  // per frame]): new arrays.
  bp::tuple observe(const CRef& q_full, const CRef& v, const bp::object& frames) {
    const pinocchio::Model& model = *model_;
    require(q_full.size() == model.nq && v.size() == model.nv, "observe: q_full (nq,) and v (nv,) expected");
    const Eigen::Index n = n_;
    pinocchio::crba(model, data_, q_full);
    factor_inertia(data_.M);  // data_.M holds L
    const auto L_b = data_.M.topLeftCorner<6, 6>().triangularView<Eigen::Lower>();
    XT_ = data_.M.bottomLeftCorner(n, 6);
    L_b.solveInPlace<Eigen::OnTheRight>(XT_);  // X^T = L_mb L_b^{-1} (n, 6)
    bp::object M_star = new_array(n, n), bias = new_array(n), base_jacobian = new_array(6, n);
    auto M = matrix_of(M_star, n, n);
    M.setZero();
    L_m_ = data_.M.bottomRightCorner(n, n).triangularView<Eigen::Lower>();
    M.selfadjointView<Eigen::Lower>().rankUpdate(L_m_);  // M* = L_m L_m^T: exactly symmetric
    M.triangularView<Eigen::StrictlyUpper>() = M.transpose();
    matrix_of(base_jacobian, 6, n) = -XT_.transpose();
    c_ = pinocchio::rnea(model, data_, q_full, v, CRef(zero_));
    vector_of(bias, n) = c_.tail(n) - XT_ * c_.head<6>();
    Eigen::Matrix<double, 6, 1> base_acc = -c_.head<6>();  // H_b^{-1} (-c_b) = L_b^{-T} L_b^{-1} (-c_b)
    L_b.solveInPlace(base_acc);
    L_b.transpose().solveInPlace(base_acc);
    a_.head<6>() = base_acc;
    pinocchio::computeJointJacobians(model, data_, q_full);  // first: it runs a position-only forward pass
    pinocchio::forwardKinematics(model, data_, q_full, v, CRef(a_));
    pinocchio::updateFramePlacements(model, data_);
    bp::object base_rotation = new_array(3, 3);
    const Eigen::Quaterniond quaternion(q_full[6], q_full[3], q_full[4], q_full[5]);  // [x, y, z, w] in q_full
    matrix_of(base_rotation, 3, 3) = quaternion.toRotationMatrix();
    bp::list observed;
    const long m = bp::len(frames);
    for (long i = 0; i < m; ++i) observed.append(frame(bp::extract<int>(frames[i])));
    return bp::make_tuple(M_star, bias, base_jacobian, base_rotation, observed);
  }

 private:
  // (position, rotation, twist, J*, drift) of frame `id` after the passes of observe.
  bp::tuple frame(int id) {
    const pinocchio::Model& model = *model_;
    require(id >= 0 && id < static_cast<int>(model.nframes), "observe: frame index out of range");
    const Eigen::Index n = n_;
    constexpr auto axes = pinocchio::LOCAL_WORLD_ALIGNED;
    const pinocchio::SE3& placement = data_.oMf[id];
    bp::object position = new_array(3), rotation = new_array(3, 3), twist = new_array(6), drift = new_array(6);
    bp::object jacobian = new_array(6, n);
    vector_of(position, 3) = placement.translation();
    matrix_of(rotation, 3, 3) = placement.rotation();
    vector_of(twist, 6) = pinocchio::getFrameVelocity(model, data_, id, axes).toVector();
    vector_of(drift, 6) = pinocchio::getFrameClassicalAcceleration(model, data_, id, axes).toVector();
    J_.setZero();
    pinocchio::getFrameJacobian(model, data_, id, axes, J_);
    matrix_of(jacobian, 6, n) = J_.rightCols(n) - J_.leftCols<6>() * XT_.transpose();
    return bp::make_tuple(position, rotation, twist, jacobian, drift);
  }

  std::shared_ptr<const pinocchio::Model> model_;
  pinocchio::Data data_;
  Eigen::Index n_;
  Vector a_, zero_, c_;
  Matrix J_, XT_, L_m_;
};

}  // namespace ffsr
