"""The compiled backend against the pure-Python one, and its build and fall-back behaviour.

The compiled backend runs the same Pinocchio algorithms in C++; the physics
tests (test_reduction, test_simulation) run over both backends through the
public API. Here: agreement of the two to rounding, on every robot,
integrator and joint type, and what happens when it cannot be built or used.
Tolerances are relative to the size of the compared quantity.
"""

from __future__ import annotations

import logging
import os
import pickle
import subprocess
import sys
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

import ffsr_pin
from conftest import on_backend
from ffsr_pin import FreeFloatingPlant, SpaceRobot, configuration, reduction, scenarios, simulate
from ffsr_pin.dynamics import kernel_build, registry
from ffsr_pin.dynamics.backend import PythonBatchStepper
from ffsr_pin.dynamics.compiled import CompiledBatchStepper
from ffsr_pin.exceptions import (
    ConfigurationError,
    FfsrPinError,
    KernelUnavailableError,
    KernelUnavailableWarning,
    NonFiniteError,
    ShapeError,
    SingularInertiaError,
)
from ffsr_pin.sim.loop import INTEGRATORS, ButcherTableau, step_coefficients
from ffsr_pin.validation import as_vector

ROUNDING = 1e-13


def require_kernel(robot: SpaceRobot) -> None:
    """Skip where no kernel can be built (a machine without a compiler); in CI that is a failure."""
    if robot.kernel is None:
        if os.environ.get("CI"):
            pytest.fail("the compiled kernel is unavailable in CI")
        pytest.skip("compiled kernel unavailable on this machine")
    assert robot.backend.name == "compiled"


def python_twin(robot: SpaceRobot) -> SpaceRobot:
    """The same robot on the pure-Python path."""
    return SpaceRobot(robot.model.copy(), name=robot.name, source=robot.source, backend="python")


def close(actual: np.ndarray, reference: np.ndarray, tolerance: float = ROUNDING) -> None:
    np.testing.assert_allclose(actual, reference, rtol=0, atol=tolerance * max(1.0, np.abs(reference).max()))


def test_reduction_agrees_with_the_python_path(robot: SpaceRobot) -> None:
    require_kernel(robot)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, dq = robot.random_state(rng)
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        q_full = robot.full_configuration(q)
        M_ref, C_ref = reduction.generalized_inertia_and_coriolis(robot.model, robot.data, q_full, dq)
        close(M, M_ref)
        close(C, C_ref)
        np.testing.assert_array_equal(M, M.T)  # exactly symmetric, as the Python path
        close(robot.generalized_inertia(q), M_ref)


@pytest.mark.parametrize("integrator", list(INTEGRATORS))
def test_plant_step_agrees_with_the_python_step(robot: SpaceRobot, integrator: str) -> None:
    """Both flat joints and continuous ones (dual arm: pinocchio::integrate in the stages), with a
    state- and time-dependent disturbance evaluated at every stage."""
    require_kernel(robot)

    def disturbance(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return np.sin(3.0 * t) * q * dq + 0.1 * q

    rng = np.random.default_rng(4)
    compiled = FreeFloatingPlant(robot, disturbance, integrator)
    reference = FreeFloatingPlant(python_twin(robot), disturbance, integrator)
    assert compiled.backend.name == "compiled" and reference.backend.name == "python"
    assert compiled.backend is robot.backend  # the plant uses the robot's backend, not a second one
    q_m, dq = robot.random_state(rng)
    pose = np.concatenate([rng.standard_normal(3), pin.Quaternion(pin.exp3(rng.standard_normal(3))).coeffs()])
    q_full = robot.full_configuration(q_m, pose)
    v = np.concatenate([rng.standard_normal(6), dq])
    tau = rng.standard_normal(robot.n)
    for h in (1e-3, 2.5e-3):
        q_a, v_a = compiled.step(0.4, q_full, v, tau, h)
        q_b, v_b = reference.step(0.4, q_full, v, tau, h)
        close(q_a, q_b)
        close(v_a, v_b)


def test_closed_loop_agrees_with_the_python_loop() -> None:
    """The paper scenario with PD and the disturbance, 0.3 s: every logged array, momentum included."""
    scenario = scenarios.paper_two_link()
    require_kernel(scenario.robot)
    runs = []
    for robot in (scenario.robot, python_twin(scenario.robot)):
        runs.append(simulate(robot, scenario.controller("pd"), scenario.trajectory, t_final=0.3, dt=scenario.dt,
                             disturbance=scenario.disturbance))
    compiled, python = runs
    assert set(compiled.arrays) == set(python.arrays)
    for name in compiled.arrays:
        close(compiled.arrays[name], python.arrays[name], 1e-11)


def test_the_guard_flags_divergence() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    plant = FreeFloatingPlant(robot)
    plant.prepare(1e-3)
    q_full, v, tau = robot.full_configuration(np.zeros(2)), np.zeros(8), np.zeros(2)
    assert plant.stepper.step(0.0, q_full, v, tau, 10.0)[2] is True
    v[6] = 20.0
    assert plant.stepper.step(0.0, q_full, v, tau, 10.0)[2] is False
    v[6] = np.nan
    assert plant.stepper.step(0.0, q_full, v, tau, 1e9)[2] is False


def test_refused_input_still_gets_the_checked_error() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    with pytest.raises(ShapeError, match="'q'"):
        robot.generalized_inertia(np.zeros(3))
    with pytest.raises(NonFiniteError, match="'dq'"):
        robot.generalized_inertia_and_coriolis(np.zeros(2), np.array([0.0, np.inf]))


@pytest.fixture(scope="module")
def reduction_robots() -> dict[str, SpaceRobot]:
    """A robot with flat joints and one whose coordinates are not its configuration (spherical, planar)."""
    return {"two_link": SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF), "ball_and_plane": spherical_and_planar_robot()}


def python_error(check: Any, *args: Any) -> FfsrPinError:
    """The error the library's Python check raises for ``args``: the reference type and message."""
    with pytest.raises(FfsrPinError) as info:
        check(*args)
    return info.value


BAD_VECTORS = {"too long": np.zeros(8), "nan": [0.0, np.nan], "inf in an array": np.array([np.inf, 0.0]),
               "text": "ab", "column": np.zeros((2, 1)), "none": None, "scalar": 0.5}


@pytest.mark.parametrize("name", ["two_link", "ball_and_plane"])
@pytest.mark.parametrize("bad", list(BAD_VECTORS.values()), ids=list(BAD_VECTORS))
def test_the_reduction_refuses_bad_input_with_the_python_checks_error(
        backend: str, name: str, bad: Any, reduction_robots: dict[str, SpaceRobot]) -> None:
    """Both backends, through the backend and the public methods: the exact error of the Python checks."""
    robot = on_backend(reduction_robots[name], backend)
    good = np.full(robot.n, 0.1)
    value = np.concatenate([np.asarray(bad, dtype=float), good[2:]]) if np.shape(bad) == (2,) else bad
    expected = python_error(configuration.coordinates, robot.model, value, "q")
    for method, args in ((robot.backend.inertia, (value,)), (robot.backend.inertia_and_coriolis, (value, good)),
                         (robot.generalized_inertia, (value,)), (robot.reduced_coriolis, (value, good))):
        with pytest.raises(type(expected)) as info:
            method(*args)
        assert str(info.value) == str(expected)
    expected = python_error(as_vector, value, robot.n, "dq")
    for method, args in ((robot.backend.inertia_and_coriolis, (good, value)),
                         (robot.generalized_inertia_and_coriolis, (good, value))):
        with pytest.raises(type(expected)) as info:
            method(*args)
        assert str(info.value) == str(expected)


def test_a_configuration_passed_as_coordinates_gets_the_hint_on_both_backends(
        backend: str, reduction_robots: dict[str, SpaceRobot]) -> None:
    robot = on_backend(reduction_robots["ball_and_plane"], backend)
    q_full = robot.full_configuration(np.full(robot.n, 0.1))
    for method in (robot.backend.inertia, robot.generalized_inertia):
        with pytest.raises(ShapeError, match="joint coordinates .* SpaceRobot.joint_coordinates"):
            method(q_full[7:])


def test_the_reduction_reads_every_input_the_python_check_accepts(
        backend: str, reduction_robots: dict[str, SpaceRobot]) -> None:
    """Lists, tuples, other dtypes and byte orders, strided and read-only arrays: the result of the checked
    array, against the pure-Python reduction at Pinocchio's configuration; results are new arrays."""
    rng = np.random.default_rng(5)
    for original in reduction_robots.values():
        robot = on_backend(original, backend)
        data = robot.model.createData()

        def variants(x: np.ndarray) -> list[Any]:
            frozen = x.copy()
            frozen.flags.writeable = False
            return [x, list(x), tuple(x), x.astype(">f8"), np.repeat(x, 2)[::2], frozen, np.round(x).astype(int)]

        q, dq = robot.random_state(rng)
        results = []
        for q_in, dq_in in zip(variants(q), variants(dq), strict=True):
            q_ref, dq_ref = np.asarray(q_in, dtype=float), np.asarray(dq_in, dtype=float)
            q_full = configuration.full_configuration(robot.model, q_ref)
            M_ref, C_ref = reduction.generalized_inertia_and_coriolis(robot.model, data, q_full, dq_ref)
            M, C = robot.backend.inertia_and_coriolis(q_in, dq_in)
            close(M, M_ref, 1e-12)
            close(C, C_ref, 1e-12)
            close(robot.backend.inertia(q_in), M_ref, 1e-12)
            results.append((M, M_ref, C, C_ref))
        for M, M_ref, C, C_ref in results:  # not overwritten by later calls
            close(M, M_ref, 1e-12)
            close(C, C_ref, 1e-12)


def test_the_reduction_checks_its_input_once(backend: str, monkeypatch: pytest.MonkeyPatch,
                                             reduction_robots: dict[str, SpaceRobot]) -> None:
    """A checked array is read as it is (no Python check); anything else is checked exactly once."""
    robot = on_backend(reduction_robots["two_link"], backend)
    checks: list[str] = []
    coordinates = configuration.coordinates

    def counted(model: pin.Model, q: Any, argument: str = "q") -> np.ndarray:
        checks.append(argument)
        return coordinates(model, q, argument)

    monkeypatch.setattr(configuration, "coordinates", counted)
    q = np.array([0.3, -0.2])
    robot.generalized_inertia(q)
    robot.generalized_inertia_and_coriolis(q, q)
    assert checks == []
    robot.generalized_inertia([0.3, -0.2])
    assert checks == ["q"]
    robot.generalized_inertia_and_coriolis([0.3, -0.2], q, base_pose=[0, 0, 0, 0, 0, 0, 1])
    assert checks == ["q", "q"]


def test_pickled_robot_rebuilds_its_kernel() -> None:
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    copy = pickle.loads(pickle.dumps(robot))
    assert copy.kernel is not None and copy.kernel is not robot.kernel
    np.testing.assert_array_equal(copy.generalized_inertia([0.3, 0.4]), robot.generalized_inertia([0.3, 0.4]))


def test_a_robot_names_its_backend(monkeypatch: pytest.MonkeyPatch) -> None:
    """backend="python" | "compiled" | "auto" on the constructor and the builders; FFSR_PIN_KERNEL only changes
    what "auto" means; the old switch still works, with a deprecation warning."""
    monkeypatch.setenv("FFSR_PIN_KERNEL", "auto")
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF, backend="python")
    assert robot.kernel is None and FreeFloatingPlant(robot).backend.name == "python"
    assert robot.backend_name == "python"
    auto = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(auto)
    compiled = SpaceRobot(auto.model.copy(), backend="compiled")
    assert compiled._backend is not None and compiled.backend.name == "compiled"  # made at construction
    old = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    with pytest.warns(DeprecationWarning, match="backend='python'"):
        old.kernel = None
    assert old.backend.name == "python" and old.backend_name == "python"
    monkeypatch.setenv("FFSR_PIN_KERNEL", "off")
    assert SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF).backend.name == "python"  # "auto" means python
    assert SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF, backend="compiled").backend.name == "compiled"  # a name wins
    monkeypatch.setenv("FFSR_PIN_KERNEL", "sometimes")
    with pytest.raises(KernelUnavailableError, match="FFSR_PIN_KERNEL='sometimes'"):
        registry.mode()
    with pytest.raises(ConfigurationError, match="unknown dynamics backend 'fast'; choose from auto, compiled, python"):
        SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF, backend="fast")


def test_the_registry_lists_the_backends_and_copies_keep_theirs() -> None:
    """Where the kernel builds: both backends available, no reason; a scaled, loaded or perturbed copy runs on
    the backend of its original (one batch, one backend)."""
    from ffsr_pin.model.scaling import scaled_arm, with_payload
    from ffsr_pin.scenario.perturbation import Uncertainty, draw_sample, perturbed_robot

    require_kernel(SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF))
    listed = ffsr_pin.backends()
    assert list(listed) == ["compiled", "python"] and ffsr_pin.available_backends() == ["compiled", "python"]
    assert all(info.available and info.reason is None and info.description for info in listed.values())
    for name in ("python", "compiled"):
        robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF, backend=name)
        payload = pin.Inertia(0.5, np.zeros(3), 0.01 * np.eye(3))
        copies = [scaled_arm(robot, 1.5), with_payload(robot, robot.end_effector_frame, payload),
                  perturbed_robot(robot, draw_sample(robot, Uncertainty(link_mass=0.1), seed=0, index=1))]
        assert [c.backend.name for c in copies] == [name] * 3


def test_a_batch_is_stepped_together_only_when_every_run_is_compiled() -> None:
    """The backend's batch_stepper: one C++ loop when every run is compiled; a batch mixing backends steps each
    run on its own backend (the numbers of each run's own step, to rounding)."""
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    twin = python_twin(robot)
    coefficients = step_coefficients(INTEGRATORS["rk4"], 1e-2)
    rng = np.random.default_rng(8)
    Q = np.array([robot.full_configuration(rng.standard_normal(2)) for _ in range(2)])
    V, TAU = rng.standard_normal((2, 8)), rng.standard_normal((2, 2))
    load = lambda t, q, dq: 0.1 * dq  # noqa: E731 - the same load for one run and (B, n) rows
    results = {}
    for pair in ((robot, robot), (robot, twin), (twin, twin)):
        backends = [r.backend for r in pair]
        steppers = [b.stepper(load) for b in backends]
        batch = backends[0].batch_stepper(backends, steppers, load)
        assert isinstance(batch, CompiledBatchStepper if pair == (robot, robot) else PythonBatchStepper)
        batch.set_coefficients(coefficients)
        results[tuple(r.backend.name for r in pair)] = batch.step(0.1, Q, V, TAU, np.ones(2), np.inf)
    for Q_new, V_new, healthy, all_healthy in results.values():
        close(Q_new, results["python", "python"][0])
        close(V_new, results["python", "python"][1])
        assert all_healthy and healthy.all()


def test_a_disturbance_in_another_byte_order_or_layout_is_read_as_numpy_reads_it() -> None:
    """The compiled step reads what a callback returns through NumPy's own conversion: a big-endian or strided
    array gives the Python step's numbers (it was read as raw native doubles before)."""
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    q_full, v = robot.full_configuration(np.array([0.3, 0.2])), np.r_[np.zeros(6), 0.1, -0.2]
    forms = {"big-endian": lambda d: np.asarray(d, dtype=">f8"), "strided": lambda d: np.repeat(d, 2)[::2],
             "list": lambda d: d.tolist()}
    for name, form in forms.items():
        load = lambda t, q, dq, form=form: form(0.5 + q - 0.1 * dq)  # noqa: E731
        steps = [FreeFloatingPlant(r, load).step(0.0, q_full, v, np.zeros(2), 1e-2)
                 for r in (robot, python_twin(robot))]
        close(steps[0][0], steps[1][0])
        close(steps[0][1], steps[1][1])
        assert np.isfinite(steps[0][1]).all(), name


def spherical_and_planar_robot() -> SpaceRobot:
    """A free flyer carrying a spherical joint, a planar joint on it and a revolute joint on an unaligned
    axis, built with Pinocchio's API: joint types the earlier kernel could not rebuild."""
    model = pin.Model()
    model.name = "ball_and_plane"
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(base, pin.Inertia(100.0, np.zeros(3), np.diag([10.0, 11.0, 12.0])), pin.SE3.Identity())
    ball = model.addJoint(base, pin.JointModelSpherical(), pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0])), "ball")
    model.appendBodyToJoint(ball, pin.Inertia(5.0, np.array([0.3, 0.0, 0.0]), np.diag([0.1, 0.2, 0.3])),
                            pin.SE3.Identity())
    plane = model.addJoint(ball, pin.JointModelPlanar(), pin.SE3(pin.exp3(np.array([0.3, -0.2, 0.1])),
                                                                 np.array([0.6, 0.1, 0.0])), "plane")
    model.appendBodyToJoint(plane, pin.Inertia(2.0, np.array([0.2, 0.1, 0.05]), np.diag([0.05, 0.06, 0.07])),
                            pin.SE3.Identity())
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    hinge = model.addJoint(plane, pin.JointModelRevoluteUnaligned(axis), pin.SE3(np.eye(3), np.array([0.4, 0, 0])),
                           "hinge")
    model.appendBodyToJoint(hinge, pin.Inertia(1.0, np.array([0.2, 0.0, 0.0]), np.diag([0.01, 0.02, 0.03])),
                            pin.SE3.Identity())
    return SpaceRobot(model, name="ball_and_plane")


def test_spherical_and_planar_joints_take_the_compiled_path_and_agree(monkeypatch: pytest.MonkeyPatch) -> None:
    """M*, C*, every integrator's step (with a state-dependent disturbance) and the momentum log, to 1e-12."""
    monkeypatch.setenv("FFSR_PIN_KERNEL", "auto")
    robot = spherical_and_planar_robot()
    assert robot.n == 3 + 3 + 1 and robot.nq_joints == 4 + 4 + 1
    require_kernel(robot)  # the compiled backend, no fall-back warning
    twin = python_twin(robot)
    rng = np.random.default_rng(16)
    for _ in range(4):
        q, dq = robot.random_state(rng)
        for ours, reference in zip(robot.generalized_inertia_and_coriolis(q, dq),
                                   twin.generalized_inertia_and_coriolis(q, dq), strict=True):
            close(ours, reference, 1e-12)
        close(robot.generalized_inertia(q), twin.generalized_inertia(q), 1e-12)

    def disturbance(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return np.cos(2.0 * t) * q + 0.05 * dq

    q, dq = robot.random_state(rng)
    pose = np.concatenate([rng.standard_normal(3), pin.Quaternion(pin.exp3(rng.standard_normal(3))).coeffs()])
    q_full = robot.full_configuration(q, pose)
    v = np.concatenate([rng.standard_normal(6), dq])
    tau = rng.standard_normal(robot.n)
    for integrator in INTEGRATORS:
        compiled = FreeFloatingPlant(robot, disturbance, integrator)
        reference = FreeFloatingPlant(twin, disturbance, integrator)
        q_a, v_a = compiled.step(0.2, q_full, v, tau, 2e-3)
        q_b, v_b = reference.step(0.2, q_full, v, tau, 2e-3)
        close(q_a, q_b, 1e-12)
        close(v_a, v_b, 1e-12)
    table_q = np.array([robot.full_configuration(robot.random_state(rng)[0], pose) for _ in range(3)])
    table_v = rng.standard_normal((3, robot.model.nv))
    close(robot.backend.centroidal(table_q, table_v), twin.backend.centroidal(table_q, table_v), 1e-12)


def test_the_compiled_step_runs_the_coefficients_it_is_given() -> None:
    """The scheme lives in Python only: a tableau the library does not ship (Ralston's third order) gives
    the same step on both backends."""
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    ralston = ButcherTableau((0.0, 0.5, 0.75), ((), (0.5,), (0.0, 0.75)), (2 / 9, 1 / 3, 4 / 9), 3)
    coefficients = step_coefficients(ralston, 1e-2)
    rng = np.random.default_rng(5)
    q_full = robot.full_configuration(rng.standard_normal(2))
    v, tau = rng.standard_normal(8), rng.standard_normal(2)
    steps = []
    for backend in (robot.backend, python_twin(robot).backend):
        stepper = backend.stepper(lambda t, q, dq: np.sin(t) * dq)
        stepper.set_coefficients(coefficients)
        steps.append(stepper.step(0.1, q_full, v, tau, np.inf))
    close(steps[0][0], steps[1][0])
    close(steps[0][1], steps[1][1])
    assert steps[0][2] and steps[1][2]


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_a_singular_inertia_is_the_same_error_on_both_backends(backend: str) -> None:
    """No fall-back from C++ to Python: the compiled backend raises what the Python one raises."""
    model = pin.Model()
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(base, pin.Inertia(10.0, np.zeros(3), np.eye(3)), pin.SE3.Identity())
    tip = model.addJoint(base, pin.JointModelRZ(), pin.SE3.Identity(), "tip")
    model.appendBodyToJoint(tip, pin.Inertia.Zero(), pin.SE3.Identity())  # massless: H is singular
    robot = on_backend(SpaceRobot(model, name="massless_tip", validate=False), backend)
    with pytest.raises(SingularInertiaError, match="singular"):
        robot.generalized_inertia(np.zeros(1))
    with pytest.raises(SingularInertiaError, match="singular"):
        robot.generalized_inertia_and_coriolis(np.zeros(1), np.zeros(1))


def test_a_failed_compile_falls_back_and_keeps_the_log(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """No working compiler: "auto" runs the Python path, one warning names the log; the registry says why;
    asking for "compiled" by name, or 'require', raises with the reason."""
    monkeypatch.setattr(kernel_build, "_module", None)
    monkeypatch.setattr(kernel_build, "_module_error", None)
    monkeypatch.setattr(registry, "_warned", set())
    monkeypatch.setenv("FFSR_PIN_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CXX", "false")  # a "compiler" that always fails
    monkeypatch.setenv("FFSR_PIN_KERNEL", "auto")
    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    with pytest.warns(KernelUnavailableWarning, match="compiler's output is in"):
        assert robot.kernel is None
    assert list(tmp_path.glob("build-*.log")) and not list(tmp_path.glob("_ffsr_kernel*"))
    assert FreeFloatingPlant(robot).backend.name == "python"
    compiled = ffsr_pin.backends()["compiled"]
    assert not compiled.available and "compiling the kernel failed" in str(compiled.reason)
    assert ffsr_pin.available_backends() == ["python"]
    with pytest.raises(KernelUnavailableError, match="backend='compiled'.*compiling the kernel failed"):
        SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF, backend="compiled")
    monkeypatch.setenv("FFSR_PIN_KERNEL", "require")
    with pytest.raises(KernelUnavailableError, match="compiling the kernel failed"):
        SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF).kernel  # noqa: B018


def test_a_failed_build_is_remembered_per_cache_key(monkeypatch: pytest.MonkeyPatch, tmp_path, caplog) -> None:
    """A machine without a working compiler: the first process tries once and says what to install; later
    processes neither compile nor announce a compile; a new source (a new cache key) or another compiler
    tries again."""
    calls = tmp_path / "calls"

    def fake_compiler(name: str) -> str:  # a "compiler" that records each call and fails
        path = tmp_path / name
        path.write_text(f"#!/bin/sh\necho {name} >> '{calls}'\nexit 1\n")
        path.chmod(0o755)
        return str(path)

    def new_process() -> list[str]:
        """What a new Python process would see (no module loaded, nothing warned yet); the kernel's warnings."""
        monkeypatch.setattr(kernel_build, "_module", None)
        monkeypatch.setattr(kernel_build, "_module_error", None)
        monkeypatch.setattr(registry, "_warned", set())
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="ffsr_pin.dynamics.kernel_build"), \
                pytest.warns(KernelUnavailableWarning) as caught:
            assert SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF).kernel is None
        return [str(w.message) for w in caught if issubclass(w.category, KernelUnavailableWarning)]

    def compiler_calls() -> list[str]:
        return calls.read_text().split() if calls.exists() else []

    monkeypatch.setenv("FFSR_PIN_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("FFSR_PIN_KERNEL", "auto")
    monkeypatch.setenv("CXX", fake_compiler("cc-a"))
    first = new_process()
    tried = compiler_calls()  # CMake runs the compiler a few times before it gives up
    assert tried and set(tried) == {"cc-a"} and "compiling the kernel" in caplog.text
    assert len(first) == 1 and "apt-get install g++" in first[0] and "compiler's output is in" in first[0]

    second = new_process()
    assert compiler_calls() == tried, "the failed build was tried again"
    assert "compiling" not in caplog.text
    assert len(second) == 1 and "apt-get install g++" in second[0] and "remembered" in second[0]

    source = tmp_path / "kernel.cpp"  # a changed source is a new cache key
    source.write_text(kernel_build.SOURCE.read_text() + "\n// changed\n")
    monkeypatch.setattr(kernel_build, "SOURCE", source)
    monkeypatch.setattr(kernel_build, "CMAKE_LISTS", kernel_build.CMAKE_LISTS)
    new_process()
    assert len(compiler_calls()) > len(tried) and "compiling the kernel" in caplog.text
    tried = compiler_calls()
    monkeypatch.setenv("CXX", fake_compiler("cc-b"))  # another compiler (e.g. one installed since)
    new_process()
    assert compiler_calls()[:len(tried)] == tried and set(compiler_calls()[len(tried):]) == {"cc-b"}


@pytest.mark.slow
def test_concurrent_first_use_compiles_once(tmp_path) -> None:
    """Two processes starting on an empty cache: both get the kernel, from one compile (file lock)."""
    code = ("import ffsr_pin; r = ffsr_pin.SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF); "
            "assert r.kernel is not None")
    env = {**os.environ, "FFSR_PIN_CACHE_DIR": str(tmp_path), "FFSR_PIN_KERNEL": "require"}
    processes = [subprocess.Popen([sys.executable, "-c", code], env=env) for _ in range(2)]
    assert [p.wait(timeout=900) for p in processes] == [0, 0]
    assert len(list(tmp_path.glob("build-*.log"))) == 1
    assert len(list(tmp_path.glob("_ffsr_kernel*"))) == 1


def test_the_check_command_compares_the_kernel_and_can_fail() -> None:
    from ffsr_pin.model.check import check_robot

    robot = SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    require_kernel(robot)
    report = check_robot(robot, states=2)
    assert report.dynamics_path == "compiled kernel"
    assert [c.status for c in report.checks if c.name == "kernel"] == ["pass"]

    class Skewed:  # a kernel whose M* is off by 1e-6 (relative)
        name = "compiled"

        def __init__(self, inner: object) -> None:
            self.inner = inner

        def inertia(self, q: np.ndarray) -> np.ndarray:
            return self.inner.inertia(q) * (1.0 + 1e-6)

        def inertia_and_coriolis(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            M, C = self.inner.inertia_and_coriolis(q, dq)
            return M * (1.0 + 1e-6), C

    robot._backend = Skewed(robot.backend)  # type: ignore[assignment]
    failed = [c for c in check_robot(robot, states=2).checks if c.name == "kernel"]
    assert failed[0].status == "fail" and failed[0].residual > 1e-7


def test_a_disturbance_of_the_wrong_shape_or_that_raises_is_reported() -> None:
    """Both paths: a wrong shape is named before the run; an error raised mid-run reaches the caller."""
    scenario = scenarios.paper_two_link()
    for robot in (scenario.robot, python_twin(scenario.robot)):
        with pytest.raises(ShapeError, match="'disturbance' has shape \\(3,\\), expected \\(2,\\)"):
            simulate(robot, scenario.controller("pd"), scenario.trajectory, t_final=0.01, dt=scenario.dt,
                     disturbance=lambda t, q, dq: np.zeros(3))

        def failing(t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
            if t > 0.005:
                raise RuntimeError("sensor model failed")
            return np.zeros(2)

        with pytest.raises(RuntimeError, match="sensor model failed"):
            simulate(robot, scenario.controller("pd"), scenario.trajectory, t_final=0.01, dt=scenario.dt,
                     disturbance=failing)


def test_an_unwritable_home_cache_falls_back_to_the_temporary_directory(monkeypatch, tmp_path) -> None:
    home = tmp_path / "home"
    home.mkdir()
    (home / "ffsr_pin").write_text("a file where the cache folder should be")
    monkeypatch.delenv("FFSR_PIN_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr("tempfile.tempdir", None)  # re-read TMPDIR
    assert kernel_build.cache_dir().parent == tmp_path / "tmp"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "writable"))
    assert kernel_build.cache_dir() == tmp_path / "writable" / "ffsr_pin"
