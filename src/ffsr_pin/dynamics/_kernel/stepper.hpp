// The plant step of one plant (Stepper): a RunStep over a Backend's model (shared, not copied) with its
// own data and buffers, its joint load (a Python callable, a NativeLoad, or None) and external wrenches on frames
// (ffsr_pin.dynamics.wrenches.WrenchSet): their values come from Python (once when constant, else one
// callback per stage); their transformation into Pinocchio's fext (one force per joint, LOCAL frame) at
// the stage's TRUE configuration is done here.
#pragma once

#include "native_load.hpp"
#include "numpy_interop.hpp"
#include "reduction.hpp"
#include "run_step.hpp"

#include <pinocchio/algorithm/kinematics.hpp>

#include <memory>
#include <vector>

namespace ffsr {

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

  // the joint load as a NativeLoad (see native_load.hpp), evaluated here instead of the callback
  void set_native_load(const CRowRef& coefficients, const CRef& widths) {
    native_.set(coefficients, widths, n_);
    load_ = bp::object();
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

  // u[6:] = tau - load(t, coordinates(q_full), v[6:]); the load is a NativeLoad, a Python callable or None.
  void joint_force(double t, const CRef& q_full, const CRef& v, const CRef& tau) {
    if (!native_.active() && load_.is_none()) {
      run_.u.tail(n_) = tau;
      return;
    }
    if (flat_) {
      coordinates_ = q_full.tail(n_);
    } else {
      tangent_buffer_.resize(model_->nv);
      pinocchio::difference(*model_, run_.neutral, q_full, tangent_buffer_);
      coordinates_ = tangent_buffer_.tail(n_);
    }
    if (native_.active()) {
      native_.evaluate(t, coordinates_, v.tail(n_), load_value_);
      run_.u.tail(n_) = tau - load_value_;
      return;
    }
    bp::object coords = new_array(n_), rates = new_array(n_);
    vector_of(coords, n_) = coordinates_;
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
  Vector tangent_buffer_, coordinates_, load_value_;
  NativeLoad native_;
  // External wrenches (set_wrenches): parent joint, frame placement in it, world-expressed or local.
  bool has_wrenches_ = false, needs_kinematics_ = false;
  std::vector<int> wrench_joints_;
  std::vector<bool> wrench_world_;
  pinocchio::container::aligned_vector<pinocchio::SE3> wrench_placements_;
  pinocchio::container::aligned_vector<pinocchio::Force> fext_;
  bp::object wrench_values_;  // values(t, side, q_full, v) -> (m, 6), or None: wrench_constant_
  RowMatrix wrench_constant_;
};

}  // namespace ffsr
