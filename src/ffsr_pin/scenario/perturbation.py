r"""Uncertainty of a scenario: seeded samples of a perturbed TRUE plant, disturbance, initial state and sensor.

An :class:`Uncertainty` states the spread of every uncertain quantity; a
:class:`Sample` is one draw of it, and depends only on ``(seed, index)``
(``np.random.default_rng([seed, index])``), never on the order in which
samples are drawn or on the number of workers drawing them.

What a sample changes, and what it leaves alone:

* The TRUE plant: a copy of ``scenario.robot.model`` whose moving bodies
  (the base, joint 1, and every link, joints ``2 ..``) get new inertias,
  rebuilt into a new :class:`~ffsr_pin.model.robot.SpaceRobot`, which checks its
  physical validity. The controller's nominal model (``scenario.nominal``)
  is never touched.
* Inertias stay physical by construction. A body's rotational inertia about
  its centre of mass, :math:`I_c = R\,\mathrm{diag}(\lambda)\,R^T`, is
  written through its principal second moments of mass
  :math:`s_i = \int x_i^2\,dm = (\lambda_j + \lambda_k - \lambda_i)/2 \ge 0`
  (the triangle inequality is exactly :math:`s \ge 0`). A sample scales
  :math:`s_i \leftarrow s_i\,(m'/m)(1 + u_i)` with :math:`u_i \in [-r, r]`,
  :math:`r < 1`, and rebuilds :math:`\lambda_i = s_j + s_k`: the result is
  positive definite and obeys the triangle inequality whenever the original
  does. Mass: :math:`m' = m (1 + u_m)`. Centre of mass:
  :math:`c' = c + \|c\|\,u_c`, :math:`u_c \in [-r, r]^3` (a body whose
  centre of mass is at its joint keeps it there).
* The geometry of the TRUE plant (:func:`scaled_lengths`): link ``k``'s
  length factor :math:`1 + u_\ell` multiplies the translations of the
  placements of everything the link carries, its child joints
  (``model.jointPlacements``) and its frames (``model.frames``, e.g. a tool
  tip), so the distance from joint ``k`` to joint ``k + 1`` becomes
  :math:`\ell' = \ell (1 + u_\ell)`; the base's factor does the same for the
  base (where the arm is mounted). The centre of mass is perturbed by its own
  draw (above), not dragged along.
* The disturbance: a deep copy (sharing no state with the scenario's or
  another sample's) whose ``amplitude`` (where it has one, also inside sums)
  is scaled by :math:`1 + u_d`.
* The initial state: ``q0 + dq0_err``, uniform errors per joint.
* The sensor and the actuation (:class:`PerturbedController`): Gaussian noise
  of fixed standard deviations on the measured ``q`` and ``dq`` (seeded per
  sample, so every controller of one sample sees the same noise sequence) and
  a delay of ``k`` control periods on ``tau``, ``k`` uniform in
  ``delay_periods``.

A quantity whose spread is zero is not drawn at all and stays bitwise equal
to the scenario's: :meth:`Uncertainty.none` reproduces the nominal run exactly.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.base import Controller, ControllerWrapper
from ..disturbances import Disturbance, SumOfDisturbances
from ..exceptions import ConfigurationError, InvalidRobotError
from ..model.robot import SpaceRobot
from ..model.scaling import scaled_inertia as scaled_inertia  # the one home of mass scaling (re-exported)
from ..trajectories import Reference
from ..validation import body_names
from .presets import Scenario


@dataclass(frozen=True)
class Uncertainty:
    """Spreads of the uncertain quantities of a scenario (all uniform unless stated).

    Attributes:
        link_mass: relative half-width ``r`` of each link mass, ``m (1 + u)``, ``u in [-r, r]``.
        link_inertia: relative half-width of each link's three principal second moments.
        link_com: relative half-width of each link's centre-of-mass offset, ``c + |c| u``, ``u in [-r, r]^3``.
        base_mass: relative half-width of the base mass.
        base_inertia: relative half-width of the base's three principal second moments.
        link_length: relative half-width of each link's length (its child joint and frame placements).
        base_length: relative half-width of the base's geometry (the placement of the arm's first joint).
        disturbance_amplitude: relative half-width of the disturbance amplitude.
        q0_error: half-width of the initial joint-coordinate error, per joint [rad or m].
        dq0_error: half-width of the initial joint-rate error, per joint [rad/s or m/s].
        noise_q: standard deviation of Gaussian sensor noise on the measured ``q`` [rad or m].
        noise_dq: standard deviation of Gaussian sensor noise on the measured ``dq`` [rad/s or m/s].
        delay_periods: inclusive range ``(k_min, k_max)`` of the torque delay in control periods.

    Every relative spread must lie in ``[0, 1)`` (so masses and moments stay
    positive); the others must be ``>= 0``.
    """

    link_mass: float = 0.3
    link_inertia: float = 0.3
    link_com: float = 0.3
    base_mass: float = 0.1
    base_inertia: float = 0.1
    disturbance_amplitude: float = 0.5
    q0_error: float = 0.02  # [rad]
    dq0_error: float = 0.02  # [rad/s]
    noise_q: float = 1e-4  # [rad]
    noise_dq: float = 1e-3  # [rad/s]
    delay_periods: tuple[int, int] = (0, 1)
    # Geometry: drawn after every other quantity, so adding them leaves the other draws of a sample unchanged.
    link_length: float = 0.0
    base_length: float = 0.0

    def __post_init__(self) -> None:
        for name in ("link_mass", "link_inertia", "link_com", "base_mass", "base_inertia",
                     "disturbance_amplitude", "link_length", "base_length"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value < 1.0):
                raise ConfigurationError(f"uncertainty {name!r} is a relative spread in [0, 1), got {value!r}")
        for name in ("q0_error", "dq0_error", "noise_q", "noise_dq"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigurationError(f"uncertainty {name!r} must be finite and >= 0, got {value!r}")
        delay = tuple(self.delay_periods)
        if len(delay) != 2 or any(int(k) != k or k < 0 for k in delay) or delay[0] > delay[1]:
            raise ConfigurationError(
                f"uncertainty 'delay_periods' must be integers (k_min, k_max) with 0 <= k_min <= k_max, got {delay!r}")
        object.__setattr__(self, "delay_periods", (int(delay[0]), int(delay[1])))

    @classmethod
    def none(cls) -> Uncertainty:
        """No uncertainty at all: every sample is the nominal scenario."""
        return cls(link_mass=0.0, link_inertia=0.0, link_com=0.0, base_mass=0.0, base_inertia=0.0,
                   disturbance_amplitude=0.0, q0_error=0.0, dq0_error=0.0, noise_q=0.0, noise_dq=0.0,
                   delay_periods=(0, 0), link_length=0.0, base_length=0.0)

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> Uncertainty:
        """Build from a mapping (e.g. a TOML ``[uncertainty]`` table); unknown keys are refused.

        Raises:
            ConfigurationError: naming the unknown keys and the valid ones.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(values) - set(names))
        if unknown:
            raise ConfigurationError(f"unknown uncertainty option(s) {unknown}; valid: {', '.join(names)}")
        values = dict(values)
        if "delay_periods" in values:
            delay = values["delay_periods"]
            values["delay_periods"] = (delay, delay) if np.isscalar(delay) else tuple(delay)
        return cls(**values)

    def as_dict(self) -> dict[str, Any]:
        """JSON-serializable form (the store's manifest records it)."""
        out = dataclasses.asdict(self)
        out["delay_periods"] = list(self.delay_periods)
        return out


@dataclass(frozen=True)
class Sample:
    """One draw of an :class:`Uncertainty` for a robot with ``L`` links and ``n`` joints.

    Attributes:
        index: the sample id ``i``; with ``seed`` it determines everything below.
        seed: the campaign seed.
        link_mass_scale: ``(L,)`` factors ``m'/m`` of the links (joint order).
        link_inertia_scale: ``(L, 3)`` factors ``1 + u`` of the principal second moments (mass factor excluded).
        link_com_shift: ``(L, 3)`` centre-of-mass shifts in the joint frame [m].
        base_mass_scale: factor of the base mass.
        base_inertia_scale: ``(3,)`` factors of the base's principal second moments.
        disturbance_scale: factor of the disturbance amplitude.
        q0_error, dq0_error: ``(n,)`` initial-state errors.
        noise_q, noise_dq: sensor-noise standard deviations.
        delay: torque delay [control periods].
        link_length_scale: ``(L,)`` factors of the links' lengths (``None``: all 1).
        base_length_scale: factor of the base's geometry.
    """

    index: int
    seed: int
    link_mass_scale: np.ndarray
    link_inertia_scale: np.ndarray
    link_com_shift: np.ndarray
    base_mass_scale: float
    base_inertia_scale: np.ndarray
    disturbance_scale: float
    q0_error: np.ndarray
    dq0_error: np.ndarray
    noise_q: float
    noise_dq: float
    delay: int
    link_length_scale: np.ndarray | None = None
    base_length_scale: float = 1.0

    @property
    def noise_seed(self) -> list[int]:
        """Seed sequence of the sensor noise of this sample: ``[seed, index, 1]``."""
        return [int(self.seed), int(self.index), 1]

    def parameters(self) -> dict[str, float | int]:
        """Flat ``name -> value`` of every drawn quantity (the store's parameter columns).

        Links are numbered ``1..L`` in joint order, joints ``1..n``; principal
        axes ``a, b, c`` follow the order of ascending principal moments of the
        unperturbed body; centre-of-mass shifts ``x, y, z`` are in the joint frame.
        """
        out: dict[str, float | int] = {}
        for k in range(len(self.link_mass_scale)):
            out[f"link_mass_scale_{k + 1}"] = float(self.link_mass_scale[k])
            for a, axis in enumerate("abc"):
                out[f"link_inertia_scale_{k + 1}_{axis}"] = float(self.link_inertia_scale[k, a])
            for a, axis in enumerate("xyz"):
                out[f"link_com_shift_{k + 1}_{axis}"] = float(self.link_com_shift[k, a])
        out["base_mass_scale"] = float(self.base_mass_scale)
        for a, axis in enumerate("abc"):
            out[f"base_inertia_scale_{axis}"] = float(self.base_inertia_scale[a])
        out["disturbance_scale"] = float(self.disturbance_scale)
        for i in range(len(self.q0_error)):
            out[f"q0_error_{i + 1}"] = float(self.q0_error[i])
            out[f"dq0_error_{i + 1}"] = float(self.dq0_error[i])
        out["noise_q"] = float(self.noise_q)
        out["noise_dq"] = float(self.noise_dq)
        out["delay"] = int(self.delay)
        lengths = np.ones(len(self.link_mass_scale)) if self.link_length_scale is None else self.link_length_scale
        for k in range(len(lengths)):
            out[f"link_length_scale_{k + 1}"] = float(lengths[k])
        out["base_length_scale"] = float(self.base_length_scale)
        return out


def _uniform(rng: np.random.Generator, half_width: float, size: Any = None) -> Any:
    """``U[-h, h]``; exactly zero (and no draw) when ``h == 0``."""
    if half_width == 0.0:
        return 0.0 if size is None else np.zeros(size)
    return rng.uniform(-half_width, half_width, size)


def draw_sample(robot: SpaceRobot, uncertainty: Uncertainty, seed: int, index: int) -> Sample:
    """Draw sample ``index`` of the campaign seeded ``seed``.

    The draw uses ``np.random.default_rng([seed, index])`` in a fixed order,
    so it depends on ``(seed, index)`` only.

    Args:
        robot: the unperturbed TRUE robot (gives the number of links ``L`` and joints ``n``).
        uncertainty: the spreads.
        seed: campaign seed (``>= 0``).
        index: sample id (``>= 0``).
    """
    if seed < 0 or index < 0:
        raise ConfigurationError(f"seed and sample index must be >= 0, got seed={seed}, index={index}")
    rng = np.random.default_rng([int(seed), int(index)])
    u = uncertainty
    links = robot.model.njoints - 2
    n = robot.n
    mass = 1.0 + _uniform(rng, u.link_mass, links)
    inertia = 1.0 + _uniform(rng, u.link_inertia, (links, 3))
    com_unit = _uniform(rng, u.link_com, (links, 3))
    com = np.array([np.linalg.norm(robot.model.inertias[j + 2].lever) * com_unit[j] for j in range(links)])
    com = com.reshape(links, 3)
    base_mass = 1.0 + _uniform(rng, u.base_mass)
    base_inertia = 1.0 + _uniform(rng, u.base_inertia, 3)
    disturbance = 1.0 + _uniform(rng, u.disturbance_amplitude)
    q0 = _uniform(rng, u.q0_error, n)
    dq0 = _uniform(rng, u.dq0_error, n)
    k_min, k_max = u.delay_periods
    delay = int(rng.integers(k_min, k_max + 1)) if k_max > k_min else k_min
    lengths = 1.0 + _uniform(rng, u.link_length, links)
    base_length = 1.0 + _uniform(rng, u.base_length)
    return Sample(index=int(index), seed=int(seed), link_mass_scale=mass, link_inertia_scale=inertia,
                  link_com_shift=com, base_mass_scale=float(base_mass), base_inertia_scale=base_inertia,
                  disturbance_scale=float(disturbance), q0_error=q0, dq0_error=dq0,
                  noise_q=u.noise_q, noise_dq=u.noise_dq, delay=delay,
                  link_length_scale=np.asarray(lengths, dtype=float).reshape(links),
                  base_length_scale=float(base_length))


def scaled_lengths(model: pin.Model, scales: Any) -> pin.Model:
    r"""A copy of ``model`` whose moving bodies are stretched: body ``j`` by ``scales[j]``.

    Body ``j`` (``model.inertias[j]``, ``j = 1`` the base, ``j >= 2`` the links in
    joint order) carries the joints whose parent it is and the frames attached
    to it; the translations of their placements (``model.jointPlacements[c]``,
    ``model.frames[f].placement``, in body ``j``'s joint frame) are multiplied by
    ``scales[j]``, their rotations kept. For a serial arm this makes link ``k``'s
    length (joint ``k`` to joint ``k + 1``) :math:`\ell' = s\,\ell`. Inertias are
    not touched (see :func:`scaled_inertia`).

    Args:
        model: a free-floating Pinocchio model (not modified).
        scales: ``(njoints,)`` factors; entry 0 (the universe) is ignored. Identity
            factors leave the placements bitwise unchanged.

    Raises:
        InvalidRobotError: a factor that is not finite and positive (naming the body):
            zero collapses a link, a negative one mirrors it.
    """
    scales = np.asarray(scales, dtype=float)
    if scales.shape != (model.njoints,):
        raise ConfigurationError(f"length scales must have shape ({model.njoints},) (one per joint), "
                                 f"got {scales.shape}")
    for j in range(1, model.njoints):
        if not (np.isfinite(scales[j]) and scales[j] > 0.0):
            raise InvalidRobotError(f"length factor {scales[j]!r} of body {model.names[j]!r} is not finite and "
                                    "positive (a link cannot be collapsed or mirrored)", item=model.names[j])
    out = pin.Model(model)
    for c in range(2, model.njoints):
        factor = scales[model.parents[c]]
        if factor != 1.0:
            placement = out.jointPlacements[c]
            out.jointPlacements[c] = pin.SE3(placement.rotation, placement.translation * factor)
    for f, frame in enumerate(model.frames):
        factor = scales[frame.parentJoint] if frame.parentJoint >= 1 else 1.0
        if factor != 1.0:
            placement = frame.placement
            out.frames[f].placement = pin.SE3(placement.rotation, placement.translation * factor)
    return out


def perturbed_robot(robot: SpaceRobot, sample: Sample) -> SpaceRobot:
    """The TRUE plant of ``sample``: a new :class:`SpaceRobot` on a copy of ``robot.model``.

    Inertias by :func:`scaled_inertia`, geometry by :func:`scaled_lengths`; the
    :class:`SpaceRobot` constructor then checks every body's inertia
    (:func:`~ffsr_pin.validation.check_model_inertias`: positive mass, positive
    definite, triangle inequality) and that the base inertia :math:`H_b` of the
    reduction is well conditioned.

    Raises:
        InvalidRobotError: the perturbed model fails these checks, or a length factor
            is not positive (cannot happen for relative spreads below 1 on a valid robot).
    """
    model = pin.Model(robot.model)
    lengths = sample.link_length_scale
    if sample.base_length_scale != 1.0 or (lengths is not None and np.any(lengths != 1.0)):
        links = np.ones(robot.model.njoints - 2) if lengths is None else np.asarray(lengths, dtype=float)
        model = scaled_lengths(model, np.concatenate([[1.0, sample.base_length_scale], links]))
    names = body_names(robot.model)
    model.inertias[1] = scaled_inertia(robot.model.inertias[1], sample.base_mass_scale,
                                       sample.base_inertia_scale, np.zeros(3), what=names[1])
    for k in range(robot.model.njoints - 2):
        model.inertias[k + 2] = scaled_inertia(robot.model.inertias[k + 2], float(sample.link_mass_scale[k]),
                                               sample.link_inertia_scale[k], sample.link_com_shift[k],
                                               what=names[k + 2])
    return robot.with_model(model)  # the nominal's origin and backend: one batch, one backend


def scaled_disturbance(disturbance: Disturbance | None, scale: float) -> Disturbance | None:
    """A deep copy of ``disturbance`` whose ``amplitude`` (also inside sums) is multiplied by ``scale``.

    The copy shares no mutable state (caches, counters) with ``disturbance``,
    so what one sample's run does to it cannot reach another sample.
    Disturbances without an ``amplitude`` are copied unchanged; ``scale == 1``
    gives an equal copy.
    """
    if disturbance is None:
        return None
    return _scale_in_place(copy.deepcopy(disturbance), scale)


def _scale_in_place(disturbance: Disturbance, scale: float) -> Disturbance:
    if scale == 1.0:
        return disturbance  # bitwise the scenario's values (Uncertainty.none() reproduces the nominal run)
    if isinstance(disturbance, SumOfDisturbances):
        for part in disturbance.parts:
            _scale_in_place(part, scale)
    elif hasattr(disturbance, "amplitude"):
        scaled: Any = disturbance
        amplitude = np.asarray(scaled.amplitude, dtype=float) * scale
        scaled.amplitude = float(amplitude) if amplitude.ndim == 0 else amplitude
    return disturbance


def perturbed_scenario(scenario: Scenario, sample: Sample) -> Scenario:
    """The scenario of ``sample``: perturbed TRUE plant, disturbance and initial state; same nominal model.

    Sensor noise and delay are not part of a scenario: wrap the controller
    with :func:`perturbed_controller`.
    """
    return dataclasses.replace(
        scenario,
        robot=perturbed_robot(scenario.robot, sample),
        disturbance=scaled_disturbance(scenario.disturbance, sample.disturbance_scale),
        q0=np.asarray(scenario.q0, dtype=float) + sample.q0_error,
        dq0=np.asarray(scenario.dq0, dtype=float) + sample.dq0_error,
    )


class PerturbedController(ControllerWrapper):
    r"""Wraps a controller with sensor noise on ``q``, ``dq`` and a torque delay of ``delay`` periods.

    Each call draws :math:`\nu_q \sim N(0, \sigma_q^2 I_n)`,
    :math:`\nu_{\dot q} \sim N(0, \sigma_{\dot q}^2 I_n)` and computes
    ``tau_k = inner.compute(t, q + nu_q, dq + nu_dq, ref)``; it returns
    ``tau_{k - delay}`` (zero torque for the first ``delay`` periods, before
    any command has arrived). The inner controller is called every period,
    so its internal states advance as they would undelayed. ``reset``
    restarts the noise sequence from ``seed``: a run is reproducible. The
    draws of period ``k`` are the ``k``-th ``2n`` (or ``n``) standard normals of
    ``np.random.default_rng(seed)`` (``q`` first), drawn :data:`NOISE_CHUNK`
    periods at a time.

    A batched ``inner`` (:meth:`~ffsr_pin.control.base.Controller.batched`) takes one value per run:
    ``noise_q``, ``noise_dq``, ``delay`` ``(B,)`` and ``seed`` a list of ``B`` seeds; run ``b`` then sees
    exactly what it would alone.

    Args:
        inner: the real controller (its ``name``, ``dt``, ``log_names`` and internals are passed through).
        noise_q: :math:`\sigma_q` [rad or m], ``>= 0`` (``0``: no noise, no draw).
        noise_dq: :math:`\sigma_{\dot q}` [rad/s or m/s], ``>= 0``.
        delay: periods, ``>= 0``.
        seed: seed sequence of the noise (e.g. :attr:`Sample.noise_seed`).
    """

    def __init__(self, inner: Controller, *, noise_q: Any = 0.0, noise_dq: Any = 0.0, delay: Any = 0,
                 seed: Any = 0) -> None:
        super().__init__(inner)
        self.batch_size = inner.batch_size
        runs = 1 if inner.batch_size is None else inner.batch_size
        sigma_q = np.broadcast_to(np.asarray(noise_q, dtype=float), (runs,))
        sigma_dq = np.broadcast_to(np.asarray(noise_dq, dtype=float), (runs,))
        delays = np.broadcast_to(np.asarray(delay), (runs,))
        seeds = [seed] if inner.batch_size is None else list(seed)
        if len(seeds) != runs:
            raise ConfigurationError(f"a batch of {runs} runs needs {runs} noise seeds, got {len(seeds)}")
        if (sigma_q < 0).any() or (sigma_dq < 0).any() or (delays < 0).any() or (delays != np.round(delays)).any():
            raise ConfigurationError(
                f"noise standard deviations and delay must be >= 0 (delay an integer), "
                f"got noise_q={noise_q}, noise_dq={noise_dq}, delay={delay}")
        # the parameters as given: numbers for one run, (B,) arrays for a batch
        self.noise_q: Any = float(sigma_q[0]) if inner.batch_size is None else sigma_q.copy()
        self.noise_dq: Any = float(sigma_dq[0]) if inner.batch_size is None else sigma_dq.copy()
        self.delay: Any = int(delays[0]) if inner.batch_size is None else delays.astype(int)
        self.seed: Any = seed if inner.batch_size is None else seeds
        self._sigma_q, self._sigma_dq = sigma_q.copy(), sigma_dq.copy()
        self._delays, self._seeds = delays.astype(int), seeds
        self._history_length = int(self._delays.max()) + 1
        self._runs = np.arange(runs)
        self._sigma_q_rows, self._sigma_dq_rows = sigma_q[:, None].copy(), sigma_dq[:, None].copy()
        self._noisy = bool((sigma_q > 0).any() or (sigma_dq > 0).any())
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self._rngs = [np.random.default_rng(seed) for seed in self._seeds]
        self._period = 0
        shape = (self.n,) if self.batch_size is None else (self.batch_size, self.n)
        self._history = np.zeros((self._history_length, *shape))

    def _refill(self) -> None:
        """The standard normals of the next NOISE_CHUNK periods, per run ``(runs, chunk, 2n)``: ``[q | dq]``."""
        n = self.n
        block = np.zeros((len(self._rngs), NOISE_CHUNK, 2 * n))
        for b, rng in enumerate(self._rngs):
            on_q, on_dq = self._sigma_q[b] > 0.0, self._sigma_dq[b] > 0.0
            if on_q and on_dq:
                block[b] = rng.standard_normal((NOISE_CHUNK, 2 * n))
            elif on_q:
                block[b, :, :n] = rng.standard_normal((NOISE_CHUNK, n))
            elif on_dq:
                block[b, :, n:] = rng.standard_normal((NOISE_CHUNK, n))
        self._block = block if self.batch_size is not None else block[0]

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        k, n = self._period, self.n
        if self._noisy:
            if k % NOISE_CHUNK == 0:
                self._refill()
            draws = self._block[..., k % NOISE_CHUNK, :]
            if self.batch_size is None:
                if self.noise_q > 0.0:
                    q = q + self.noise_q * draws[:n]
                if self.noise_dq > 0.0:
                    dq = dq + self.noise_dq * draws[n:]
            else:  # a run without noise adds exactly 0.0
                q = q + self._sigma_q_rows * draws[:, :n]
                dq = dq + self._sigma_dq_rows * draws[:, n:]
        tau = np.asarray(self.inner.compute(t, q, dq, ref), dtype=float)
        self._period = k + 1
        if self._history_length == 1:
            return tau
        slots = self._history_length
        self._history[k % slots] = tau
        if self.batch_size is None:
            return self._history[(k - self.delay) % slots].copy() if k >= self.delay else np.zeros(n)
        delayed = self._history[(k - self._delays) % slots, self._runs]
        if k < slots - 1:
            delayed[k < self._delays] = 0.0  # no command has arrived yet
        return delayed


#: Periods of sensor noise drawn at once by :class:`PerturbedController` (the values do not depend on it).
NOISE_CHUNK = 256


def perturbed_controller(controller: Controller, sample: Sample) -> Controller:
    """``controller`` wrapped with the sample's noise and delay; itself when the sample has neither."""
    if sample.noise_q == 0.0 and sample.noise_dq == 0.0 and sample.delay == 0:
        return controller
    return PerturbedController(controller, noise_q=sample.noise_q, noise_dq=sample.noise_dq,
                               delay=sample.delay, seed=sample.noise_seed)


def perturbed_batch_controller(controller: Controller, samples: list[Sample]) -> Controller:
    """``controller.batched(len(samples))`` with run ``b`` given sample ``b``'s noise and delay (the batched
    form of :func:`perturbed_controller`).

    Raises:
        FeatureUnavailable: the law has no batched form.
    """
    batch = controller.batched(len(samples))
    if all(s.noise_q == 0.0 and s.noise_dq == 0.0 and s.delay == 0 for s in samples):
        return batch
    return PerturbedController(batch, noise_q=[s.noise_q for s in samples], noise_dq=[s.noise_dq for s in samples],
                               delay=[s.delay for s in samples], seed=[s.noise_seed for s in samples])


__all__ = [
    "PerturbedController",
    "Sample",
    "Uncertainty",
    "draw_sample",
    "perturbed_batch_controller",
    "perturbed_controller",
    "perturbed_robot",
    "perturbed_scenario",
    "scaled_disturbance",
    "scaled_inertia",
    "scaled_lengths",
]
