"""Trajectories give exact derivatives (checked by central differences) and the paper's closed form."""

from __future__ import annotations

import numpy as np
import pytest

from ffsr_pin import ConfigurationError, ShapeError
from ffsr_pin.trajectories import CallableTrajectory, QuinticPointToPoint, SumOfSines, paper_trajectory

H = 1e-5  # central-difference step [s]; truncation O(H^2) ~ 1e-10 times the third derivative


def central(trajectory, t: float, attribute: str) -> np.ndarray:
    return (getattr(trajectory.sample(t + H), attribute) - getattr(trajectory.sample(t - H), attribute)) / (2 * H)


TRAJECTORIES = {
    "paper": paper_trajectory(),
    "sines": SumOfSines(np.random.default_rng(0).uniform(-1, 1, (3, 4)),
                        np.random.default_rng(1).uniform(0.2, 5, (3, 4)),
                        np.random.default_rng(2).uniform(-3, 3, (3, 4)), offset=[0.1, -0.2, 0.3]),
    "quintic": QuinticPointToPoint([0.0, 1.0], [1.0, -0.5], duration=2.0, t0=0.5),
}


@pytest.mark.parametrize("name", sorted(TRAJECTORIES))
@pytest.mark.parametrize("t", [0.3, 1.1, 1.7, 2.2, 4.9])
def test_derivatives_match_central_differences(name: str, t: float) -> None:
    trajectory = TRAJECTORIES[name]
    ref = trajectory.sample(t)
    np.testing.assert_allclose(ref.dq, central(trajectory, t, "q"), rtol=0, atol=1e-7)
    np.testing.assert_allclose(ref.ddq, central(trajectory, t, "dq"), rtol=0, atol=1e-6)


@pytest.mark.parametrize("t", np.linspace(0.0, 10.0, 7))
def test_paper_trajectory_closed_form(t: float) -> None:
    # cos is evaluated as sin(x + pi/2): rounding of the shifted argument is ~eps * |x| ~ 1e-15 at t = 10
    ref = paper_trajectory().sample(t)
    np.testing.assert_allclose(ref.q, [0.5 * (np.sin(t) + np.sin(2 * t)), 0.5 * (np.cos(3 * t) + np.cos(4 * t))],
                               rtol=0, atol=1e-14)
    np.testing.assert_allclose(ref.dq, [0.5 * (np.cos(t) + 2 * np.cos(2 * t)),
                                        -0.5 * (3 * np.sin(3 * t) + 4 * np.sin(4 * t))], rtol=0, atol=1e-13)


def test_quintic_is_rest_to_rest_and_held() -> None:
    traj = QuinticPointToPoint([0.0, 1.0], [1.0, -0.5], duration=2.0, t0=0.5)
    for t, q in ((0.0, [0.0, 1.0]), (0.5, [0.0, 1.0]), (2.5, [1.0, -0.5]), (9.0, [1.0, -0.5])):
        ref = traj.sample(t)
        np.testing.assert_allclose(ref.q, q, atol=1e-15)
        np.testing.assert_array_equal(ref.dq, 0.0)
        np.testing.assert_array_equal(ref.ddq, 0.0)
    np.testing.assert_allclose(traj.sample(1.5).q, [0.5, 0.25], atol=1e-15)  # symmetric midpoint
    with pytest.raises(ConfigurationError, match="duration"):
        QuinticPointToPoint([0.0], [1.0], duration=0.0)


def test_callable_trajectory_checks_what_the_user_returns() -> None:
    traj = CallableTrajectory(lambda t: (np.array([t, 2 * t]), np.array([1.0, 2.0]), np.zeros(2)), n=2)
    np.testing.assert_array_equal(traj.sample(3.0).q, [3.0, 6.0])
    bad = CallableTrajectory(lambda t: (np.zeros(3), np.zeros(2), np.zeros(2)), n=2)
    with pytest.raises(ShapeError, match="trajectory q"):
        bad.sample(0.0)


def test_sum_of_sines_shape_mismatch_is_named() -> None:
    with pytest.raises(ShapeError, match="frequencies"):
        SumOfSines(np.ones((2, 3)), np.ones((2, 2)))
