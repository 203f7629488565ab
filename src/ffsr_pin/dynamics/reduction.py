r"""Momentum reduction of free-floating dynamics: :math:`M^*`, :math:`C^*`, :math:`J^*`.

This is the only module where the reduced physics is written. Every function
takes a Pinocchio ``model`` with a free-flyer root (``nv = 6 + n``), a matching
``data``, the full configuration ``q_full`` of shape ``(nq,)`` (base position,
base quaternion ``[x, y, z, w]``, joints) and joint rates ``dq`` of shape
``(n,)``. Inputs are assumed validated (see :class:`ffsr_pin.SpaceRobot` for the
checked public face).

Partition of the joint-space inertia :math:`H` of ``pin.crba``:

.. math::

    H = \begin{bmatrix} H_b & H_{bm} \\ H_{bm}^T & H_m \end{bmatrix},\quad
    X = H_b^{-1} H_{bm} \in \mathbb{R}^{6\times n},\quad
    S = \begin{bmatrix} -X \\ I_n \end{bmatrix}.

The first six rows of :math:`H v` are the system's spatial momentum
:math:`h_b` about the base origin, expressed in the base frame (Pinocchio's
free-flyer velocity ``v[:6]`` is the base twist ``[linear; angular]`` in the
LOCAL base frame). With :math:`h_b = 0`, :math:`v = S \dot q`,
:math:`M^* = S^T H S = H_m - H_{bm}^T X` and
:math:`C^* = S^T C(q, S\dot q) S`, where ``pin.computeCoriolisMatrix`` gives
:math:`C` with :math:`\dot H = C + C^T`.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin
from scipy.linalg.blas import dtrsm
from scipy.linalg.lapack import dposv, dpotrf

from ..exceptions import SingularInertiaError


def _factor(model: pin.Model, data: pin.Data, q_full: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Run ``crba`` and factor :math:`H = L L^T` (base rows first); returns ``(H, L)``, both ``(nv, nv)``.

    With :math:`L = [[L_b, 0], [L_{mb}, L_m]]`: :math:`H_b = L_b L_b^T`,
    :math:`H_{bm} = L_b L_{mb}^T`, and the Schur complement of :math:`H_b` is
    :math:`M^* = H_m - H_{bm}^T H_b^{-1} H_{bm} = L_m L_m^T`. One LAPACK call
    gives both the reduction and a check that :math:`H_b` is invertible.
    """
    H = pin.crba(model, data, q_full)
    L, info = dpotrf(H, lower=1)
    if info != 0:
        part = "base inertia H_b" if info <= 6 else "joint-space inertia H"
        raise SingularInertiaError(
            f"the {part} is singular or not positive definite at this state (Cholesky failed at pivot {info}); "
            "the system has no well-defined momentum reduction"
        )
    return H, L


def _coupling(L: np.ndarray) -> np.ndarray:
    r""":math:`X = H_b^{-1} H_{bm} = L_b^{-T} L_{mb}^T` ``(6, n)`` from the factor of :func:`_factor`
    (computed as :math:`X^T = L_{mb} L_b^{-1}`, one right-side triangular solve)."""
    return dtrsm(1.0, L[:6, :6], L[6:, :6], side=1, lower=1).T


def _basis_transpose(L: np.ndarray) -> np.ndarray:
    r""":math:`S^T = [-X^T, I_n]` ``(n, 6 + n)``: the triangular solve writes :math:`-X^T` directly."""
    n = L.shape[0] - 6
    return np.concatenate((dtrsm(-1.0, L[:6, :6], L[6:, :6], side=1, lower=1), _identity(n)), axis=1)


def _inertia_blocks(
    model: pin.Model, data: pin.Data, q_full: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(H, X)``: the joint-space inertia ``(nv, nv)`` and :math:`X = H_b^{-1} H_{bm}` ``(6, n)``."""
    H, L = _factor(model, data, q_full)
    return H, _coupling(L)


def _reduced_inertia(L: np.ndarray) -> np.ndarray:
    r""":math:`M^* = L_m L_m^T` ``(n, n)``: exactly symmetric (NumPy computes ``A @ A.T`` with ``syrk``)."""
    Lm = L[6:, 6:]
    return Lm @ Lm.T


@lru_cache(maxsize=32)
def _identity(n: int) -> np.ndarray:
    """A read-only ``(n, n)`` identity (cached: the reduction runs once per control step)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def base_twist_from_momentum(
    X: np.ndarray, dq: np.ndarray, H_b_solve_momentum: np.ndarray | None
) -> np.ndarray:
    r"""Base twist :math:`v_b = H_b^{-1} h_b - X \dot q` ``(6,)`` (LOCAL base frame).

    ``H_b_solve_momentum`` is :math:`H_b^{-1} h_b` (``None`` for zero momentum).
    """
    vb = -(X @ dq)
    if H_b_solve_momentum is not None:
        vb += H_b_solve_momentum
    return vb


def momentum_in_base_frame(model: pin.Model, data: pin.Data, q_full: np.ndarray,
                           momentum_world: np.ndarray) -> np.ndarray:
    r"""Express a world-frame spatial momentum in the base frame.

    Args:
        momentum_world: ``(6,)`` ``[p; L]``, linear momentum [kg m/s] and angular
            momentum about the WORLD origin [kg m^2/s], in world axes.

    Returns:
        ``(6,)`` the same momentum about the base origin in base axes,
        i.e. the first six rows of :math:`H v`.
    """
    oMb = pin.XYZQUATToSE3(q_full[:7])
    return oMb.actInv(pin.Force(momentum_world)).vector


def momentum_in_world_frame(q_full: np.ndarray, momentum_base: np.ndarray) -> np.ndarray:
    """Inverse of :func:`momentum_in_base_frame`: base-frame ``(6,)`` -> world-frame ``(6,)``."""
    oMb = pin.XYZQUATToSE3(q_full[:7])
    return oMb.act(pin.Force(momentum_base)).vector


def _momentum_term(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, H: np.ndarray,
    momentum_world: np.ndarray | None,
) -> np.ndarray | None:
    """:math:`H_b^{-1} h_b` for a world-frame momentum, or ``None`` when it is zero/absent."""
    if momentum_world is None or not np.any(momentum_world):
        return None
    h_b = momentum_in_base_frame(model, data, q_full, momentum_world)
    _, y, _ = dposv(H[:6, :6], h_b, lower=0)
    return np.asarray(y)


def full_velocity(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, dq: np.ndarray,
    momentum_world: np.ndarray | None = None,
) -> np.ndarray:
    r"""Full velocity :math:`v = [v_b; \dot q]` ``(6 + n,)`` for joint rates and a momentum."""
    H, X = _inertia_blocks(model, data, q_full)
    vb = base_twist_from_momentum(X, dq, _momentum_term(model, data, q_full, H, momentum_world))
    return np.concatenate([vb, dq])


def generalized_inertia(model: pin.Model, data: pin.Data, q_full: np.ndarray) -> np.ndarray:
    r"""Generalized inertia matrix :math:`M^*(q) = H_m - H_{bm}^T H_b^{-1} H_{bm}` ``(n, n)`` [SI]."""
    return _reduced_inertia(_factor(model, data, q_full)[1])


def generalized_inertia_and_coriolis(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, dq: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r""":math:`(M^*(q), C^*(q, \dot q))`, both ``(n, n)``, from one ``crba`` and one Coriolis call.

    Zero momentum: the Coriolis matrix is taken at :math:`v = S \dot q` and
    reduced as :math:`C^* = S^T C S` with :math:`S = [-X; I]`.
    """
    _, L = _factor(model, data, q_full)
    ST = _basis_transpose(L)
    C = pin.computeCoriolisMatrix(model, data, q_full, dq @ ST)
    return _reduced_inertia(L), ST @ C @ ST.T


def reduced_bias(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, dq: np.ndarray,
    momentum_world: np.ndarray | None = None,
) -> np.ndarray:
    r"""Reduced bias :math:`c^* = c_m - H_{bm}^T H_b^{-1} c_b` ``(n,)`` [N m].

    :math:`c = \mathrm{rnea}(q, v, 0)` at the TRUE full velocity :math:`v` for the
    given world-frame momentum (zero by default). For zero momentum it equals
    :math:`C^* \dot q`; for nonzero momentum the matrix form does not hold but
    this vector form does: :math:`M^* \ddot q + c^* + d = \tau`.
    """
    H, X = _inertia_blocks(model, data, q_full)
    vb = base_twist_from_momentum(X, dq, _momentum_term(model, data, q_full, H, momentum_world))
    v = np.concatenate([vb, dq])
    c = pin.rnea(model, data, q_full, v, np.zeros(model.nv))
    return c[6:] - X.T @ c[:6]


def forward_dynamics(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, dq: np.ndarray,
    tau: np.ndarray, momentum_world: np.ndarray | None = None,
) -> np.ndarray:
    r"""Joint accelerations :math:`\ddot q` ``(n,)`` [rad/s^2 or m/s^2] of the free-floating system.

    Pinocchio's ABA on the full system with velocity :math:`v = [v_b; \dot q]`
    for the given momentum and generalized force :math:`[0_6; \tau]`.
    """
    v = full_velocity(model, data, q_full, dq, momentum_world)
    u = np.concatenate([np.zeros(6), tau])
    return pin.aba(model, data, q_full, v, u)[6:]


def generalized_jacobian(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, frame_id: int,
    reference_frame: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED,
) -> np.ndarray:
    r"""Generalized Jacobian :math:`J^* = J_m - J_b H_b^{-1} H_{bm}` ``(6, n)`` of a frame.

    Maps joint rates to the frame's twist ``[linear; angular]`` along
    zero-momentum motion, expressed in ``reference_frame``.
    """
    _, X = _inertia_blocks(model, data, q_full)
    J = pin.computeFrameJacobian(model, data, q_full, frame_id, reference_frame)
    return J[:, 6:] - J[:, :6] @ X


def base_jacobian(model: pin.Model, data: pin.Data, q_full: np.ndarray) -> np.ndarray:
    r"""Base Jacobian at zero momentum :math:`J_b^* = -X = -H_b^{-1} H_{bm}` ``(6, n)``.

    :math:`v_b = J_b^* \dot q` is the base twist ``[linear; angular]`` in the LOCAL base frame
    along zero-momentum motion; its angular rows ``[3:6]`` are the base's angular coupling that
    reaction-null-space motion annihilates.
    """
    return -_inertia_blocks(model, data, q_full)[1]


class TaskSpaceTerms:
    r"""The reduced quantities a task-space law needs at one state, from one ``crba`` and one ``rnea``.

    Attributes:
        M: :math:`M^*` ``(n, n)``.
        bias: :math:`c^* = c_m - X^T c_b` ``(n,)`` [N m] at the given full velocity, so that
            :math:`M^*\ddot q + c^* = \tau` (any momentum).
        base_jacobian: :math:`J_b^* = -X` ``(6, n)`` (LOCAL base frame).
        jacobians: per requested frame, :math:`J^*` ``(6, n)``.
        drifts: per requested frame, the frame's classical acceleration ``(6,)`` when
            :math:`\ddot q = 0`, i.e. :math:`\dot J^*\dot q` (plus the momentum's share), so that
            :math:`\ddot x = J^*\ddot q + \text{drift}` exactly.
    """

    __slots__ = ("M", "base_jacobian", "bias", "drifts", "jacobians")

    def __init__(self, M: np.ndarray, bias: np.ndarray, base_jacobian: np.ndarray,
                 jacobians: list[np.ndarray], drifts: list[np.ndarray]) -> None:
        self.M, self.bias, self.base_jacobian = M, bias, base_jacobian
        self.jacobians, self.drifts = jacobians, drifts


def task_space_terms(
    model: pin.Model, data: pin.Data, q_full: np.ndarray, v: np.ndarray, frame_ids: list[int],
    reference_frame: pin.ReferenceFrame = pin.LOCAL_WORLD_ALIGNED,
) -> TaskSpaceTerms:
    r""":math:`M^*`, :math:`c^*`, :math:`J_b^*` and each frame's :math:`J^*` and drift at ``(q_full, v)``.

    The drift: with no force on the base the first six rows of :math:`H\dot v + c = [0; \tau]` give
    :math:`\dot v_b = -X\ddot q - H_b^{-1} c_b`; at :math:`\ddot q = 0` the frame's classical
    acceleration (Pinocchio's ``forwardKinematics`` with :math:`a = [-H_b^{-1}c_b; 0]`) is the drift.
    """
    H, L = _factor(model, data, q_full)
    X = _coupling(L)
    c = pin.rnea(model, data, q_full, v, np.zeros(model.nv))
    _, base_acc, _ = dposv(H[:6, :6], -c[:6], lower=0)
    a = np.zeros(model.nv)
    a[:6] = base_acc
    pin.computeJointJacobians(model, data, q_full)  # first: it runs a position-only forward pass
    pin.forwardKinematics(model, data, q_full, v, a)
    pin.updateFramePlacements(model, data)
    jacobians, drifts = [], []
    for frame_id in frame_ids:
        J = pin.getFrameJacobian(model, data, frame_id, reference_frame)
        jacobians.append(J[:, 6:] - J[:, :6] @ X)
        drifts.append(pin.getFrameClassicalAcceleration(model, data, frame_id, reference_frame).vector.copy())
    return TaskSpaceTerms(_reduced_inertia(L), c[6:] - X.T @ c[:6], -X, jacobians, drifts)
