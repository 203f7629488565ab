r"""Gaussian radial-basis-function (RBF) networks, the paper's eq. (13).

A network holds ``p`` groups of ``m`` Gaussian nodes in an input space of
dimension ``d`` (``p = 1`` for one shared network, ``p = n`` for one network
per joint). For group ``i`` with input :math:`x_i \in \mathbb{R}^d`,

.. math::

    \varphi_{ij}(x_i) = \exp\!\left(-\frac{\lVert (x_i - c_{ij}) \oslash s\rVert^2}{\sigma_{ij}^2}\right),
    \qquad j = 1, \dots, m,

where :math:`c_{ij}` are the centres, :math:`\sigma_{ij} > 0` the widths and
:math:`s \in \mathbb{R}^d_{>0}` an optional per-component input scale
(normalization: centres and widths are expressed in scaled units). With
``bias=True`` a constant node :math:`\varphi_{i,m+1} = 1` is appended.

Evaluation is one fused numpy expression per call (no Python loop over nodes);
its cost is part of the controller's share of a closed-loop step, see
``docs/performance.md`` ("What limits further speed-up").

Helpers build centre sets: :func:`grid_centres` (a tensor grid over a box),
:func:`random_centres` (uniform in a box, seeded; the paper's literal
"(0, 0.01)") and :func:`spacing_widths` (widths proportional to the distance
to the nearest other centre).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import ConfigurationError, ShapeError

#: Largest node count a helper will build (a guard against grids over many dimensions).
MAX_NODES = 20000


class RBFNetwork:
    r"""``p`` groups of Gaussian RBF nodes, evaluated together.

    Args:
        centres: :math:`c`, ``(p, m, d)`` or ``(m, d)`` (then ``p = 1``), in
            scaled input units.
        widths: :math:`\sigma`, a positive scalar, ``(m,)`` or ``(p, m)``, in
            scaled input units.
        scale: :math:`s`, positive input scale ``(d,)`` (shared by the groups)
            or ``(p, d)`` (one per group), or ``None`` (ones).
        bias: append a constant node (output ``m + 1`` features per group).

    Attributes:
        groups, nodes, dim: ``p``, ``m``, ``d``.
        features: ``m`` (+1 with a bias node): the length of each group's output.
    """

    def __init__(self, centres: ArrayLike, widths: ArrayLike, *, scale: ArrayLike | None = None,
                 bias: bool = False) -> None:
        c = np.asarray(centres, dtype=float)
        if c.ndim == 2:
            c = c[None]
        if c.ndim != 3 or c.shape[1] < 1 or c.shape[2] < 1:
            raise ShapeError("centres", (-1, -1, -1), c.shape)
        p, m, d = c.shape
        w = np.broadcast_to(np.asarray(widths, dtype=float), (p, m)) if np.ndim(widths) < 2 \
            else np.asarray(widths, dtype=float)
        if w.shape != (p, m):
            raise ShapeError("widths", (p, m), w.shape)
        if not (np.isfinite(w).all() and (w > 0).all()):
            raise ConfigurationError("RBF widths must be finite and positive")
        if not np.isfinite(c).all():
            raise ConfigurationError("RBF centres must be finite")
        s = np.ones((p, d)) if scale is None else np.asarray(scale, dtype=float)
        if s.shape == (d,):
            s = np.broadcast_to(s, (p, d))
        if s.shape != (p, d):
            raise ShapeError("scale", (p, d), s.shape)
        if not (np.isfinite(s).all() and (s > 0).all()):
            raise ConfigurationError("RBF input scale must be finite and positive")
        self.centres = c.copy()
        self.widths = w.copy()
        self.scale = s.copy()
        self.bias = bool(bias)
        self.groups, self.nodes, self.dim = p, m, d
        self.features = m + int(self.bias)
        # Pre-scaled constants for the fused evaluation: -|x/s - c|^2 / sigma^2.
        self._inv_scale = (1.0 / s)[:, None, :]
        self._inv_w2 = 1.0 / w**2
        self._minus_inv_w2 = -self._inv_w2
        self._out = np.ones((p, self.features))

    def __call__(self, x: ArrayLike) -> np.ndarray:
        r"""Features :math:`\varphi` ``(p, features)`` for inputs ``x`` ``(p, d)`` (or ``(d,)`` when ``p = 1``);
        a batch of runs, ``x`` ``(B, p, d)``, gives ``(B, p, features)``."""
        x = np.asarray(x, dtype=float)
        if x.ndim <= 2:  # one run: in place where it can be (each NumPy call costs more than its numbers here)
            diff = x.reshape(self.groups, 1, self.dim) * self._inv_scale - self.centres
            exponent = np.einsum("pmd,pmd->pm", diff, diff)
            exponent *= self._minus_inv_w2  # -(|x/s - c|^2) / sigma^2, the same numbers as negating first
            out = self._out.copy()
            np.exp(exponent, out=out[:, : self.nodes])
            return out
        if x.shape[-2:] != (self.groups, self.dim):
            raise ShapeError("RBF input of a batch", (-1, self.groups, self.dim), x.shape)
        diff = x[..., :, None, :] * self._inv_scale - self.centres
        out = np.ones((*x.shape[:-2], self.groups, self.features))
        np.exp(-np.einsum("...pmd,...pmd->...pm", diff, diff) * self._inv_w2, out=out[..., : self.nodes])
        return out

    def __repr__(self) -> str:
        return (f"RBFNetwork(groups={self.groups}, nodes={self.nodes}, dim={self.dim}, "
                f"bias={self.bias})")


def grid_centres(low: ArrayLike, high: ArrayLike, points: int) -> np.ndarray:
    """A tensor grid of ``points`` per dimension over the box ``[low, high]`` ``(d,)``: ``(points**d, d)``.

    Raises:
        ConfigurationError: ``points < 1`` or more than :data:`MAX_NODES` nodes.
    """
    lo, hi = np.atleast_1d(np.asarray(low, dtype=float)), np.atleast_1d(np.asarray(high, dtype=float))
    if points < 1:
        raise ConfigurationError(f"grid points per dimension must be >= 1, got {points}")
    if points ** lo.size > MAX_NODES:
        raise ConfigurationError(f"a grid of {points}^{lo.size} nodes exceeds {MAX_NODES}; "
                                 "use fewer points, another input or centres along the trajectory")
    axes = [np.linspace(a, b, points) if points > 1 else np.array([(a + b) / 2]) for a, b in zip(lo, hi, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, lo.size)


def random_centres(rng: np.random.Generator, shape: tuple[int, ...], low: float = 0.0,
                   high: float = 0.01) -> np.ndarray:
    """Centres uniform in ``(low, high)``, of ``shape`` (e.g. ``(p, m, d)``), from the seeded ``rng``."""
    return rng.uniform(low, high, size=shape)


def spacing_widths(centres: np.ndarray, factor: float) -> np.ndarray:
    r"""Widths ``factor`` times each centre's distance to its nearest neighbour in its group.

    Args:
        centres: ``(p, m, d)``.
        factor: a positive multiplier (1-3 gives overlapping nodes).

    Returns:
        ``(p, m)``; a lone node (``m = 1``) gets width ``factor``.
    """
    if not factor > 0:
        raise ConfigurationError(f"width factor must be positive, got {factor}")
    c = np.asarray(centres, dtype=float)
    if c.shape[1] == 1:
        return np.full(c.shape[:2], float(factor))
    diff = c[:, :, None, :] - c[:, None, :, :]
    dist = np.sqrt((diff**2).sum(axis=-1))
    idx = np.arange(c.shape[1])
    dist[:, idx, idx] = np.inf
    nearest = dist.min(axis=2)
    positive = nearest[np.isfinite(nearest) & (nearest > 0)]
    floor = positive.min() if positive.size else 1.0
    return factor * np.maximum(nearest, floor)
