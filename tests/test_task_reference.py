"""The task-space reference a loop samples every period (``TaskTrajectory.sample``): the IK's joint reference
against scipy's spline, read-only arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from ffsr_pin.scenario.files.reader import load_scenario
from ffsr_pin.trajectories import guarded

ROOT = Path(__file__).resolve().parents[1]


def test_a_task_trajectory_samples_its_ik_spline_and_hands_out_read_only_arrays() -> None:
    """The joint reference is the clamped cubic spline through the IK's rows (scipy's, evaluated independently),
    held outside [0, t_final]; every array of a sample is read-only, so the loop hands it on as it is."""
    trajectory = load_scenario(ROOT / "examples" / "panda_task_space.toml").trajectory
    spline = CubicSpline(trajectory.times, trajectory.q_table, axis=0, bc_type="clamped")
    end = float(trajectory.times[-1])
    times = [0.0, end, *np.random.default_rng(4).uniform(0.0, end, 20), *trajectory.times[[1, 500, -2]]]
    for t in times:
        ref = trajectory.sample(float(t))
        for order, value in enumerate((ref.q, ref.dq, ref.ddq)):
            expected = spline(t, order)
            np.testing.assert_allclose(value, expected, rtol=0, atol=1e-12 * max(1.0, np.abs(expected).max()))
    for t in (-1.0, end + 1.0):
        ref = trajectory.sample(t)
        np.testing.assert_allclose(ref.q, spline(min(max(t, 0.0), end)), rtol=0, atol=1e-12)
        assert not ref.dq.any() and not ref.ddq.any()
    ref = trajectory.sample(1.0)
    arrays = [v for v in ref.__dict__.values() if isinstance(v, np.ndarray)]
    # the nine array fields and the two cached [linear; angular] views (twist, task_acceleration)
    assert len(arrays) == 11 and not any(a.flags.writeable for a in arrays)
    assert guarded(ref) is ref
    with pytest.raises(ValueError, match="read-only"):
        ref.position[0] = 0.0
