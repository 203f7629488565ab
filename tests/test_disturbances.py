"""Disturbances against their definitions: the paper's reading, friction, seeded bounded random."""

from __future__ import annotations

import numpy as np
import pytest

from ffsr_pin import ConfigurationError
from ffsr_pin.disturbances import BoundedRandom, Friction, PaperDisturbance


def test_paper_disturbance_product_reading() -> None:
    q, dq = np.array([0.3, -1.2]), np.array([2.0, 0.5])
    t = 0.7
    d = PaperDisturbance()(t, q, dq)
    np.testing.assert_allclose(d, [q[0] * dq[0] * 0.1 * np.sin(t), q[1] * dq[1] * 0.1 * np.sin(t)], rtol=1e-15)
    np.testing.assert_allclose(PaperDisturbance(reading="sum")(t, q, dq), q + dq + 0.1 * np.sin(t), rtol=1e-15)
    with pytest.raises(ConfigurationError, match="reading"):
        PaperDisturbance(reading="juxtaposition")


def test_friction_is_viscous_plus_smooth_coulomb() -> None:
    friction = Friction(viscous=[0.5, 1.0], coulomb=2.0, smoothing_velocity=1e-3)
    dq = np.array([1.0, -0.2])
    np.testing.assert_allclose(friction(0.0, np.zeros(2), dq), [0.5 + 2.0, -0.2 - 2.0], rtol=1e-12)
    np.testing.assert_array_equal(friction(0.0, np.zeros(2), np.zeros(2)), 0.0)  # smooth through zero
    with pytest.raises(ConfigurationError, match="smoothing"):
        Friction(smoothing_velocity=0.0)


def test_bounded_random_is_bounded_seeded_and_piecewise_constant() -> None:
    Z = np.zeros(2)  # the random disturbance ignores the state
    d = BoundedRandom([1.0, 3.0], n=2, seed=5, hold=0.1)
    values = np.array([d(t, Z, Z) for t in np.arange(0.0, 5.0, 0.01)])
    assert np.all(np.abs(values) <= [1.0, 3.0])
    assert np.abs(values).max(axis=0)[1] > 1.0  # uses its range
    np.testing.assert_array_equal(d(0.123, Z, Z), d(0.199, Z, Z))
    assert not np.array_equal(d(0.15, Z, Z), d(0.25, Z, Z))
    again = BoundedRandom([1.0, 3.0], n=2, seed=5, hold=0.1)
    np.testing.assert_array_equal(again(3.3, Z, Z), d(3.3, Z, Z))
    other = BoundedRandom([1.0, 3.0], n=2, seed=6, hold=0.1)
    assert not np.array_equal(other(3.3, Z, Z), d(3.3, Z, Z))


def test_disturbances_add() -> None:
    q, dq = np.array([0.3, -1.2]), np.array([2.0, 0.5])
    total = PaperDisturbance() + Friction(viscous=1.0)
    np.testing.assert_allclose(total(0.5, q, dq), PaperDisturbance()(0.5, q, dq) + dq, rtol=1e-15)


def test_bounded_random_copies_with_another_amplitude_stay_independent() -> None:
    # A shallow copy shares the memo; its values must still follow its own amplitude (and the original's, its own).
    import copy

    Z = np.zeros(2)
    original = BoundedRandom([1.0, 3.0], n=2, seed=5, hold=0.1)
    doubled = copy.copy(original)
    doubled.amplitude = 2.0 * original.amplitude
    times = np.arange(0.0, 1.0, 0.05)
    first = np.array([doubled(t, Z, Z) for t in times])  # fills the shared memo first
    second = np.array([original(t, Z, Z) for t in times])
    reference = np.array([BoundedRandom([1.0, 3.0], n=2, seed=5, hold=0.1)(t, Z, Z) for t in times])
    np.testing.assert_array_equal(second, reference)
    np.testing.assert_array_equal(first, 2.0 * reference)
