r"""Array primitives that let one implementation of a control law run one run or a batch of runs.

A law written with these works on a joint vector ``x`` ``(n,)`` (one run, the single-run
simulator) and on ``(B, n)`` (``B`` runs advanced together, :func:`ffsr_pin.sim.batch.simulate_batch`):
per-run scalars are Python floats for one run and ``(B,)`` arrays for a batch. For one run each
primitive takes the cheap scalar path (a dot product and ``float``), so the single-run law pays no
price for being batchable; for a batch it reduces over the last axis. Nothing here reduces ACROSS
runs: run ``b``'s numbers never depend on run ``c``'s.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def is_scalar(value: Any) -> bool:
    """A per-run value of ONE run (a number, a 0-d array), not one per run of a batch (cheaper than ``np.ndim``)."""
    return not isinstance(value, np.ndarray) or value.ndim == 0


def squared_norm(x: np.ndarray) -> Any:
    r""":math:`\lVert x\rVert^2` over the last axis: a float for ``(n,)``, ``(B,)`` for ``(B, n)``."""
    if x.ndim == 1:
        return float(x @ x)
    return np.einsum("...i,...i->...", x, x)


def norm(x: np.ndarray) -> Any:
    r""":math:`\lVert x\rVert` over the last axis (see :func:`squared_norm`)."""
    if x.ndim == 1:
        return math.sqrt(float(x @ x))
    return np.sqrt(np.einsum("...i,...i->...", x, x))


def max_abs(x: np.ndarray) -> Any:
    r""":math:`\lVert x\rVert_\infty` over the last axis: a float for ``(n,)``, ``(B,)`` for ``(B, n)``."""
    if x.ndim == 1:
        return float(np.abs(x).max())
    return np.abs(x).max(axis=-1)


def apply_gain(G: np.ndarray, x: np.ndarray) -> np.ndarray:
    r""":math:`G x` for a gain ``G`` ``(n, n)`` and ``x`` ``(n,)`` or ``(B, n)`` (row ``b``: :math:`G x_b`)."""
    if x.ndim == 1:
        return G @ x
    return x @ G.T


def matvec(M: np.ndarray, x: np.ndarray) -> np.ndarray:
    r""":math:`M x` for ``M`` ``(n, n)`` and ``x`` ``(n,)``, or per run for ``M`` ``(B, n, n)``, ``x`` ``(B, n)``."""
    if x.ndim == 1:
        return M @ x
    return np.matmul(M, x[..., None])[..., 0]


def per_run(value: Any, trailing: int) -> Any:
    """A per-run scalar (float, or ``(B,)``) shaped to broadcast against arrays with ``trailing`` more axes."""
    if is_scalar(value):
        return value
    return np.reshape(value, np.shape(value) + (1,) * trailing)


def maximum(a: Any, b: Any) -> Any:
    """The larger of per-run scalars (floats stay floats)."""
    if is_scalar(a) and is_scalar(b):
        return max(float(a), float(b))
    return np.maximum(a, b)


def minimum(a: Any, b: Any) -> Any:
    """The smaller of per-run scalars (floats stay floats)."""
    if is_scalar(a) and is_scalar(b):
        return min(float(a), float(b))
    return np.minimum(a, b)


def choose(condition: Any, if_true: Any, if_false: Any) -> Any:
    """``if_true`` where the per-run ``condition`` holds, else ``if_false`` (a plain branch for one run)."""
    if is_scalar(condition):
        return if_true if condition else if_false
    trailing = max(np.ndim(if_true), np.ndim(if_false)) - np.ndim(condition)
    return np.where(per_run(condition, trailing), if_true, if_false)


def broadcast_rows(x: np.ndarray, like: np.ndarray) -> np.ndarray:
    """``x`` ``(n,)`` (shared by the runs, e.g. the desired path) broadcast to the shape of ``like``."""
    return x if x.shape == like.shape else np.broadcast_to(x, like.shape)
