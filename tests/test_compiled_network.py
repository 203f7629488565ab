"""The structured network of one run on the compiled kernel against the Python path (its reference), and no silent
fall-back to the Python one.

``control.compiled_network.CompiledKronecker`` (C++, ``dynamics/_kernel/kronecker.hpp``) computes the numbers of
``StructuredRegressor.kronecker`` / ``KroneckerFeatures`` and ``WeightLaw.project`` with sums in another order: each
call must agree to rounding, and whole closed-loop runs (the law and the plant it drives, every period's state from
its own path) to 1e-12 of each signal's size. The Python path is itself checked against the dense features
(tests/test_structured_features.py) and the batch path (tests/test_law_paths.py).
"""

from __future__ import annotations

import copy
import pickle
import platform
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ffsr_pin.control.adaptation import WeightLaw
from ffsr_pin.control.compiled_network import CompiledKronecker
from ffsr_pin.dynamics import kernel_build, registry
from ffsr_pin.exceptions import KernelUnavailableError
from ffsr_pin.scenario import presets as scenarios

RTOL = 1e-12
#: About the Panda's torque peaks over the first 0.3 s of ``robust`` (tests/test_law_paths.py): clipped in part.
PANDA_LIMITS = [0.458, 0.162, 0.537, 0.199, 0.036, 0.036, 0.002]


@pytest.fixture(scope="module", autouse=True)
def kernel() -> None:
    """The compiled kernel, or a skip where it cannot be built (a failure with ``FFSR_PIN_KERNEL=require``)."""
    try:
        kernel_build.load_module()
    except KernelUnavailableError as error:
        if registry.mode() == "require":
            raise
        pytest.skip(f"the compiled kernel cannot be built on this machine: {error}")


def _relative(a: Any, b: Any) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.abs(a - b).max()) / max(1e-300, float(np.abs(b).max()))


def _panda_law(**options: Any) -> tuple[Any, Any]:
    scenario = scenarios.arm_on_base("panda", t_final=0.3)
    return scenario, scenario.controller("robust", **options)


def test_each_call_equals_the_python_path() -> None:
    """evaluate, squared_norm and add_outer (with the norm of its pass) against KroneckerFeatures at random
    states of the Panda's structured network, weights updated in turn on both paths."""
    _, law = _panda_law(network_backend="compiled")
    regressor, compiled = law.regressor, law.compiled_network
    rng = np.random.default_rng(3)
    theta = np.ascontiguousarray(rng.uniform(-1.0, 1.0, (regressor.features, law.n)).T).T
    reference = theta.copy(order="F")
    for _ in range(5):
        q, dq, dq_r, ddq_r = (rng.uniform(-1.5, 1.5, law.n) for _ in range(4))
        phi = regressor.kronecker(q, dq, dq_r, ddq_r)
        y = compiled.evaluate(theta, q, dq, dq_r, ddq_r)
        assert _relative(y, phi.output(reference)) <= RTOL
        assert _relative(compiled.psi(), phi.psi) <= 1e-15 and _relative(compiled.slots(), phi.slots) == 0.0
        assert compiled.squared_norm() == pytest.approx(phi.squared_norm(), rel=1e-14)
        a = rng.standard_normal(law.n)
        squares = compiled.add_outer(theta, a)
        phi.add_outer(reference, a)
        assert _relative(theta, reference) <= 1e-15
        assert squares == pytest.approx(float(np.vdot(reference, reference)), rel=1e-13)


@pytest.mark.parametrize("options", [{}, {"weight_normalization": 2e-4},
                                     {"theta_modification": "sigma", "modification_gain": 2.0},
                                     {"theta_modification": "e", "modification_gain": 0.5, "theta_max": 0.5}],
                         ids=["normalized per joint", "one normalization", "sigma", "e, projected"])
def test_the_compiled_weight_step_equals_the_python_one(options: dict) -> None:
    """``CompiledKronecker.step`` (the whole weight step in C++) against ``WeightLaw.step_kronecker`` on Python
    features, period after period at random states, for the Panda's law (normalized per joint, as the preset does),
    one normalization for every joint, and the modifications."""
    _, law = _panda_law(network_backend="compiled", **options)
    weight_law, compiled, regressor = law.weight_law, law.compiled_network, law.regressor
    assert compiled.weight_law is weight_law
    rng = np.random.default_rng(8)
    theta = np.ascontiguousarray(rng.uniform(-0.05, 0.05, (regressor.features, law.n)).T).T
    reference = theta.copy(order="F")
    projected = 0
    for _ in range(6):
        q, dq, dq_r, ddq_r = (rng.uniform(-1.5, 1.5, law.n) for _ in range(4))
        s = rng.standard_normal(law.n) * 50.0
        compiled.evaluate(theta, q, dq, dq_r, ddq_r)
        theta, size = weight_law.step_kronecker(theta, compiled, s, 1e-3)
        reference, expected = weight_law.step_kronecker(reference, regressor.kronecker(q, dq, dq_r, ddq_r), s, 1e-3)
        assert _relative(theta, reference) <= 1e-13 and size == pytest.approx(expected, rel=1e-13)
        projected += size == weight_law.theta_max
    assert projected > 0 if "theta_max" in options else projected == 0


def test_the_wide_passes_equal_the_eigen_ones() -> None:
    """The AVX2 passes over the weights (the default where the CPU has it) and Eigen's: the same update to the last
    bit (the same multiply and add), output and norm to rounding; the wide ones are the default on an AVX2 CPU."""
    _, law = _panda_law(network_backend="compiled")
    compiled = law.compiled_network
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file() and platform.machine() == "x86_64":
        assert compiled.wide == (" avx2" in cpuinfo.read_text())
    if not compiled.wide:
        pytest.skip("no AVX2 on this CPU: only the Eigen passes run")
    rng = np.random.default_rng(4)
    thetas = [np.ascontiguousarray(rng.uniform(-1.0, 1.0, (law.regressor.features, law.n)).T).T]
    thetas.append(thetas[0].copy(order="F"))
    for _ in range(3):
        q, dq, dq_r, ddq_r = (rng.uniform(-1.5, 1.5, law.n) for _ in range(4))
        a = rng.standard_normal(law.n)
        outs, norms = [], []
        for wide, theta in zip((True, False), thetas, strict=True):
            compiled.wide = wide
            outs.append(compiled.evaluate(theta, q, dq, dq_r, ddq_r))
            norms.append(compiled.add_outer(theta, a))
        assert _relative(outs[0], outs[1]) <= 1e-14 and norms[0] == pytest.approx(norms[1], rel=1e-14)
        assert np.array_equal(thetas[0], thetas[1])


def test_a_weight_layout_it_cannot_update_in_place_is_refused() -> None:
    """C-ordered or read-only weights: a ValueError naming the layout, never a silent copy in C++ (the law keeps
    the layout; WeightLaw.step_kronecker copies into it)."""
    _, law = _panda_law(network_backend="compiled")
    compiled, n = law.compiled_network, law.n
    x = np.zeros(n)
    with pytest.raises(ValueError, match="theta.T C-contiguous"):
        compiled.evaluate(np.zeros((law.regressor.features, n)), x, x, x, x)
    frozen = np.zeros((law.regressor.features, n), order="F")
    compiled.evaluate(frozen, x, x, x, x)
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        compiled.add_outer(frozen, x)
    theta, size = WeightLaw(1.0).step_kronecker(frozen, compiled, np.ones(n), 1e-3)  # the law copies it
    assert theta.T.flags.c_contiguous and size > 0.0 and not np.any(frozen)


def _both_paths(scenario: Any, preset: str, **options: Any) -> tuple[Any, Any, Any, Any]:
    """``(compiled result, python result, compiled law, python law)`` of two runs of ``scenario``."""
    laws = [scenario.controller(preset, network_backend=path, **options) for path in ("compiled", "python")]
    results = [scenario.run(law, progress=False) for law in laws]
    return results[0], results[1], laws[0], laws[1]


CASES = {
    "panda-robust": ("panda", "robust", {}),
    "panda-robust-limits-recovery": ("panda", "robust", {"torque_limit": PANDA_LIMITS, "blend_time": 0.15}),
    "paper-robust": ("two_link", "robust", {}),
    "paper-model_free": ("two_link", "model_free", {}),
    "paper-projection-e-modification": ("two_link", "robust", {"theta_max": 0.05, "theta_modification": "e",
                                                               "modification_gain": 0.1, "adaptation_gate": 2.0}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_closed_loop_runs_equal_the_python_path(case: str) -> None:
    """0.5 s closed-loop runs on each path (each period from its own state): theta, tau, s, q, the logged
    internals agree to 1e-12 of each signal's size, and each result says which path its law took."""
    robot, preset, options = CASES[case]
    scenario = scenarios.paper_two_link() if robot == "two_link" else scenarios.arm_on_base(robot)
    scenario.t_final = 0.5
    fast, slow, fast_law, slow_law = _both_paths(scenario, preset, **options)
    assert fast.meta["controller_paths"]["network"] == "compiled", fast.meta["controller_paths"]
    assert slow.meta["controller_paths"] == {"network": "python", "network_reason": "network_backend='python'"}
    assert fast_law.state()["network_path"] == "compiled" and slow_law.state()["network_path"] == "python"
    Lambda = fast_law.Lambda
    signals = {}
    for name, result in (("fast", fast), ("slow", slow)):
        e, de = result["q_ref"] - result["q"], result["dq_ref"] - result["dq"]
        signals[name] = {"s": de + e @ Lambda.T, "tau": result["tau"], "q": result["q"], "dq": result["dq"],
                         **{k: result[k] for k in ("f_hat", "weight_norm", "lambda_hat")}}
    for key, value in signals["slow"].items():
        assert _relative(signals["fast"][key], value) <= RTOL, key
    assert _relative(fast_law.theta, slow_law.theta) <= RTOL
    assert float(np.abs(slow_law.theta).max()) > 0.0  # the weights learned: the update was exercised
    if "torque_limit" in options:
        clipped = (np.abs(slow["tau"]) == np.asarray(PANDA_LIMITS)).any(axis=1)  # the law saturated its torque
        assert 0 < int(clipped.sum()) < len(clipped)


def test_auto_takes_the_compiled_network_where_the_kernel_is(monkeypatch: pytest.MonkeyPatch) -> None:
    """The presets' default (``auto``) runs the compiled network when the kernel loads; FFSR_PIN_KERNEL=off and a
    batch say why they do not; the RBF readings have no compiled form."""
    monkeypatch.setenv("FFSR_PIN_KERNEL", "auto")
    scenario = scenarios.paper_two_link()
    assert scenario.controller("robust").paths() == {"network": "compiled", "network_reason": "compiled"}
    batch = scenario.controller("robust").batched(2)
    assert batch.paths()["network"] == "python" and "batch" in batch.paths()["network_reason"]
    assert scenario.controller("paper").paths()["network"] == "python"
    monkeypatch.setenv("FFSR_PIN_KERNEL", "off")
    assert scenario.controller("robust").paths() == {"network": "python", "network_reason": "FFSR_PIN_KERNEL=off"}


def test_without_the_kernel_auto_says_why_and_compiled_refuses(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where the kernel cannot be loaded, ``auto`` runs NumPy and its paths say why; ``compiled`` (and ``auto`` under
    FFSR_PIN_KERNEL=require) raises KernelUnavailableError naming the reason: never a silent fall-back."""
    def unavailable() -> None:
        raise KernelUnavailableError("no compiler here (test)")

    monkeypatch.setattr(kernel_build, "load_module", unavailable)
    monkeypatch.setenv("FFSR_PIN_KERNEL", "auto")
    scenario = scenarios.paper_two_link()
    law = scenario.controller("robust", network_backend="auto")
    assert law.compiled_network is None
    assert law.paths() == {"network": "python",
                           "network_reason": "the compiled kernel is unavailable: no compiler here (test)"}
    with pytest.raises(KernelUnavailableError, match="network_backend='compiled'.*no compiler here"):
        scenario.controller("robust", network_backend="compiled")
    monkeypatch.setenv("FFSR_PIN_KERNEL", "require")
    with pytest.raises(KernelUnavailableError, match="FFSR_PIN_KERNEL=require.*no compiler here"):
        scenario.controller("robust")


def test_copies_and_pickles_get_their_own_compiled_network() -> None:
    """A deep copy or a pickle (a campaign's worker) builds its own C++ object from the same constants: it runs
    and computes what the original computes."""
    _, law = _panda_law()
    assert isinstance(law.compiled_network, CompiledKronecker)
    rng = np.random.default_rng(5)
    q, dq, dq_r, ddq_r = (rng.uniform(-1.0, 1.0, law.n) for _ in range(4))
    theta = np.ascontiguousarray(rng.standard_normal((law.regressor.features, law.n)).T).T
    expected = law.compiled_network.evaluate(theta, q, dq, dq_r, ddq_r)
    for twin in (copy.deepcopy(law).compiled_network, pickle.loads(pickle.dumps(law.compiled_network))):
        assert twin is not law.compiled_network
        assert np.array_equal(twin.evaluate(theta, q, dq, dq_r, ddq_r), expected)
