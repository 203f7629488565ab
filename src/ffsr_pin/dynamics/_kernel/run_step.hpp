// One explicit step of ONE plant (RunStep) with the scheme's coefficients (Coefficients, computed in
// Python): the only C++ home of the step's sequence of Pinocchio calls, used by Stepper (stepper.hpp,
// one plant) and BatchStepper (batch.hpp, B plants stage by stage). Nothing of the Runge-Kutta scheme
// is written here: its tableau is in the coefficients.
#pragma once

#include "numpy_interop.hpp"

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#if __has_include(<pinocchio/multibody.hpp>)  // Pinocchio 4
#include <pinocchio/multibody.hpp>
#else  // Pinocchio 3
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#endif

namespace ffsr {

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

}  // namespace ffsr
