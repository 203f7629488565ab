r"""The network's regressors: maps from the controller's signals to the features :math:`\varphi` ``(p, F)``.

A regressor's output :math:`\hat f_{net} = \hat\theta^\top\varphi` ``(n,)`` uses weights
:math:`\hat\theta` ``(F, n)``: with ``p = 1`` every joint reads the same features; with ``p = n``
joint ``i`` reads row ``i`` (:func:`network_output`).

* :class:`RBFRegressor` -- a Gaussian RBF network (:class:`~ffsr_pin.control.rbf.RBFNetwork`, eq. (13))
  on one of the input maps of :data:`NN_INPUTS` (the paper's readings, ``docs/control-law.md`` (e)).
* :class:`StructuredRegressor` -- the structure of the dynamics in the spirit of Ge, Lee and Harris:
  since :math:`f = M^*(q)\ddot q_r + C^*(q,\dot q)\dot q_r` with :math:`C^*` linear in :math:`\dot q`,
  :math:`f_i = \sum_k M^*_{ik}(q)\ddot q_{r,k} + \sum_{jk} c_{ijk}(q)\dot q_j\dot q_{r,k}`. Each coefficient
  function of the ACTUAL :math:`q` is an RBF expansion on :math:`q` alone, so the features are
  :math:`\varphi = \psi(q)\otimes[\ddot q_r/a,\ (\dot q\otimes\dot q_r)/v^2,\ 1]` (a constant slot learns
  slow offsets such as a disturbance). Nothing depends on time or on the position along a path.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigurationError
from ..trajectories import Reference, Trajectory
from .batching import broadcast_rows
from .rbf import MAX_NODES, RBFNetwork, grid_centres, random_centres, spacing_widths

NN_INPUTS = ("per_joint", "shared", "desired")
CENTRE_PLACEMENTS = ("random", "grid", "trajectory")


def network_output(phi: np.ndarray, theta: np.ndarray) -> np.ndarray:
    r""":math:`\hat\theta^\top\varphi` ``(n,)`` [N m] for features ``phi`` ``(p, F)`` and weights
    ``theta`` ``(F, n)``; per run for a batch (``(B, p, F)``, ``(B, F, n)`` -> ``(B, n)``)."""
    if phi.ndim == 2:
        if phi.shape[0] == 1:
            return phi[0] @ theta
        return np.einsum("if,fi->i", phi, theta)
    if phi.shape[-2] == 1:  # a batch: phi (B, p, F), theta (B, F, n)
        return np.matmul(phi, theta)[..., 0, :]
    return np.einsum("...if,...fi->...i", phi, theta)


def _path_samples(trajectory: Trajectory, horizon: float, count: int = 2001) -> list[Reference]:
    return [trajectory.sample(float(t)) for t in np.linspace(0.0, horizon, count)]


class RBFRegressor:
    r"""An RBF network on one of the paper's input maps (``nn_input``).

    ``"per_joint"``: one network per joint on :math:`x_i = [e_i, \dot e_i, q_{di}, \dot q_{di}, \ddot q_{di}]`
    ``(n, 5)``; ``"shared"``: :math:`x = [q, \dot q, \dot q_r, \ddot q_r]` ``(1, 4n)``; ``"desired"``:
    :math:`x = [q_d, \dot q_d, \ddot q_d]` ``(1, 3n)``. The placement options are those of
    :class:`~ffsr_pin.control.adaptive_law.AdaptiveNNRobustController`.
    """

    def __init__(self, n: int, nn_input: str, centres: str | np.ndarray, nodes: int, width: float | None,
                 width_factor: float, bias: bool, normalize: bool | np.ndarray, error_scale: tuple[float, float],
                 trajectory: Trajectory | None, horizon: float, seed: int, random_range: tuple[float, float]) -> None:
        if nn_input not in NN_INPUTS:
            raise ConfigurationError(f"nn_input must be one of {NN_INPUTS}, got {nn_input!r}")
        self.n, self.nn_input = n, nn_input
        self.groups, self.dim = {"per_joint": (n, 5), "shared": (1, 4 * n), "desired": (1, 3 * n)}[nn_input]
        self.network = self._build(centres, nodes, width, width_factor, bias, normalize, error_scale, trajectory,
                                   horizon, seed, random_range)
        self.features = self.network.features

    def inputs(self, q: np.ndarray, dq: np.ndarray, e: np.ndarray, de: np.ndarray, dq_r: np.ndarray,
               ddq_r: np.ndarray, ref: Reference) -> np.ndarray:
        """The network input ``(p, d)`` (a batch: ``(B, p, d)``)."""
        if self.nn_input == "per_joint":
            rows = [broadcast_rows(x, e) for x in (ref.q, ref.dq, ref.ddq)]
            return np.stack([e, de, *rows], axis=-1)
        if self.nn_input == "shared":
            return np.concatenate([q, dq, dq_r, ddq_r], axis=-1)[..., None, :]
        return np.concatenate([broadcast_rows(x, q) for x in (ref.q, ref.dq, ref.ddq)], axis=-1)[..., None, :]

    def __call__(self, q: np.ndarray, dq: np.ndarray, e: np.ndarray, de: np.ndarray, dq_r: np.ndarray,
                 ddq_r: np.ndarray, ref: Reference) -> np.ndarray:
        """Features ``(p, F)`` (a batch: ``(B, p, F)``)."""
        return self.network(self.inputs(q, dq, e, de, dq_r, ddq_r, ref))

    def _desired_inputs(self, ref: Reference) -> np.ndarray:
        zero = np.zeros(self.n)
        return self.inputs(ref.q, ref.dq, zero, zero, ref.dq, ref.ddq, ref)

    def _build(self, centres: str | np.ndarray, nodes: int, width: float | None, width_factor: float, bias: bool,
               normalize: bool | np.ndarray, error_scale: tuple[float, float], trajectory: Trajectory | None,
               horizon: float, seed: int, random_range: tuple[float, float]) -> RBFNetwork:
        p, d = self.groups, self.dim
        rng = np.random.default_rng(seed)
        low, high = random_range
        path = None
        if (isinstance(centres, str) and centres == "trajectory") or (isinstance(normalize, bool) and normalize):
            if trajectory is None:
                raise ConfigurationError("trajectory: needed for centres='trajectory' and normalize=True")
            if trajectory.n != self.n:
                raise ConfigurationError(f"trajectory has {trajectory.n} joints, controller {self.n}")
            path = np.stack([self._desired_inputs(r) for r in _path_samples(trajectory, horizon)])  # (K, p, d)
        if isinstance(normalize, bool):
            if normalize:
                assert path is not None
                scale = np.abs(path).max(axis=0)  # (p, d)
                if self.nn_input == "per_joint":
                    scale[:, 0], scale[:, 1] = error_scale
                scale = np.where(scale > 1e-9, scale, 1.0)
            else:
                scale = np.ones((p, d))
        else:
            scale = np.asarray(normalize, dtype=float)
            if scale.shape[-1] != d or scale.ndim == 2 and scale.shape[0] not in (1, p):
                raise ConfigurationError(f"normalize: an explicit scale has shape {scale.shape}, expected ({d},) or "
                                         f"({p}, {d}) for nn_input = {self.nn_input!r}")
            scale = np.broadcast_to(scale, (p, d)).copy()
        if isinstance(centres, str):
            if centres == "random":
                c = random_centres(rng, (p, nodes, d), low, high)
            elif centres == "grid":
                c = np.broadcast_to(grid_centres(-np.ones(d), np.ones(d), nodes), (p, nodes**d, d)).copy()
            else:
                assert path is not None
                idx = np.linspace(0, path.shape[0] - 1, nodes, endpoint=nodes == 1).round().astype(int)
                c = np.transpose(path[idx], (1, 0, 2)) / scale[:, None, :]
        else:
            c = np.asarray(centres, dtype=float)
            c = c[None] if c.ndim == 2 else c
            if c.shape[-1] != d or c.shape[0] not in (1, p):
                raise ConfigurationError(f"centres: explicit centres have shape {np.shape(centres)}, expected "
                                         f"(m, {d}) or ({p}, m, {d}) for nn_input = {self.nn_input!r}")
            if c.shape[0] == 1 and p > 1:
                c = np.broadcast_to(c, (p, *c.shape[1:])).copy()
        if width is None:
            if isinstance(centres, str) and centres == "random":
                w = np.maximum(rng.uniform(low, high, size=c.shape[:2]), 1e-12)
            else:
                w = spacing_widths(c, width_factor)
        else:
            w = np.full(c.shape[:2], float(width))
        return RBFNetwork(c, w, scale=scale, bias=bias)


class StructuredRegressor:
    r"""Features :math:`\psi(q)\otimes[\ddot q_r/a,\ (\dot q\otimes\dot q_r)/v^2,\ 1]` ``(1, F)`` (module doc).

    Args:
        n: joints.
        low, high: the box of joint coordinates ``(n,)`` [rad] the centres of :math:`\psi` cover.
        points: centres per joint of a tensor grid over the box when ``points**n <= max_nodes``; else
            ``max_nodes`` centres uniform in the box (seeded).
        max_nodes: see ``points``.
        width_factor: widths = this x the nearest-centre distance (in units scaled by the box).
        acceleration_scale, velocity_scale: :math:`a` [rad/s^2] and :math:`v` [rad/s] ``(n,)``: the signals are
            divided by them so every slot is of order one.
        seed: the seed of random centres.

    Attributes:
        features: :math:`F = (m + 1)(n + n^2 + 1)`, ``m`` the centre count (``+1``: a constant node in :math:`\psi`).
    """

    groups = 1

    def __init__(self, n: int, low: np.ndarray, high: np.ndarray, *, points: int = 5, max_nodes: int = 64,
                 width_factor: float = 1.5, acceleration_scale: np.ndarray | float = 1.0,
                 velocity_scale: np.ndarray | float = 1.0, seed: int = 0) -> None:
        low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        if low.shape != (n,) or high.shape != (n,) or not (high > low).all():
            raise ConfigurationError(f"structured network: the box of q needs low < high, both ({n},)")
        if points < 1 or max_nodes < 1 or max_nodes > MAX_NODES:
            raise ConfigurationError("structured network: points and max_nodes must be >= 1 (max_nodes <= "
                                     f"{MAX_NODES})")
        self.n = n
        centre = 0.5 * (low + high)
        half = 0.5 * (high - low)
        if points**n <= max_nodes:
            unit = grid_centres(-np.ones(n), np.ones(n), points)
        else:
            unit = random_centres(np.random.default_rng(seed), (max_nodes, n), -1.0, 1.0)
        self.network = RBFNetwork(unit + centre / half, spacing_widths(unit[None], width_factor), scale=half,
                                  bias=True)
        self.acceleration_scale = np.broadcast_to(np.asarray(acceleration_scale, dtype=float), (n,)).copy()
        self.velocity_scale = np.broadcast_to(np.asarray(velocity_scale, dtype=float), (n,)).copy()
        if not ((self.acceleration_scale > 0).all() and (self.velocity_scale > 0).all()):
            raise ConfigurationError("structured network: signal scales must be positive")
        self.slots = n + n * n + 1
        self.features = self.network.features * self.slots
        self._inv_a = 1.0 / self.acceleration_scale
        self._inv_v = 1.0 / self.velocity_scale

    def signals(self, dq: np.ndarray, dq_r: np.ndarray, ddq_r: np.ndarray) -> np.ndarray:
        r"""The slot vector :math:`[\ddot q_r/a,\ (\dot q\otimes\dot q_r)/v^2,\ 1]` ``(n + n^2 + 1,)`` (a batch:
        ``(B, n + n^2 + 1)``)."""
        v = dq * self._inv_v
        if v.ndim == 1:
            return np.concatenate([ddq_r * self._inv_a, np.outer(v, dq_r * self._inv_v).ravel(), (1.0,)])
        batch = v.shape[:-1]
        products = (v[..., :, None] * (dq_r * self._inv_v)[..., None, :]).reshape(*batch, self.n * self.n)
        return np.concatenate([ddq_r * self._inv_a, products, np.ones((*batch, 1))], axis=-1)

    def __call__(self, q: np.ndarray, dq: np.ndarray, e: np.ndarray, de: np.ndarray, dq_r: np.ndarray,
                 ddq_r: np.ndarray, ref: Reference) -> np.ndarray:
        """Features ``(1, F)`` (a batch: ``(B, 1, F)``; ``e, de, ref`` unused: the input is the actual state and
        the reference rates)."""
        if q.ndim == 1:
            psi = self.network(q)[0]
            return np.multiply.outer(psi, self.signals(dq, dq_r, ddq_r)).reshape(1, -1)
        psi = self.network(q[:, None, :])[:, 0]  # (B, m + 1)
        slots = self.signals(dq, dq_r, ddq_r)  # (B, S)
        return (psi[:, :, None] * slots[:, None, :]).reshape(len(q), 1, -1)

    @classmethod
    def for_trajectory(cls, n: int, trajectory: Trajectory, horizon: float, *, margin: float = 0.3,
                       **options: object) -> StructuredRegressor:
        """Box = the range of :math:`q_d` over ``[0, horizon]`` widened by ``margin`` [rad] each side; signal
        scales = the largest :math:`|\\ddot q_d|`, :math:`|\\dot q_d|` there (floored at 0.1): magnitudes, not
        positions along the path."""
        if trajectory.n != n:
            raise ConfigurationError(f"trajectory has {trajectory.n} joints, controller {n}")
        path = _path_samples(trajectory, horizon, 1001)
        qs = np.array([r.q for r in path])
        dqs = np.abs([r.dq for r in path]).max(axis=0)
        ddqs = np.abs([r.ddq for r in path]).max(axis=0)
        return cls(n, qs.min(axis=0) - margin, qs.max(axis=0) + margin, acceleration_scale=np.maximum(ddqs, 0.1),
                   velocity_scale=np.maximum(dqs, 0.1), **options)  # type: ignore[arg-type]
