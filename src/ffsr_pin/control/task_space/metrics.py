"""Figures of merit of a task-space run (the floors of ``docs/task-space.md``).

They read the arrays a task-space controller logs (``ee_position``, ``ee_position_ref``,
optionally ``ee_rotation``/``ee_rotation_ref``) and the base motion every result holds.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from ...exceptions import ConfigurationError
from ...results import SimulationResult


def base_rotation_angle(result: SimulationResult) -> np.ndarray:
    """Angle ``(T,)`` [rad] of the base attitude relative to its initial one (``|log(R_0^T R(t))|``)."""
    quats = result["base_quaternion"]
    R0 = pin.Quaternion(quats[0]).toRotationMatrix()
    return np.array([np.linalg.norm(pin.log3(R0.T @ pin.Quaternion(q).toRotationMatrix())) for q in quats])


#: The first fraction of a task-space run left out of its ``*_settled`` figures (and of the floor of its error plots).
SETTLE_FRACTION = 0.3


def task_summary(result: SimulationResult, *, settle_fraction: float = SETTLE_FRACTION) -> dict[str, Any]:
    """End-effector error, base translation and rotation, EE travel and torque of a task-space run.

    Args:
        settle_fraction: the first fraction of the run left out of the ``*_settled`` figures
            (0.3: "over the last 70 % of the run").

    Returns:
        ``ee_error_max`` / ``ee_error_max_settled`` / ``ee_error_rms_settled`` [m] (Euclidean norm of
        ``ee_position_ref - ee_position``), ``ee_orientation_error_max_settled`` [rad] (if controlled),
        ``ee_travel`` [m] (largest distance from the initial EE position), ``base_translation`` [m],
        ``base_rotation`` [rad] (largest over the run), ``max_torque`` [N m] (largest ``|tau_i|``).

    Raises:
        ConfigurationError: the result has no ``ee_position``/``ee_position_ref``.
    """
    if "ee_position" not in result or "ee_position_ref" not in result:
        raise ConfigurationError("task_summary needs arrays 'ee_position' and 'ee_position_ref' "
                                 "(run a task-space controller)")
    t, p, p_ref = result["t"], result["ee_position"], result["ee_position_ref"]
    error = np.linalg.norm(p_ref - p, axis=1)
    settled = t >= t[0] + settle_fraction * (t[-1] - t[0])
    out: dict[str, Any] = {
        "ee_error_max": float(error.max()),
        "ee_error_max_settled": float(error[settled].max()),
        "ee_error_rms_settled": float(np.sqrt(np.mean(error[settled] ** 2))),
        "ee_travel": float(np.linalg.norm(p - p[0], axis=1).max()),
        "base_translation": float(np.linalg.norm(result["base_position"] - result["base_position"][0], axis=1).max()),
        "base_rotation": float(base_rotation_angle(result).max()),
        "max_torque": float(np.abs(result["tau"]).max()),
        "settle_fraction": settle_fraction,
    }
    if "ee_rotation_ref" in result and np.isfinite(result["ee_rotation_ref"]).all():
        R, R_ref = result["ee_rotation"], result["ee_rotation_ref"]
        angle = np.array([np.linalg.norm(pin.log3(a @ b.T)) for a, b in zip(R_ref, R, strict=True)])
        out["ee_orientation_error_max_settled"] = float(angle[settled].max())
    return out
