// The compiled dynamics backend of ffsr-pin: Pinocchio's C++ algorithms called on the pin.Model itself.
//
// Python calls into Pinocchio cost about 0.4 us each in binding overhead and small NumPy calls about
// 0.3-1 us, which for a two-link robot is several times the arithmetic. This module runs the sequence of
// Pinocchio calls of the pure-Python backend (ffsr_pin.dynamics.backend.PythonBackend) in one call each.
// It is one translation unit (one compile of Pinocchio's headers) made of headers of one concept each:
//   * numpy_interop.hpp: the argument types, the errors raised, every NumPy array made, read or checked;
//   * reduction.hpp, Backend(model): a copy of the pinocchio::Model with its own pinocchio::Data;
//     Backend.inertia(q), Backend.inertia_and_coriolis(q, dq) at joint coordinates q (n,) (crba, a
//     Cholesky factor of H, computeCoriolisMatrix at the zero-momentum velocity, C* = S^T C S), and
//     Backend.centroidal(q_table, v_table) -> (N, 9), the momentum log;
//   * observation.hpp, Observer(backend): the task-space observation at the full state in one call
//     (M*, c*, J_b*, and per frame its placement, twist, J* and drift);
//   * run_step.hpp: the step's coefficients (ffsr_pin.dynamics.backend.StepCoefficients, computed in
//     Python) and RunStep, the step's sequence of Pinocchio calls for one plant, its one C++ copy;
//   * native_load.hpp: NativeLoad, a joint load of one declared form (ffsr_pin.disturbances.NativeLoad)
//     evaluated in C++ instead of a Python call per stage;
//   * stepper.hpp, Stepper(backend, load): the plant step of one plant, with its joint load and external
//     wrenches on frames (ffsr_pin.dynamics.wrenches.WrenchSet);
//   * kronecker.hpp, KroneckerNetwork(...): the structured network's hot path of one run (the features
//     psi (x) u, theta^T phi, the rank-one weight update in place with its norm) in two calls;
//   * batch.hpp, BatchStepper(models, load): B plants (a campaign's perturbed models) stepped together,
//     stage by stage, so that the joint load is one Python call per stage for the batch; and
//     batch_inertia_and_coriolis(backend, Q, DQ): (M*, C*) of B states.
// Arguments are validated in Python before dispatch; the size checks only guard memory. The reduction's
// q, dq are checked once: what is already a finite float64 (n,) array is read as it is, anything else goes
// to the Python check handed to Backend (the library's messages and exceptions).
// ffsr_pin.dynamics.kernel_build compiles this file with the headers beside it (all of them are in the
// build's cache key).
#include "numpy_interop.hpp"

#include "batch.hpp"
#include "kronecker.hpp"
#include "observation.hpp"
#include "reduction.hpp"
#include "run_step.hpp"
#include "stepper.hpp"

using namespace ffsr;  // NOLINT: the module's one namespace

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
  bp::class_<Observer, boost::noncopyable>(
      "Observer", "The task-space observation of a Backend's model at a full state, in one call.",
      bp::init<const Backend&>(bp::arg("backend")))
      .def("observe", &Observer::observe, (bp::arg("q_full"), bp::arg("v"), bp::arg("frames")),
           "observe(q_full, v, frames) -> (M*, c*, J_b*, R_base, [(position, rotation, twist, J*, drift)])");
  bp::class_<Stepper, boost::noncopyable>(
      "Stepper", "The plant step over a Backend's model with its own buffers and joint load (callable or None).",
      bp::init<const Backend&, bp::object>((bp::arg("backend"), bp::arg("load"))))
      .def("set_coefficients", &Stepper::set_coefficients,
           (bp::arg("tangent"), bp::arg("velocity"), bp::arg("offsets"), bp::arg("final")),
           "the step's coefficients, computed in Python (ffsr_pin.dynamics.backend.StepCoefficients)")
      .def("set_native_load", &Stepper::set_native_load, (bp::arg("coefficients"), bp::arg("widths")),
           "the joint load as a NativeLoad (coefficients (4 + K, n), widths (K,)), evaluated in C++")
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
      .def("set_native_loads", &BatchStepper::set_native_loads, (bp::arg("coefficients"), bp::arg("widths")),
           "every run's joint load as a NativeLoad (lists of (4 + K, n) and (K,) arrays), evaluated in C++")
      .def("step", &BatchStepper::step,
           (bp::arg("t"), bp::arg("Q"), bp::arg("V"), bp::arg("TAU"), bp::arg("active"), bp::arg("bound")),
           "step(t, Q, V, TAU, active, bound) -> (Q', V', healthy, all_healthy)");
  bp::class_<KroneckerNetwork, boost::noncopyable>(
      "KroneckerNetwork", "The structured network's features, output and weight update of one run (kronecker.hpp).",
      bp::init<const CRowRef&, const CRef&, const CRef&, const CRef&, const CRef&>(
          (bp::arg("centres"), bp::arg("inv_scale"), bp::arg("minus_inv_w2"), bp::arg("inv_a"), bp::arg("inv_v"))))
      .def("output", &KroneckerNetwork::output,
           (bp::arg("theta"), bp::arg("q"), bp::arg("dq"), bp::arg("dq_r"), bp::arg("ddq_r")),
           "theta^T phi (n,) at (q, dq, dq_r, ddq_r); keeps psi(q) and the slots u")
      .def("add_outer", &KroneckerNetwork::add_outer, (bp::arg("theta"), bp::arg("a")),
           "theta += phi a^T in place (the last output's phi); returns |theta|_F^2 after it")
      .add_property("wide", &KroneckerNetwork::wide, &KroneckerNetwork::set_wide,
                    "the passes over the weights 4 doubles wide (AVX2, where the CPU has it)")
      .def("set_weight_law", &KroneckerNetwork::set_weight_law,
           (bp::arg("eta"), bp::arg("normalization"), bp::arg("per_joint"), bp::arg("modification"), bp::arg("gain"),
            bp::arg("theta_max")),
           "the constants of WeightLaw that step() runs (normalization (n,), per_joint: else one number repeated; "
           "modification: 0 none, 1 sigma, 2 e)")
      .def("step", &KroneckerNetwork::step, (bp::arg("theta"), bp::arg("s"), bp::arg("dt")),
           "WeightLaw.step_kronecker in place on the last output's features; returns |theta|_F after the projection")
      .def("squared_norm", &KroneckerNetwork::squared_norm, "|phi|^2 = |psi|^2 |u|^2 of the last output")
      .def("psi", &KroneckerNetwork::psi, "psi(q) (M,) of the last output (a copy)")
      .def("slots", &KroneckerNetwork::slots, "the slots u (S,) of the last output (a copy)");
  bp::def("batch_inertia_and_coriolis", &batch_inertia_and_coriolis,
          (bp::arg("backend"), bp::arg("Q"), bp::arg("DQ")), "((B, n n), (B, n n)): M*, C* per row");
}
