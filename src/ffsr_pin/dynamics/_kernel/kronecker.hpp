// The structured network's hot path of one run (KroneckerNetwork): what ffsr_pin.control.regressors
// (StructuredRegressor.kronecker, KroneckerFeatures.output / add_outer) and WeightLaw.project compute with
// some twenty NumPy and BLAS calls per control period, in two C++ calls and two passes over the weights:
//   * output(theta, q, dq, dq_r, ddq_r): the features' two factors, psi (M,) = [exp(-|q/h - c_j|^2 / sigma_j^2),
//     1] and the slots u (S,) = [ddq_r / a, (dq / v) x (dq_r / v), 1] (kept), and theta^T phi (n,) =
//     psi^T Theta_i u per joint, phi = psi (x) u never formed;
//   * add_outer(theta, a): theta += phi a^T IN PLACE (Theta_i += u (a_i psi)^T, the rank-one update of
//     KroneckerFeatures.add_outer) and, in the same pass, |theta|_F^2 after it (WeightLaw.project's norm);
//   * step(theta, s, dt): WeightLaw.step_kronecker around it (the normalized gain, a modification, the
//     projection) with the weight law's constants (set_weight_law), in the same operations.
// theta (F, n), F = M S, is the law's array: float64, Fortran-ordered (theta.T C-contiguous: joint i's block
// Theta_i (M, S) row-major at offset i M S), aligned; add_outer also needs it writeable. The law keeps that
// layout (WeightLaw.step_kronecker); anything else is refused (ValueError), never copied here.
// Each number is the same product or sum of the Python path; only the order of the sums differs (the
// results agree to rounding: tests/test_compiled_network.py). The two passes over the weights (26 000 numbers
// on the Panda) run 4 doubles wide where the CPU has AVX2 (checked at run time: the module itself is built for
// the baseline x86-64; no FMA, so each update is the same multiply and add as on the Eigen path).
#pragma once

#include "numpy_interop.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define FFSR_HAVE_AVX2_PATH 1
#endif

namespace ffsr {

#ifdef FFSR_HAVE_AVX2_PATH
inline bool cpu_has_avx2() { return __builtin_cpu_supports("avx2"); }

__attribute__((target("avx2"))) inline double lanes_sum(__m256d x) {
  alignas(32) double lanes[4];
  _mm256_store_pd(lanes, x);
  return (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
}

// out[r] = w_r . u for the R rows (S,) of w, row-major: four rows at a time (independent sums).
__attribute__((target("avx2"))) inline void rows_dot_avx2(const double* w, const double* u, double* out,
                                                          Eigen::Index R, Eigen::Index S) {
  const Eigen::Index V = S - S % 4;
  Eigen::Index r = 0;
  for (; r + 4 <= R; r += 4) {
    const double* row = w + r * S;
    __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
    for (Eigen::Index k = 0; k < V; k += 4) {
      const __m256d x = _mm256_loadu_pd(u + k);
      a0 = _mm256_add_pd(a0, _mm256_mul_pd(_mm256_loadu_pd(row + k), x));
      a1 = _mm256_add_pd(a1, _mm256_mul_pd(_mm256_loadu_pd(row + S + k), x));
      a2 = _mm256_add_pd(a2, _mm256_mul_pd(_mm256_loadu_pd(row + 2 * S + k), x));
      a3 = _mm256_add_pd(a3, _mm256_mul_pd(_mm256_loadu_pd(row + 3 * S + k), x));
    }
    double t[4] = {lanes_sum(a0), lanes_sum(a1), lanes_sum(a2), lanes_sum(a3)};
    for (Eigen::Index k = V; k < S; ++k)
      for (int m = 0; m < 4; ++m) t[m] += row[m * S + k] * u[k];
    for (int m = 0; m < 4; ++m) out[r + m] = t[m];
  }
  for (; r < R; ++r) {
    double sum = 0.0;
    for (Eigen::Index k = 0; k < S; ++k) sum += w[r * S + k] * u[k];
    out[r] = sum;
  }
}

// Row r of w (R, S) += u * b[r]; returns the sum of the squares of the updated rows (two running sums).
__attribute__((target("avx2"))) inline double rank_one_avx2(double* w, const double* u, const double* b,
                                                            Eigen::Index R, Eigen::Index S) {
  const Eigen::Index V = S - S % 4;
  __m256d s0 = _mm256_setzero_pd(), s1 = s0;
  double tail = 0.0;
  for (Eigen::Index r = 0; r < R; ++r) {
    double* row = w + r * S;
    const __m256d f = _mm256_set1_pd(b[r]);
    Eigen::Index k = 0;
    for (; k + 8 <= V; k += 8) {
      const __m256d x = _mm256_add_pd(_mm256_loadu_pd(row + k), _mm256_mul_pd(_mm256_loadu_pd(u + k), f));
      const __m256d y = _mm256_add_pd(_mm256_loadu_pd(row + k + 4), _mm256_mul_pd(_mm256_loadu_pd(u + k + 4), f));
      _mm256_storeu_pd(row + k, x);
      _mm256_storeu_pd(row + k + 4, y);
      s0 = _mm256_add_pd(s0, _mm256_mul_pd(x, x));
      s1 = _mm256_add_pd(s1, _mm256_mul_pd(y, y));
    }
    for (; k < V; k += 4) {
      const __m256d x = _mm256_add_pd(_mm256_loadu_pd(row + k), _mm256_mul_pd(_mm256_loadu_pd(u + k), f));
      _mm256_storeu_pd(row + k, x);
      s0 = _mm256_add_pd(s0, _mm256_mul_pd(x, x));
    }
    for (; k < S; ++k) {
      row[k] += u[k] * b[r];
      tail += row[k] * row[k];
    }
  }
  return lanes_sum(_mm256_add_pd(s0, s1)) + tail;
}
#else
inline bool cpu_has_avx2() { return false; }
#endif

class KroneckerNetwork {
 public:
  // centres (M - 1, n) of psi in scaled units, inv_scale (n,) = 1 / h, minus_inv_w2 (M - 1,) = -1 / sigma^2,
  // inv_a (n,) = 1 / a, inv_v (n,) = 1 / v: the constants of StructuredRegressor and its RBFNetwork.
  KroneckerNetwork(const CRowRef& centres, const CRef& inv_scale, const CRef& minus_inv_w2, const CRef& inv_a,
                   const CRef& inv_v)
      : centres_(centres), inv_scale_(inv_scale), minus_inv_w2_(minus_inv_w2), inv_a_(inv_a), inv_v_(inv_v),
        n_(centres.cols()), nodes_(centres.rows()) {
    require(inv_scale.size() == n_ && inv_a.size() == n_ && inv_v.size() == n_ && minus_inv_w2.size() == nodes_,
            "KroneckerNetwork: centres (m, n), inv_scale (n,), minus_inv_w2 (m,), inv_a (n,), inv_v (n,) expected");
    psi_ = Vector::Ones(nodes_ + 1);  // the constant node stays 1
    slots_ = Vector::Ones(n_ + n_ * n_ + 1);
    x_ = Vector::Zero(n_);
    w_ = Vector::Zero(n_);
    rows_ = Vector::Zero(n_ * (nodes_ + 1));
    factors_ = Vector::Zero(n_ * (nodes_ + 1));
    wide_ = cpu_has_avx2();
    eta_ = Vector::Zero(n_);
    gains_ = Vector::Zero(n_);
    theta_max_ = std::numeric_limits<double>::infinity();
  }

  // Whether the passes over the weights run 4 wide (AVX2; the default where the CPU has it). Setting it true on a
  // CPU without AVX2 keeps it false (tests compare both paths).
  bool wide() const { return wide_; }
  void set_wide(bool wide) { wide_ = wide && cpu_has_avx2(); }

  // theta^T phi (n,) at the state (q, dq) with reference rates (dq_r, ddq_r), all (n,); keeps psi and u.
  bp::object output(const bp::object& theta, const bp::object& q, const bp::object& dq, const bp::object& dq_r,
                    const bp::object& ddq_r) {
    const Eigen::Index n = n_, M = nodes_ + 1, S = slots_.size();
    // each an (n,) float64 array read in place (anything else: NumPy's conversion, or the library's ShapeError)
    const bp::object q_a = checked_array(q, "q", {n}), dq_a = checked_array(dq, "dq", {n}),
                     dq_r_a = checked_array(dq_r, "dq_r", {n}), ddq_r_a = checked_array(ddq_r, "ddq_r", {n});
    features(vector_of(q_a, n), vector_of(dq_a, n), vector_of(dq_r_a, n), vector_of(ddq_r_a, n));
    const double* weights = weights_of(theta, false);
    // (Theta_i u)_j for every row of the (n M, S) blocks, then psi^T per joint: KroneckerFeatures.output's order
#ifdef FFSR_HAVE_AVX2_PATH
    if (wide_) {
      rows_dot_avx2(weights, slots_.data(), rows_.data(), n * M, S);
    } else
#endif
    {
      const Eigen::Map<const RowMatrix> blocks(weights, n * M, S);
      rows_.noalias() = blocks * slots_;
    }
    bp::object out = new_array(n);
    auto y = vector_of(out, n);
    for (Eigen::Index i = 0; i < n; ++i) y[i] = rows_.segment(i * M, M).dot(psi_);
    return out;
  }

  // theta += phi a^T in place for a (n,) (Theta_i += u (a_i psi)^T), with the psi and u of the last output;
  // returns |theta|_F^2 after the update, summed in the same pass.
  double add_outer(const bp::object& theta, const bp::object& a) {
    const bp::object a_checked = checked_array(a, "a", {n_});
    return rank_one(weights_of(theta, true), vector_of(a_checked, n_));
  }

  // The constants of the weight law that step() runs (WeightLaw): eta (n,), the normalization nu (n,) and whether
  // it is one per joint (else one number, repeated), the modification (0 none, 1 sigma, 2 e) and its gain, the
  // projection radius theta_max (inf: none).
  void set_weight_law(const CRef& eta, const CRef& normalization, bool per_joint, int modification, double gain,
                      double theta_max) {
    require(eta.size() == n_ && normalization.size() == n_ && modification >= 0 && modification <= 2,
            "set_weight_law: eta (n,), normalization (n,), modification 0-2");
    eta_ = eta;
    normalization_ = normalization;
    per_joint_ = per_joint;
    nu_min_ = normalization.minCoeff();
    nu_max_ = normalization.maxCoeff();
    eta_over_nu_.resize(n_);  // WeightLaw's eta / nu (inf where nu = 0)
    for (Eigen::Index i = 0; i < n_; ++i)
      eta_over_nu_[i] = normalization[i] > 0.0 ? eta[i] / normalization[i] : std::numeric_limits<double>::infinity();
    modification_ = modification;
    gain_ = gain;
    theta_max_ = theta_max;
  }

  // WeightLaw.step_kronecker on the last output's features, in place, operation by operation: eta' = eta / max(1,
  // nu |phi|^2); the modification's scaling of theta (sigma: 1 - dt sigma; e: column i by 1 - dt eta_i nu |s|);
  // theta += phi (dt eta' s)^T; the projection onto |theta|_F <= theta_max. Returns |theta|_F after it.
  double step(const bp::object& theta, const bp::object& s, double dt) {
    const Eigen::Index n = n_, F = (nodes_ + 1) * slots_.size();
    const bp::object s_checked = checked_array(s, "s", {n});
    const auto s_w = vector_of(s_checked, n);
    double* weights = weights_of(theta, true);
    normalized_gains();
    if (modification_ == 1) {
      Eigen::Map<Vector>(weights, n * F) *= 1.0 - dt * gain_;
    } else if (modification_ == 2) {
      const double size = std::sqrt(s_w.squaredNorm());
      for (Eigen::Index i = 0; i < n; ++i)
        Eigen::Map<Vector>(weights + i * F, F) *= 1.0 - dt * eta_[i] * gain_ * size;  // Python's order
    }
    for (Eigen::Index i = 0; i < n; ++i) gains_[i] = (dt * gains_[i]) * s_w[i];
    double size = std::sqrt(rank_one(weights, gains_));
    if (size > theta_max_) {  // WeightLaw.onto_ball
      Eigen::Map<Vector>(weights, n * F) *= theta_max_ / size;
      size = theta_max_;
    }
    return size;
  }

  // gains_ = eta / max(1, nu |phi|^2) per joint, in WeightLaw.step_kronecker's operations (one nu: one division;
  // per joint: eta / nu / |phi|^2 where every joint is normalized, the smaller of the two where some are).
  void normalized_gains() {
    gains_ = eta_;
    if (nu_max_ == 0.0) return;
    const double power = squared_norm();
    if (!per_joint_) {
      gains_ /= std::max(1.0, normalization_[0] * power);
    } else if (nu_min_ * power > 1.0) {
      gains_ = eta_over_nu_ / power;
    } else if (nu_max_ * power > 1.0) {
      gains_ = eta_.cwiseMin(eta_over_nu_ / power);
    }
  }

  // |phi|^2 = |psi|^2 |u|^2 of the last output (KroneckerFeatures.squared_norm).
  double squared_norm() const { return psi_.squaredNorm() * slots_.squaredNorm(); }

  // Copies of the last output's factors psi (M,) and u (S,) (for tests and the Python path's objects).
  bp::object psi() const { return copy_of(psi_); }
  bp::object slots() const { return copy_of(slots_); }

 private:
  // weights += phi a^T (rows i M + j += u (a_i psi_j)); returns |weights|^2 after it, summed in the same pass.
  double rank_one(double* weights, const Eigen::Ref<const Vector>& a) {
    const Eigen::Index n = n_, M = nodes_ + 1, S = slots_.size();
    for (Eigen::Index i = 0; i < n; ++i)  // (a x psi)_ij, row i M + j's factor: dger's products on (a x psi)
      factors_.segment(i * M, M) = psi_ * a[i];
#ifdef FFSR_HAVE_AVX2_PATH
    if (wide_) return rank_one_avx2(weights, slots_.data(), factors_.data(), n * M, S);
#endif
    double squares = 0.0;
    for (Eigen::Index r = 0; r < n * M; ++r) {
      Eigen::Map<Vector> row(weights + r * S, S);
      row += slots_ * factors_[r];   // u_k (a_i psi_j)
      squares += row.squaredNorm();  // the row while it is in cache: no second pass
    }
    return squares;
  }

  // psi(q) and the slots u: RBFNetwork.__call__ and StructuredRegressor.signals, number by number.
  void features(const Eigen::Map<Vector>& q, const Eigen::Map<Vector>& dq, const Eigen::Map<Vector>& dq_r,
                const Eigen::Map<Vector>& ddq_r) {
    const Eigen::Index n = n_;
    x_ = q.cwiseProduct(inv_scale_);
    for (Eigen::Index j = 0; j < nodes_; ++j) {
      double sum = 0.0;
      for (Eigen::Index d = 0; d < n; ++d) {
        const double diff = x_[d] - centres_(j, d);
        sum += diff * diff;
      }
      psi_[j] = std::exp(sum * minus_inv_w2_[j]);
    }
    slots_.head(n) = ddq_r.cwiseProduct(inv_a_);
    x_ = dq.cwiseProduct(inv_v_);
    w_ = dq_r.cwiseProduct(inv_v_);
    for (Eigen::Index i = 0; i < n; ++i)
      for (Eigen::Index k = 0; k < n; ++k) slots_[n + i * n + k] = x_[i] * w_[k];
  }

  // The buffer of the weights (F, n) in the law's layout (header comment), or ValueError.
  double* weights_of(const bp::object& theta, bool write) const {
    const Eigen::Index F = (nodes_ + 1) * slots_.size();
    auto* a = reinterpret_cast<PyArrayObject*>(theta.ptr());
    require(PyArray_Check(theta.ptr()) && PyArray_TYPE(a) == NPY_DOUBLE && PyArray_NDIM(a) == 2 &&
                PyArray_DIMS(a)[0] == F && PyArray_DIMS(a)[1] == n_ && PyArray_IS_F_CONTIGUOUS(a) &&
                PyArray_ISALIGNED(a) && PyArray_ISNOTSWAPPED(a) && (!write || PyArray_ISWRITEABLE(a)),
            "KroneckerNetwork: theta must be a float64 (F, n) array with theta.T C-contiguous (and writeable to "
            "update)");
    return static_cast<double*>(PyArray_DATA(a));
  }

  static bp::object copy_of(const Vector& v) {
    bp::object out = new_array(v.size());
    vector_of(out, v.size()) = v;
    return out;
  }

  const RowMatrix centres_;
  const Vector inv_scale_, minus_inv_w2_, inv_a_, inv_v_;
  const Eigen::Index n_, nodes_;
  Vector psi_, slots_, x_, w_, rows_, factors_, eta_, gains_;
  bool wide_ = false;
  Vector normalization_, eta_over_nu_;
  bool per_joint_ = false;
  double nu_min_ = 0.0, nu_max_ = 0.0, gain_ = 0.0, theta_max_ = 0.0;
  int modification_ = 0;
};

}  // namespace ffsr
