"""The physics of the momentum reduction, each identity against an independent reference.

Tolerances: algebraic identities between two exact routes (CRBA/Coriolis vs
RNEA vs ABA vs centroidal map) hold to ~1e-10 relative (we assert 1e-9);
central differences with step h = 1e-5 have O(h^2) truncation error and
O(eps/h) rounding, ~1e-8 relative (we assert 1e-6).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import on_backend
from ffsr_pin import TWO_LINK_URDF, SpaceRobot, reduction
from urdf_factory import planar_one_link_urdf

EXACT = 1e-9  # relative, two exact algorithms
FD = 1e-6  # relative, central differences
H = 1e-5  # central-difference step


@pytest.fixture
def robot(robot: SpaceRobot, backend: str) -> SpaceRobot:
    """Every robot on every dynamics backend."""
    return on_backend(robot, backend)


def states(robot: SpaceRobot, seed: int, count: int = 4):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield robot.random_state(rng)


def moved(robot: SpaceRobot, q: np.ndarray, direction: np.ndarray, step: float) -> np.ndarray:
    """Joint coordinates after moving ``step`` along joint tangent ``direction`` (on the manifold)."""
    q_full = robot.full_configuration(q)
    tangent = np.concatenate([np.zeros(6), step * direction])
    return robot.joint_coordinates(pin.integrate(robot.model, q_full, tangent), near=q)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))


def test_p1_generalized_inertia_symmetric_positive_definite(robot: SpaceRobot) -> None:
    for q, _ in states(robot, 1):
        M = robot.generalized_inertia(q)
        assert M.shape == (robot.n, robot.n)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 0.0


def test_p2_mdot_equals_c_plus_ct_and_skew(robot: SpaceRobot) -> None:
    for q, dq in states(robot, 2):
        Mdot = (robot.generalized_inertia(moved(robot, q, dq, H))
                - robot.generalized_inertia(moved(robot, q, dq, -H))) / (2 * H)
        C = robot.reduced_coriolis(q, dq)
        assert rel(C + C.T, Mdot) < FD
        N = Mdot - 2.0 * C
        assert np.abs(N + N.T).max() / max(1.0, np.abs(Mdot).max()) < FD


def test_c_star_equals_christoffel_construction(robot: SpaceRobot) -> None:
    for q, dq in states(robot, 3, count=2):
        n = robot.n
        dM = np.empty((n, n, n))  # dM[:, :, k] = dM*/dq_k
        for k in range(n):
            e = np.zeros(n)
            e[k] = 1.0
            dM[:, :, k] = (robot.generalized_inertia(moved(robot, q, e, H))
                           - robot.generalized_inertia(moved(robot, q, e, -H))) / (2 * H)
        # Gamma_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i)
        gamma = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 1, 0))
        christoffel = gamma @ dq
        assert rel(robot.reduced_coriolis(q, dq), christoffel) < FD


def test_c_star_vanishes_at_rest_and_matches_rnea_bias(robot: SpaceRobot) -> None:
    for q, dq in states(robot, 4):
        np.testing.assert_array_equal(robot.reduced_coriolis(q, np.zeros(robot.n)), 0.0)
        assert rel(robot.reduced_coriolis(q, dq) @ dq, robot.reduced_bias(q, dq)) < EXACT


def test_reduced_forward_dynamics_matches_aba(robot: SpaceRobot) -> None:
    rng = np.random.default_rng(5)
    for q, dq in states(robot, 5):
        tau = 10.0 * rng.standard_normal(robot.n)
        ddq = robot.reduced_forward_dynamics(q, dq, tau)  # ABA on the full system
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        assert rel(M @ ddq + C @ dq, tau) < EXACT
        # the base must not receive a wrench: the full-model residual is [0; tau]
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        a = pin.aba(robot.model, robot.data, q_full, v, np.concatenate([np.zeros(6), tau]))
        np.testing.assert_allclose(a[6:], ddq, rtol=0, atol=1e-12 * max(1, np.abs(ddq).max()))
        wrench = pin.rnea(robot.model, robot.data, q_full, v, a)
        assert np.abs(wrench[:6]).max() < EXACT * max(1.0, np.abs(tau).max())


def test_reduced_quantities_invariant_to_base_pose(robot: SpaceRobot) -> None:
    rng = np.random.default_rng(6)
    for q, dq in states(robot, 6):
        pose = np.concatenate([rng.uniform(-5, 5, 3), pin.Quaternion(pin.SE3.Random().rotation).coeffs()])
        assert rel(robot.generalized_inertia(q, base_pose=pose), robot.generalized_inertia(q)) < EXACT
        assert rel(robot.reduced_coriolis(q, dq, base_pose=pose), robot.reduced_coriolis(q, dq)) < EXACT


def test_base_coupling_equals_centroidal_map_ratio(robot: SpaceRobot) -> None:
    for q, _ in states(robot, 7):
        q_full = robot.full_configuration(q)
        Hm = pin.crba(robot.model, robot.data, q_full)
        X = np.linalg.solve(Hm[:6, :6], Hm[:6, 6:])
        A = pin.computeCentroidalMap(robot.model, robot.data, q_full)
        assert rel(np.linalg.solve(A[:, :6], A[:, 6:]), X) < EXACT


def test_zero_momentum_base_twist_gives_zero_momentum(robot: SpaceRobot) -> None:
    for q, dq in states(robot, 8):
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        h = robot.momentum(q_full, v)
        scale = robot.total_mass * (1 + np.abs(v).max())
        assert np.abs(h).max() < 1e-12 * scale
        # the base actually moves when the arm does
        assert np.abs(v[:6]).max() > 1e-6 * np.abs(dq).max()


def test_nonzero_momentum_bias_and_twist(robot: SpaceRobot) -> None:
    rng = np.random.default_rng(9)
    for q, dq in states(robot, 9, count=2):
        pose = np.concatenate([rng.uniform(-2, 2, 3), pin.Quaternion(pin.SE3.Random().rotation).coeffs()])
        momentum = rng.standard_normal(6) * robot.total_mass * 0.1
        vb = robot.base_twist(q, dq, momentum=momentum, base_pose=pose)
        q_full = robot.full_configuration(q, pose)
        np.testing.assert_allclose(robot.momentum(q_full, np.concatenate([vb, dq])), momentum,
                                   rtol=0, atol=EXACT * np.abs(momentum).max())
        tau = rng.standard_normal(robot.n)
        ddq = robot.reduced_forward_dynamics(q, dq, tau, momentum=momentum, base_pose=pose)
        M = robot.generalized_inertia(q)
        bias = robot.reduced_bias(q, dq, momentum=momentum, base_pose=pose)
        assert rel(M @ ddq + bias, tau) < EXACT
        # and the zero-momentum matrix form is genuinely wrong here
        assert rel(robot.reduced_coriolis(q, dq) @ dq, bias) > 1e-6


def test_generalized_jacobian_matches_full_jacobian_and_finite_differences(robot: SpaceRobot) -> None:
    frame = robot.frame_names[-1]
    fid = robot.frame_id(frame)
    for q, dq in states(robot, 10):
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        J = pin.computeFrameJacobian(robot.model, robot.data, q_full, fid, pin.LOCAL)
        Jstar = robot.generalized_jacobian(q, frame, reference_frame=pin.LOCAL)
        assert rel(Jstar @ dq, J @ v) < EXACT
        # independent: finite differences of the frame placement along the zero-momentum motion
        placements = []
        for step in (H, -H):
            qs = pin.integrate(robot.model, q_full, step * v)
            pin.framesForwardKinematics(robot.model, robot.data, qs)
            placements.append(robot.data.oMf[fid].copy())
        twist = pin.log6(placements[1].actInv(placements[0])).vector / (2 * H)
        assert rel(Jstar @ dq, twist) < FD


def test_generalized_jacobian_columns_by_finite_differences_in_world() -> None:
    robot = SpaceRobot.from_urdf(TWO_LINK_URDF)
    q = np.array([0.4, -0.9])
    fid = robot.frame_id("end_effector")
    Jstar = robot.generalized_jacobian(q, "end_effector")  # LOCAL_WORLD_ALIGNED
    assert Jstar.shape == (6, 2)
    for k in range(2):
        dq = np.zeros(2)
        dq[k] = 1.0
        q_full = robot.full_configuration(q)
        v = np.concatenate([robot.base_twist(q, dq), dq])
        positions = []
        for step in (H, -H):
            qs = pin.integrate(robot.model, q_full, step * v)
            positions.append(_frame_position(robot, qs, fid))
        np.testing.assert_allclose((positions[0] - positions[1]) / (2 * H), Jstar[:3, k], atol=1e-8)


def _frame_position(robot: SpaceRobot, q_full: np.ndarray, fid: int) -> np.ndarray:
    pin.framesForwardKinematics(robot.model, robot.data, q_full)
    return robot.data.oMf[fid].translation.copy()


@pytest.mark.parametrize("q", [0.0, 0.7, 2.0, -2.5])
def test_closed_form_planar_base_one_link(tmp_path, q: float, backend: str) -> None:
    m0, I0, a0, m1, I1, a1 = 100.0, 10.0, 0.5, 10.0, 1.0, 0.5
    path = tmp_path / "one_link.urdf"
    path.write_text(planar_one_link_urdf(m0, I0, a0, m1, I1, a1))
    robot = on_backend(SpaceRobot.from_urdf(path), backend)
    mu = m0 * m1 / (m0 + m1)
    D = mu * (a0**2 + a1**2 + 2 * a0 * a1 * np.cos(q)) + I0 + I1
    E = mu * (a1**2 + a0 * a1 * np.cos(q)) + I1
    F = mu * a1**2 + I1
    M = robot.generalized_inertia(np.array([q]))
    np.testing.assert_allclose(M[0, 0], F - E**2 / D, rtol=1e-12)


def test_closed_form_reference_values_of_the_design_notes(tmp_path, backend: str) -> None:
    """dynamics.md quotes M*(0), M*(0.7), M*(2.0) for the planar base + link; the formula must reproduce them."""
    path = tmp_path / "one_link.urdf"
    path.write_text(planar_one_link_urdf(100.0, 10.0, 0.5, 10.0, 1.0, 0.5))
    robot = on_backend(SpaceRobot.from_urdf(path), backend)
    for q, value in [(0.0, 1.742081448), (0.7, 1.952668515), (2.0, 2.876162638)]:
        np.testing.assert_allclose(robot.generalized_inertia(np.array([q]))[0, 0], value, rtol=1e-9)


def test_fused_and_separate_routes_agree(robot: SpaceRobot) -> None:
    for q, dq in states(robot, 11, count=2):
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        np.testing.assert_array_equal(M, robot.generalized_inertia(q))
        np.testing.assert_array_equal(C, robot.reduced_coriolis(q, dq))
        q_full = robot.full_configuration(q)
        # the public methods may run the compiled kernel: same algorithms, so agreement to rounding
        np.testing.assert_allclose(M, reduction.generalized_inertia(robot.model, robot.data, q_full),
                                   rtol=0, atol=1e-14 * np.abs(M).max())


def test_pinocchio_crba_returns_the_full_symmetric_matrix(robot: SpaceRobot) -> None:
    # The reduction factors H with LAPACK and reads both triangles; older Pinocchio filled only the upper one.
    for q, _ in states(robot, 12, count=2):
        H = pin.crba(robot.model, robot.data, robot.full_configuration(q))
        np.testing.assert_array_equal(H, H.T)
