"""The single gate for array arguments: shape and finiteness of vectors, and gains as SPD matrices."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..exceptions import ConfigurationError, NonFiniteError, ShapeError


def as_vector(value: object, size: int, argument: str) -> np.ndarray:
    """Return ``value`` as a finite float vector of shape ``(size,)``.

    Raises:
        ShapeError: wrong shape (the message names ``argument``).
        NonFiniteError: NaN or inf inside.
    """
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ShapeError(argument, (size,), ()) from None
    if array.shape != (size,):
        raise ShapeError(argument, (size,), tuple(array.shape))
    if not np.isfinite(array).all():
        raise NonFiniteError(argument, int(np.flatnonzero(~np.isfinite(array))[0]))
    return array


def is_checked_vector(value: Any, size: int) -> bool:
    """``True`` when ``value`` is already what :func:`as_vector` returns unchanged: a finite float64 array
    of shape ``(size,)`` (a short path for per-step calls: about 0.5 us against 1.5 us for the full check,
    which runs, and names the problem, whenever this says ``False``; a huge finite vector whose ``v . v``
    overflows just takes the full check)."""
    return (type(value) is np.ndarray and value.dtype.char == "d" and value.shape == (size,)
            and math.isfinite(value.dot(value)))


def as_matrix_gain(value: object, size: int, argument: str) -> np.ndarray:
    """Return a gain given as a scalar, a ``(size,)`` diagonal or a ``(size, size)`` matrix.

    The result is a ``(size, size)`` symmetric positive-definite matrix.

    Raises:
        ShapeError, NonFiniteError, ConfigurationError: naming ``argument``.
    """
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.ndim == 1:
        array = np.diag(as_vector(array, size, argument))
    if array.shape != (size, size):
        raise ShapeError(argument, (size, size), tuple(array.shape))
    if not np.isfinite(array).all():
        raise NonFiniteError(argument, "matrix")
    if not np.allclose(array, array.T):
        raise ConfigurationError(f"gain {argument!r} must be symmetric")
    if np.linalg.eigvalsh(array)[0] <= 0.0:
        raise ConfigurationError(f"gain {argument!r} must be positive definite")
    return array
