// B plants of one robot family stepped together (BatchStepper), and the reduction of B states of one
// robot (batch_inertia_and_coriolis, a batched controller's nominal model).
#pragma once

#include "native_load.hpp"
#include "numpy_interop.hpp"
#include "reduction.hpp"
#include "run_step.hpp"

#include <memory>
#include <vector>

namespace ffsr {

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

  // every run's joint load as a NativeLoad (coefficients[b], widths[b]; see native_load.hpp), evaluated here
  // instead of the batched callback
  void set_native_loads(bp::list coefficients, bp::list widths) {
    const auto B = static_cast<bp::ssize_t>(runs_.size());
    require(bp::len(coefficients) == B && bp::len(widths) == B, "set_native_loads: one load per run");
    natives_.assign(runs_.size(), NativeLoad());
    for (bp::ssize_t b = 0; b < B; ++b) {
      const RowMatrix rows = bp::extract<RowMatrix>(coefficients[b]);
      const Vector w = bp::extract<Vector>(widths[b]);
      natives_[b].set(rows, w, n_);
    }
    load_ = bp::object();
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
  // u_b[6:] = tau_b - load(t, coordinates (B, n), rates (B, n))[b] for every run, one Python call (or each
  // run's NativeLoad, no call), at each
  // run's stage configuration and velocity (an inactive run's are its frozen state: finite, unused).
  void joint_forces(double t, const CRowRef& TAU) {
    const Eigen::Index B = static_cast<Eigen::Index>(runs_.size());
    if (!natives_.empty()) {
      for (Eigen::Index b = 0; b < B; ++b) {
        coordinates(b, coordinates_);
        natives_[b].evaluate(t, coordinates_, runs_[b].velocity.tail(n_), load_value_);
        runs_[b].u.tail(n_) = TAU.row(b).transpose() - load_value_;
      }
      return;
    }
    if (load_.is_none()) {
      for (Eigen::Index b = 0; b < B; ++b) runs_[b].u.tail(n_) = TAU.row(b).transpose();
      return;
    }
    bp::object coords = new_array(B, n_), rates = new_array(B, n_);
    Eigen::Map<RowMatrix> C = matrix_of(coords, B, n_), R = matrix_of(rates, B, n_);
    for (Eigen::Index b = 0; b < B; ++b) {
      coordinates(b, coordinates_);
      C.row(b) = coordinates_.transpose();
      R.row(b) = runs_[b].velocity.tail(n_).transpose();
    }
    const bp::object d = checked_array(load_(t, coords, rates), "batched disturbance", {B, n_});
    const Eigen::Map<RowMatrix> D = matrix_of(d, B, n_);
    for (Eigen::Index b = 0; b < B; ++b) runs_[b].u.tail(n_) = (TAU.row(b) - D.row(b)).transpose();
  }

  // run b's joint coordinates (n,) at its stage configuration
  void coordinates(Eigen::Index b, Vector& out) {
    const RunStep& run = runs_[b];
    if (flat_) {
      out = run.q_stage.tail(n_);
    } else {
      tangent_.resize(nv_);
      pinocchio::difference(*models_[b], run.neutral, run.q_stage, tangent_);
      out = tangent_.tail(n_);
    }
  }

  std::vector<std::shared_ptr<const pinocchio::Model>> models_;
  std::vector<RunStep> runs_;
  std::unique_ptr<pinocchio::Data> data_;  // shared by the runs (see the class comment)
  bp::object load_;
  Eigen::Index nq_ = 0, nv_ = 0, n_ = 0;
  bool flat_ = true;
  Coefficients coefficients_;
  Vector tangent_, coordinates_, load_value_;
  std::vector<NativeLoad> natives_;  // one per run (set_native_loads), or empty: the callback load_
};

// (M*, C*) of B states of one robot: ((B, n * n), (B, n * n)), rows the row-major (n, n) matrices.
inline bp::tuple batch_inertia_and_coriolis(Backend& backend, const CRowRef& Q, const CRowRef& DQ) {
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

}  // namespace ffsr
