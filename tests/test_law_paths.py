"""The adaptive law's one-run path against its batch path (a second implementation), period by period.

The one-run path (``q`` ``(n,)``) is written for speed (preallocated buffers, floats, skipped inactive parts); the
batch path (``q`` ``(1, n)``, :meth:`~ffsr_pin.control.base.Controller.batched`) shares none of those shortcuts.
Each period of a closed-loop run, the batch-of-one twin gets the same ``t, q, dq, ref`` as the law that drives the
plant; the torque and every internal must agree to 1e-13 relative (rounding of differently ordered sums only:
each period starts from states that agree, so nothing is amplified).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ffsr_pin.scenario import presets as scenarios

RTOL = 1e-13


def _close(a: Any, b: Any, what: str, t: float) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(b).max()))
    err = float(np.abs(a - b).max()) / scale
    assert err <= RTOL, f"{what} at t = {t}: one-run and batch paths differ by {err:.3g} (relative)"


def _run_against_twin(scenario: Any, law: Any) -> dict[str, int]:
    """Run ``law`` in ``scenario``; each period compare it with its batch-of-one twin. Returns the counts of periods
    with the blend active, with clipping, and with a recovery running (so a test can say which parts it covered)."""
    twin = law.batched(1)
    one_run = law.compute
    counts = {"periods": 0, "clipped": 0, "blend": 0, "recovery": 0}

    def compute(t: float, q: np.ndarray, dq: np.ndarray, ref: Any) -> np.ndarray:
        assert q.ndim == 1
        tau = one_run(t, q, dq, ref)
        tau_b = twin.compute(t, q[None], dq[None], ref)
        _close(tau, tau_b[0], "tau", t)
        _close(law.f_hat, twin.f_hat[0], "f_hat", t)
        _close(law.f_nominal, twin.f_nominal[0], "f_nominal", t)
        _close(law.theta, twin.theta[0], "theta", t)
        _close(law.weight_norm, twin.weight_norm[0], "weight_norm", t)
        _close(law.lambda_hat, twin.lambda_hat[0], "lambda_hat", t)
        _close(law.omega, twin.omega, "omega", t)
        counts["periods"] += 1
        counts["clipped"] += bool(np.any(law._clipped))  # noqa: SLF001 - coverage bookkeeping of this test
        counts["blend"] += t - (law.shaper.t0 or 0.0) < law.shaper.duration
        recovery = law.recovery
        counts["recovery"] += recovery is not None and recovery.coefficients is not None and \
            t - recovery.t0 < recovery.duration
        return tau

    law.compute = compute  # type: ignore[method-assign]
    result = scenario.run(law, progress=False)
    assert np.isfinite(result["tau"]).all()
    return counts


def test_panda_robust_one_run_equals_batch_of_one() -> None:
    """Panda ``robust`` (nominal feedforward, structured features, normalized weights, dead zone, quintic blend),
    0.3 s: the blend is active throughout."""
    scenario = scenarios.arm_on_base("panda", t_final=0.3)
    counts = _run_against_twin(scenario, scenario.controller("robust"))
    assert counts["periods"] >= 300 and counts["blend"] == counts["periods"]


#: About the Panda's torque peaks over the first 0.3 s of ``robust`` (1.5 s blend) [N m]: clipped in part of the
#: periods.
PANDA_LIMITS = [0.458, 0.162, 0.537, 0.199, 0.036, 0.036, 0.002]


@pytest.mark.parametrize("blend_time", [0.05, 0.15])
def test_panda_robust_clipped_one_run_equals_batch_of_one(blend_time: float) -> None:
    """Panda ``robust`` under torque limits (saturation, conditional integration, the reference hedge), with a
    blend that ends within the run."""
    scenario = scenarios.arm_on_base("panda", t_final=0.3)
    law = scenario.controller("robust", torque_limit=PANDA_LIMITS, blend_time=blend_time)
    counts = _run_against_twin(scenario, law)
    assert 0 < counts["clipped"] < counts["periods"] and counts["recovery"] > 0
    assert 0 < counts["blend"] < counts["periods"]


def test_gated_bounded_one_run_equals_batch_of_one() -> None:
    """A law with the gate, the error bound, a finite projection radius and the e-modification (parts ``robust``
    leaves off), on the paper robot."""
    scenario = scenarios.paper_two_link()
    scenario.t_final = 0.3
    law = scenario.controller("robust", adaptation_gate=2.0, gate_lambda=True, adaptation_error_bound=0.5,
                              theta_max=0.05, theta_modification="e", modification_gain=0.1, blend_time=0.0)
    counts = _run_against_twin(scenario, law)
    assert counts["periods"] >= 300
