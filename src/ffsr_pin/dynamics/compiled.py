r"""The compiled dynamics backend: Pinocchio's C++ algorithms on the ``pin.Model`` itself, one call each.

For small robots the cost of the pure-Python backend
(:class:`ffsr_pin.dynamics.backend.PythonBackend`) is the number of Python-level calls
(about 0.4 us per Pinocchio call, 0.3-1 us per small NumPy call), not the
arithmetic. ``_kernel/kernel.cpp`` runs the same sequence of Pinocchio
algorithms (``crba``, ``computeCoriolisMatrix``, ``aba``, ``integrate``,
``computeCentroidalMomentum``, and the task-space observation's ``rnea``, ``computeJointJacobians``,
``forwardKinematics`` and frame terms) in one C++ call per operation, with the
reduction's linear algebra (a Cholesky factor, two triangular products) in
Eigen and the plant step's coefficients handed over from Python
(:class:`ffsr_pin.dynamics.backend.StepCoefficients`).

This module is the adapter: :class:`CompiledBackend` implements
:class:`~ffsr_pin.dynamics.backend.DynamicsBackend` over the compiled module,
which :mod:`ffsr_pin.dynamics.kernel_build` builds and caches. A robot gets it
by name (``SpaceRobot(model, backend="compiled")``, or ``"auto"``) through
:mod:`ffsr_pin.dynamics.registry`; :func:`compiled_backend` says why when it
cannot.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from ..disturbances import NativeLoad, native_load
from ..exceptions import KernelUnavailableError
from ..validation import as_vector
from . import configuration, kernel_build
from .backend import BatchStepper, DynamicsBackend, PythonBatchStepper, StepCoefficients, Stepper
from .wrenches import WrenchSet


class CompiledStepper:
    """A plant's step in one C++ call (:class:`ffsr_pin.dynamics.backend.Stepper`); ``step`` is the C++ method.

    ``wrenches`` (:class:`ffsr_pin.dynamics.wrenches.WrenchSet`): the C++ step transforms them into Pinocchio's
    ``fext`` at each stage's true configuration; their values come from ``WrenchSet.values`` (one
    callback per stage), or once when they are all constant.

    Attributes:
        native_load: the joint load's :class:`~ffsr_pin.disturbances.NativeLoad`, which the C++ step evaluates
            itself (no Python call per stage), or ``None``.
        joint_load: which path the load takes: ``"native"``, ``"callback"`` (the Python load at every stage: a
            load with no native form) or ``"none"`` (no load).
    """

    def __init__(self, native: Any, wrenches: WrenchSet | None = None, *, native_load: NativeLoad | None = None,
                 joint_load: str = "none") -> None:
        self._native = native
        self.wrenches = wrenches
        self.native_load = native_load
        self.joint_load = joint_load
        if wrenches is not None:
            # the values once when constant (evaluated at binding), else per stage by the callback
            constant = np.array(wrenches.values(0.0, 1.0, np.zeros(0), np.zeros(0)) if wrenches.constant
                                else np.zeros((len(wrenches), 6)), dtype=float, order="C")
            native.set_wrenches(list(wrenches.frames), list(wrenches.world),
                                None if wrenches.constant else wrenches.values, constant)
        self.step = native.step  # no Python frame per step

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        self._native.set_coefficients(coefficients.tangent, coefficients.velocity, coefficients.offsets,
                                      coefficients.final)



class CompiledBackend:
    """:class:`ffsr_pin.dynamics.backend.DynamicsBackend` over a C++ copy of the ``pin.Model``; the methods are the
    C++ ones (no Python frame). One per robot; each plant gets its own :class:`CompiledStepper` over the
    same model."""

    name = "compiled"

    def __init__(self, module: ModuleType, model: pin.Model) -> None:
        self._module = module
        self.model = model
        n = model.nv - 6

        # The checks of the Python backend, called by C++ only for what is not already a finite float64
        # (n,) array (that it reads as it is): they raise the library's errors or return such an array.
        def coordinates(q: Any) -> np.ndarray:
            return np.ascontiguousarray(configuration.coordinates(model, q))

        def rates(dq: Any) -> np.ndarray:
            return np.ascontiguousarray(as_vector(dq, n, "dq"))

        self._native = module.Backend(model, coordinates, rates)
        self.inertia = self._native.inertia
        self.inertia_and_coriolis = self._native.inertia_and_coriolis
        self._observer = module.Observer(self._native)
        self.observation = self._observer.observe  # (M*, c*, J_b*, R_base, [frame terms]): one C++ call

    def centroidal(self, q_table: np.ndarray, v_table: np.ndarray) -> np.ndarray:
        # eigenpy returns a one-row matrix as a vector; the protocol's table is (N, 9)
        return np.reshape(self._native.centroidal(q_table, v_table), (len(q_table), 9))

    def inertia_and_coriolis_batch(self, q_table: np.ndarray, dq_table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = dq_table.shape[1]
        M, C = self._module.batch_inertia_and_coriolis(self._native, q_table, dq_table)
        return np.reshape(M, (-1, n, n)), np.reshape(C, (-1, n, n))

    def stepper(self, load: Any, wrenches: WrenchSet | None = None) -> CompiledStepper:
        """The plant's C++ step; a load with a native form (:func:`ffsr_pin.disturbances.native_load`) is
        evaluated in C++, any other by calling it at every stage (the stepper's ``joint_load`` says which)."""
        form = native_load(load, self.model.nv - 6)
        native = self._module.Stepper(self._native, None if form is not None else load)
        if form is not None:
            native.set_native_load(form.coefficients, form.widths)
        joint_load = "none" if load is None else "native" if form is not None else "callback"
        return CompiledStepper(native, wrenches, native_load=form, joint_load=joint_load)

    def batch_stepper(self, backends: Sequence[DynamicsBackend], steppers: Sequence[Stepper],
                      batched_load: Any) -> BatchStepper:
        """One C++ loop over the runs when every run is on this backend, else the runs' own steppers in turn (a
        batch mixing backends: each run still steps on its own). In the loop, the runs' loads are evaluated in
        C++ when each has a native form or none (their ``NativeLoad``), else by ``batched_load(t, q (B, n),
        dq (B, n)) -> (B, n)`` once per stage; the batch stepper's ``joint_load`` says which."""
        if any(b.name != self.name for b in backends):
            return PythonBatchStepper(list(steppers))
        models = [b.model for b in backends]
        paths = [getattr(s, "joint_load", "callback") for s in steppers]
        if "callback" in paths or "native" not in paths:
            return CompiledBatchStepper(self._module.BatchStepper(models, batched_load),
                                        "none" if batched_load is None else "callback")
        native = self._module.BatchStepper(models, None)
        zero = NativeLoad(np.zeros((4, self.model.nv - 6)), np.zeros(0))  # a run with no load: d = 0
        forms: list[NativeLoad] = [getattr(s, "native_load", None) or zero for s in steppers]
        native.set_native_loads([f.coefficients for f in forms], [f.widths for f in forms])
        return CompiledBatchStepper(native, "native")


class CompiledBatchStepper:
    """``B`` plants stepped in one C++ call (the interface of
    :class:`ffsr_pin.dynamics.backend.PythonBatchStepper`); the
    joint load is evaluated in C++ (``joint_load == "native"``: every run's ``NativeLoad``) or is one call per
    stage with ``(B, n)`` arrays (``"callback"``, :func:`ffsr_pin.disturbances.stacked_load`), or ``"none"``."""

    def __init__(self, native: Any, joint_load: str = "none") -> None:
        self._native = native
        self.joint_load = joint_load

    def set_coefficients(self, coefficients: StepCoefficients) -> None:
        self._native.set_coefficients(coefficients.tangent, coefficients.velocity, coefficients.offsets,
                                      coefficients.final)

    def step(self, t: float, Q: np.ndarray, V: np.ndarray, TAU: np.ndarray, active: np.ndarray,
             bound: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
        """``(Q', V', healthy (B,), all healthy)`` (see :class:`ffsr_pin.dynamics.backend.PythonBatchStepper`)."""
        Q_new, V_new, healthy, all_healthy = self._native.step(t, Q, V, TAU, active, bound)
        # eigenpy returns a one-row matrix as a vector: the tables keep their (B, .) shape
        return np.reshape(Q_new, Q.shape), np.reshape(V_new, V.shape), healthy, all_healthy


def compiled_backend(model: pin.Model) -> CompiledBackend:
    """The compiled backend for ``model`` (free-flyer root, zero gravity).

    Raises:
        KernelUnavailableError: the module cannot be built or loaded here, or it cannot take this model; the
            message says why.
    """
    if np.any(model.gravity.vector != 0.0):  # the plant step freezes the base in its stages
        raise KernelUnavailableError(f"the model {model.name!r} has a non-zero gravity (the compiled step needs "
                                     "zero gravity)")
    module = kernel_build.load_module()
    try:
        return CompiledBackend(module, model)
    except Exception as error:  # noqa: BLE001 - e.g. a pin.Model of another Pinocchio than the one built against
        raise KernelUnavailableError(f"it cannot take the model {model.name!r}: {error}") from None
