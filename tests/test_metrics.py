"""Every figure of merit against closed forms on synthetic signals, the window rule, and the success bound.

The results are built by hand (``SimulationResult`` from arrays: sines, ramps,
steps, zigzags), so each expected value is a closed form computed here, not
output of the code under test. Sample grid: ``t_k = k h``, ``h = 0.01`` s,
``T = 10`` s (1001 samples) unless stated; the tracking window ``[0.3 T, T]``
is then the samples ``k = 300 .. 1000``. Tolerances are rounding-level
(``rel=1e-12`` unless stated): every sum here is exact up to float rounding.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ffsr_pin
from ffsr_pin import ConfigurationError, PDController, SimulationResult, SpaceRobot, metrics, simulate
from ffsr_pin.trajectories import paper_trajectory

H = 0.01
N = 1001  # samples 0 .. 1000, t in [0, 10] s
DOCS = Path(__file__).resolve().parents[1] / "docs"


def grid(count: int = N, h: float = H, t0: float = 0.0) -> np.ndarray:
    return t0 + np.arange(count) * h


def result_of(t: np.ndarray, e: np.ndarray | None = None, tau: np.ndarray | None = None,
              **arrays: np.ndarray) -> SimulationResult:
    """A result whose tracking error is exactly ``e`` (``q = 0``, ``q_ref = e``)."""
    n = 2
    e = np.zeros((len(t), n)) if e is None else np.asarray(e, dtype=float)
    tau = np.zeros((len(t), n)) if tau is None else np.asarray(tau, dtype=float)
    data = {"t": t, "q": np.zeros_like(e), "q_ref": e, "tau": tau, **arrays}
    return SimulationResult(data, {"dt": float(t[1] - t[0]), "momentum_drift": 1e-13, "wall_time": 0.5})


def sine_mean_square(omega: float, phase: float, t_first: float, h: float, count: int) -> float:
    r"""Closed form of :math:`\frac1K\sum_{m<K} \sin^2(\omega(t_0 + m h) + \phi)` (Dirichlet kernel)."""
    a, d = 2.0 * (omega * t_first + phase), 2.0 * omega * h
    cos_sum = math.sin(count * d / 2) / math.sin(d / 2) * math.cos(a + (count - 1) * d / 2)
    return 0.5 - cos_sum / (2.0 * count)


# ---------------------------------------------------------------------------------------------- the window rule
def test_default_windows_are_the_papers_on_its_ten_second_run() -> None:
    assert metrics.TRACKING_WINDOW.bounds(0.0, 10.0) == pytest.approx((3.0, 10.0), abs=1e-12)
    assert metrics.LEARNING_WINDOW.bounds(0.0, 10.0) == pytest.approx((2.0, 10.0), abs=1e-12)
    assert metrics.PEAK_WINDOW.bounds(0.0, 10.0) == pytest.approx((1.0, 10.0), abs=1e-12)
    assert metrics.LAMBDA_WINDOW.bounds(0.0, 10.0) == pytest.approx((5.0, 10.0), abs=1e-12)
    assert metrics.FULL_RUN.bounds(0.0, 10.0) == (0.0, 10.0)
    t = grid()
    assert np.flatnonzero(metrics.TRACKING_WINDOW.mask(t)).tolist() == list(range(300, 1001))
    assert np.flatnonzero(metrics.Window.seconds(3.0, 10.0).mask(t)).tolist() == list(range(300, 1001))


def test_fraction_windows_follow_a_run_that_does_not_start_at_zero() -> None:
    t = grid(t0=2.0)  # t in [2, 12] s: the tracking window is [2 + 3, 12] s
    assert metrics.TRACKING_WINDOW.bounds(2.0, 12.0) == pytest.approx((5.0, 12.0), abs=1e-12)
    assert np.flatnonzero(metrics.TRACKING_WINDOW.mask(t)).tolist() == list(range(300, 1001))


def test_a_short_run_is_summarized_over_a_window_of_many_samples() -> None:
    # Defect 6: a 3.0 s run had a one-sample tracking window, so RMS error == max error.
    t = grid(301)  # [0, 3] s; tracking window [0.9, 3] s = samples 90 .. 300 (K = 211)
    omega, phase = 2.0 * np.pi * 0.7, 0.3
    e = np.column_stack([np.sin(omega * t + phase), 0.5 * np.ones_like(t)])
    summary = metrics.summary(result_of(t, e))
    expected_rms = math.sqrt(sine_mean_square(omega, phase, 90 * H, H, 211))
    assert summary["rms_error"][0] == pytest.approx(expected_rms, rel=1e-12)
    assert summary["max_error"][0] == pytest.approx(np.abs(np.sin(omega * t[90:] + phase)).max(), rel=1e-15)
    assert summary["rms_error"][0] < 0.8 * summary["max_error"][0]
    assert summary["windows"]["tracking"] == pytest.approx([0.9, 3.0], abs=1e-12)
    assert summary["windows"]["learning"] == pytest.approx([0.6, 3.0], abs=1e-12)


def test_a_window_with_too_few_samples_is_refused_not_summarized() -> None:
    short = result_of(grid(301))  # a 3.0 s run
    with pytest.raises(ConfigurationError, match=r"tracking window \[3, 10\] s .* holds 1 samples"):
        metrics.rms_error(short, (3.0, 10.0))  # the paper's window in seconds holds one sample of this run
    with pytest.raises(ConfigurationError, match="holds 0 samples"):
        metrics.max_error(result_of(grid(201)), metrics.Window.seconds(3.0, 10.0))  # starts after the run ends
    with pytest.raises(ConfigurationError, match="MIN_WINDOW_SAMPLES"):
        metrics.summary(result_of(grid(5)))  # 5 samples: no default window holds 10
    # exactly metrics.MIN_WINDOW_SAMPLES samples is enough, one fewer is not
    t = grid(N)
    k0 = 1001 - metrics.MIN_WINDOW_SAMPLES
    assert metrics.Window.seconds(k0 * H, 10.0).mask(t).sum() == metrics.MIN_WINDOW_SAMPLES
    with pytest.raises(ConfigurationError, match=f"holds {metrics.MIN_WINDOW_SAMPLES - 1} samples"):
        metrics.Window.seconds((k0 + 1) * H, 10.0).mask(t)


def test_bad_windows_are_refused() -> None:
    for start, end in [(0.5, 0.5), (-0.1, 1.0), (0.2, 1.5), (np.nan, 1.0)]:
        with pytest.raises(ConfigurationError, match="fractions"):
            metrics.Window.fraction(start, end)
    with pytest.raises(ConfigurationError, match="seconds"):
        metrics.Window.seconds(4.0, 3.0)
    with pytest.raises(ConfigurationError, match="a window is"):
        metrics.as_window(3.0)  # type: ignore[arg-type]


def _normalized(text: str) -> str:
    return " ".join(text.replace("``", "`").split())


def test_the_docs_state_the_window_rule_of_the_docstring() -> None:
    doc = metrics.__doc__ or ""
    rule = doc[doc.index("Every windowed figure"):doc.index("`FULL_RUN` = `[0, T]`.") + len("`FULL_RUN` = `[0, T]`.")]
    assert "MIN_WINDOW_SAMPLES` = 10" in rule and str(metrics.MIN_WINDOW_SAMPLES) == "10"
    assert _normalized(rule) in _normalized((DOCS / "campaign.md").read_text())


# ---------------------------------------------------------------------------------------------- tracking errors
def test_rms_error_of_sampled_sines_and_a_step() -> None:
    t = grid()
    omega, phase = 2.0 * np.pi * 0.37, 0.4
    step = np.where(t >= 5.0 - 1e-9, 2.0, 0.0)  # 0 before 5 s, 2 from 5 s: 501 of the window's 701 samples
    e = np.column_stack([3.0 * np.sin(omega * t + phase), step])
    rms = metrics.rms_error(result_of(t, e))
    assert rms[0] == pytest.approx(3.0 * math.sqrt(sine_mean_square(omega, phase, 3.0, H, 701)), rel=1e-12)
    assert rms[1] == pytest.approx(2.0 * math.sqrt(501 / 701), rel=1e-14)


def test_rms_error_is_the_error_of_q_ref_minus_q() -> None:
    t = grid()
    data = {"t": t, "q": np.column_stack([np.sin(t), t]), "q_ref": np.column_stack([3 * np.sin(t), t + 0.25]),
            "tau": np.zeros((N, 2))}
    result = SimulationResult(data)
    np.testing.assert_allclose(metrics.tracking_error(result), np.column_stack([2 * np.sin(t), np.full(N, 0.25)]),
                               rtol=1e-15, atol=1e-15)
    assert metrics.rms_error(result)[1] == pytest.approx(0.25, rel=1e-12)


def test_max_error_is_the_largest_magnitude_inside_the_window() -> None:
    t = grid()
    e1 = -0.5 * t  # largest magnitude at the last sample, 5.0, and negative
    e2 = np.full(N, 0.25)
    e2[300] = 0.4  # the first sample of the window [3, 10] s
    e2[299] = 0.9  # just before it: excluded
    e2[100] = -7.0  # far before: excluded
    assert metrics.max_error(result_of(t, np.column_stack([e1, e2]))).tolist() == pytest.approx([5.0, 0.4],
                                                                                                 rel=1e-15)
    e2[1000] = -0.6  # the last sample counts too
    assert metrics.max_error(result_of(t, np.column_stack([e1, e2])))[1] == pytest.approx(0.6, rel=1e-15)


def test_iae_of_ramps_is_the_exact_integral() -> None:
    t = grid()
    e = np.column_stack([0.2 * (t - 5.0), np.full(N, -3.0)])  # |e1| is a V with its kink on the sample t = 5
    np.testing.assert_allclose(metrics.iae(result_of(t, e)), [0.2 * 25.0, 30.0], rtol=1e-12)


# ---------------------------------------------------------------------------------------------- torques
def test_torque_peak_overall_and_after_the_transient() -> None:
    t = grid()
    tau = np.column_stack([np.sin(t), 0.5 * np.cos(2 * np.pi * t)])  # |tau_2| = 0.5 on whole seconds
    tau[50, 0] = -4.0  # t = 0.5 s: the overall peak, before metrics.PEAK_WINDOW = [1, 10] s
    tau[99, 0] = 3.5  # t = 0.99 s: just before the window
    tau[100, 0] = -3.0  # t = 1.0 s: the first sample of the window
    result = result_of(t, tau=tau)
    np.testing.assert_allclose(metrics.torque_peak(result), [4.0, 0.5], rtol=1e-15)
    np.testing.assert_allclose(metrics.torque_peak(result, metrics.PEAK_WINDOW), [3.0, 0.5], rtol=1e-15)


def test_torque_energy_holds_each_torque_over_its_period() -> None:
    t = grid()
    c, a = 1.5, 0.7
    tau = np.column_stack([np.full(N, c), a * t])  # the last sample is held over no period
    expected = c * c * 10.0 + a * a * H**3 * 999 * 1000 * 1999 / 6  # sum_{k < 1000} (c^2 + a^2 (k h)^2) h
    assert metrics.torque_energy(result_of(t, tau=tau)) == pytest.approx(expected, rel=1e-12)


def test_torque_variation_of_a_ramp_and_a_zigzag_over_the_window() -> None:
    t = grid()
    zigzag = np.where(np.arange(N) % 2 == 0, 0.3, -0.3)
    zigzag[:300] = np.linspace(0, 50, 300)  # large variation before the window: excluded
    tau = np.column_stack([-0.3 * t, zigzag])
    tv = metrics.torque_variation(result_of(t, tau=tau))
    assert tv[0] == pytest.approx(0.3 * 7.0, rel=1e-12)
    assert tv[1] == pytest.approx(0.6 * 700, rel=1e-12)  # 700 steps of 0.6 between the 701 samples
    np.testing.assert_allclose(metrics.total_variation(tau[:, :1]), [0.3 * 10.0], rtol=1e-12)


# ---------------------------------------------------------------------------------------------- learning
def test_model_error_is_the_relative_rms_of_f_hat() -> None:
    t = grid()
    f = np.column_stack([np.sin(t) + 2.0, 3.0 * np.cos(2 * t)])
    ratio = np.array([0.1, -0.25])
    f_hat = (1.0 - ratio) * f
    f_hat[:200] = 0.0  # nothing learned before the learning window [2, 10] s (samples 200 ..)
    result = result_of(t, f=f, f_hat=f_hat)
    np.testing.assert_allclose(metrics.model_error(result), np.abs(ratio), rtol=1e-12)
    assert metrics.model_error(result_of(t)) is None  # not recorded


def test_lambda_change_and_final_lambda_hat() -> None:
    t = grid()
    lam = 20.0 + t  # [5, 10] s: 25 -> 30
    result = result_of(t, lambda_hat=lam)
    assert metrics.lambda_change(result) == pytest.approx(5.0 / 25.0, rel=1e-12)
    assert metrics.summary(result)["final_lambda_hat"] == 30.0
    assert metrics.lambda_change(result_of(t)) is None


def test_summary_collects_every_figure() -> None:
    t = grid()
    e = np.column_stack([np.full(N, 0.1), np.full(N, -0.2)])
    tau = np.column_stack([np.full(N, 2.0), np.full(N, -1.0)])
    summary = metrics.summary(result_of(t, e, tau))
    assert summary["rms_error"] == pytest.approx([0.1, 0.2], rel=1e-12)
    assert summary["max_error"] == pytest.approx([0.1, 0.2], rel=1e-15)
    assert summary["iae"] == pytest.approx([1.0, 2.0], rel=1e-12)
    assert summary["max_torque"] == [2.0, 1.0]
    assert summary["torque_energy"] == pytest.approx(5.0 * 10.0, rel=1e-12)
    assert summary["torque_variation"] == [0.0, 0.0]
    assert summary["momentum_drift"] == 1e-13 and summary["wall_time"] == 0.5
    assert summary["model_error"] is None and summary["final_lambda_hat"] is None


# ---------------------------------------------------------------------------------------------- momentum drift
def test_momentum_drift_of_an_injected_excursion() -> None:
    count = 101
    s = np.linspace(0.0, 1.0, count)[:, None]
    h0 = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 2.0])
    delta = np.array([0.0, 0.03, -0.04, 0.0, 0.0, 0.0])  # |delta| = 0.05, linear part only
    profile = np.sin(1.25 * np.pi * s)  # up to 1 at s = 0.4 (a sample), then back to -0.71: not monotone
    momentum = h0 + profile * delta
    base = np.zeros((count, 6))
    base[:, 0] = 4.0 * np.sin(np.linspace(0, 3, count))  # the base's own linear momentum, up to ~4
    scale = max(1.0, np.abs(base[:, 0]).max())
    drift = metrics.momentum_drift(momentum, base)
    assert drift["momentum_drift_abs"] == pytest.approx(0.04, rel=1e-12)
    assert drift["momentum_drift"] == pytest.approx(0.05 / scale, rel=1e-12)
    angular = h0 + s * np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5])  # angular part: scale |L_0| = 2
    assert metrics.momentum_drift(angular, np.zeros((count, 6)))["momentum_drift"] == pytest.approx(0.25)
    assert metrics.momentum_drift(np.tile(h0, (count, 1)), base)["momentum_drift"] == 0.0


def test_the_simulator_sees_an_injected_momentum_drift(monkeypatch: pytest.MonkeyPatch) -> None:
    # Each plant step adds delta to the base's local z velocity: for this planar robot (rotation about z
    # only) that adds m_total delta to the world p_z per step, a drift the diagnostics must report.
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF, backend="python")  # the Python plant step, wrapped here
    pd = PDController(2, Kp=20.0, Kd=15.0)
    clean = simulate(robot, pd, paper_trajectory(), t_final=0.1, dt=1e-3)
    assert clean.meta["momentum_drift"] < 1e-9
    delta, steps = 1e-6, 100
    step = ffsr_pin.dynamics.backend.PythonStepper.step

    def kicked(self: Any, *args: Any) -> Any:
        q_full, v, healthy = step(self, *args)
        v = v.copy()
        v[2] += delta
        return q_full, v, healthy

    monkeypatch.setattr(ffsr_pin.dynamics.backend.PythonStepper, "step", kicked)
    drifted = simulate(robot, pd, paper_trajectory(), t_final=0.1, dt=1e-3)
    expected = steps * robot.total_mass * delta
    assert drifted.meta["momentum_drift_abs"] == pytest.approx(expected, rel=1e-6)
    np.testing.assert_allclose(drifted.momentum[:, 2] - drifted.momentum[0, 2],
                               np.arange(steps + 1) * robot.total_mass * delta, rtol=1e-6, atol=1e-12)
    assert drifted.meta["momentum_drift"] > 1e3 * clean.meta["momentum_drift"]


# ---------------------------------------------------------------------------------------------- the success rule
def test_success_rule_at_the_bound() -> None:
    from ffsr_pin.campaign import run_succeeded

    bound = 0.1
    assert run_succeeded("ok", [0.02, bound * (1 - 1e-12)], bound)
    assert run_succeeded("ok", [bound, 0.01], bound)  # at the bound: success
    assert not run_succeeded("ok", [0.02, bound * (1 + 1e-12)], bound)  # the worst joint decides
    assert not run_succeeded("ok", [bound * (1 + 1e-12), 0.02], bound)
    assert run_succeeded("ok", [0.0, 0.0], bound)  # perfect tracking succeeds
    assert not run_succeeded("diverged", [0.0, 0.0], bound)
    assert not run_succeeded("ok", [None, 0.0], bound)
    assert not run_succeeded("ok", [np.nan, 0.0], bound)


def test_campaign_success_just_inside_and_just_outside_the_bound(tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    from ffsr_pin import campaign
    from ffsr_pin.scenario.perturbation import Uncertainty

    scenario = ffsr_pin.scenario.presets.paper_two_link()
    scenario.t_final = 0.2
    options = campaign.RunOptions()
    (row,) = campaign.run_batch(scenario, Uncertainty(), 3, [(0, ["pd"])], options)
    worst = max(row["max_error_1"], row["max_error_2"])
    assert row["status"] == "ok" and worst > 0
    for factor, success in [(1 + 1e-9, True), (1.0, True), (1 - 1e-9, False)]:
        bounded = campaign.RunOptions(success_bound=worst * factor)
        (again,) = campaign.run_batch(scenario, Uncertainty(), 3, [(0, ["pd"])], bounded)
        assert again["success"] is success, factor
    # the store's summary recomputes success with the same rule
    schema = campaign.store_schema(scenario, Uncertainty())
    store = tmp_path / "store"
    campaign.open_store(store, campaign.make_manifest(scenario, Uncertainty(), 3, 1, ["pd"], options, schema), False)
    campaign.write_part(store, [row], schema)
    for factor, successes in [(1 + 1e-9, 1), (1.0, 1), (1 - 1e-9, 0)]:
        summary = campaign.summarize_store(store, ["pd"], success_bound=worst * factor)
        assert summary["pd"].successes == successes, factor


def test_a_campaign_run_with_zero_error_succeeds() -> None:
    # At rest on a resting reference, with no disturbance and no uncertainty, the error is exactly 0: a success.
    pytest.importorskip("pyarrow")
    import dataclasses

    from ffsr_pin import campaign
    from ffsr_pin.scenario.perturbation import Uncertainty
    from ffsr_pin.trajectories import SumOfSines

    scenario = dataclasses.replace(ffsr_pin.scenario.presets.paper_two_link(), t_final=0.1, disturbance=None,
                                   trajectory=SumOfSines(np.zeros((2, 1)), np.ones((2, 1))))
    (row,) = campaign.run_batch(scenario, Uncertainty.none(), 0, [(0, ["pd"])], campaign.RunOptions())
    assert row["status"] == "ok" and row["max_error_1"] == 0.0 and row["max_error_2"] == 0.0
    assert row["success"] is True
