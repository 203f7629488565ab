// A joint load of the one declared form (ffsr_pin.disturbances.NativeLoad) evaluated here, with no Python
// call per stage: d_i = sin(t) (P_i q_i dq_i + S_i) + Q_i q_i + V_i dq_i + sum_k C_ki tanh(dq_i / w_k).
// Used by Stepper (stepper.hpp) and BatchStepper (batch.hpp, one per run) instead of the load callback.
#pragma once

#include "numpy_interop.hpp"

#include <cmath>

namespace ffsr {

class NativeLoad {
 public:
  // coefficients (4 + K, n): rows [P; S; Q; V; C_1..C_K]; widths (K,): w_k > 0 [rad/s]
  void set(const CRowRef& coefficients, const CRef& widths, Eigen::Index n) {
    require(coefficients.cols() == n && coefficients.rows() == 4 + widths.size(),
            "native load: the coefficients must be (4 + K, n) with K widths");
    require((widths.array() > 0.0).all(), "native load: the widths must be positive");
    rows_ = coefficients;
    widths_ = widths;
    active_ = true;
  }

  bool active() const { return active_; }

  // d (n,) at time t [s], joint coordinates q (n,) and rates dq (n,); the terms in the order written above
  // (the product as (sin t P_i) q_i dq_i, the paper disturbance's own order)
  void evaluate(double t, const CRef& q, const CRef& dq, Vector& d) const {
    const double s = std::sin(t);
    const Eigen::Index n = q.size(), K = widths_.size();
    d.resize(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      double value = s * rows_(0, i) * q[i] * dq[i];
      value += s * rows_(1, i);
      value += rows_(2, i) * q[i];
      value += rows_(3, i) * dq[i];
      for (Eigen::Index k = 0; k < K; ++k) value += rows_(4 + k, i) * std::tanh(dq[i] / widths_[k]);
      d[i] = value;
    }
  }

 private:
  RowMatrix rows_;
  Vector widths_;
  bool active_ = false;
};

}  // namespace ffsr
