"""Largest disagreement between independent routes to the reduced dynamics, on the test robots.

For the paper's two-link robot, a Panda on a base, a dual-arm robot and a
random 12-joint spatial chain (the robots of tests/), at random seeded
states, prints the largest relative residual of each identity:

* P2: ``Mdot* - (C* + C*^T)`` with ``Mdot*`` by central differences (h = 1e-5);
* Christoffel: ``C*`` against the Christoffel symbols of ``dM*/dq`` (central differences);
* RNEA: ``C* dq`` against the reduced bias from ``rnea``;
* ABA: ``M* ddq + C* dq - tau`` with ``ddq`` from ``pin.aba`` at the zero-momentum twist;
* centroidal: ``H_b^{-1} H_bm`` against ``A_b^{-1} A_m`` of ``computeCentroidalMap``;
* base pose: ``M*`` at a random base pose against the neutral one (both by the
  pure-Python route, ``ffsr_pin.dynamics.reduction``, so that only the pose differs);
* kernel: the public ``M*, C*`` (the compiled kernel, when it is in use) against
  the pure-Python route (0 when the kernel is off).

Usage: python benchmarks/physics_residuals.py [--states K]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

import ffsr_pin
from ffsr_pin import SpaceRobot, reduction

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from urdf_factory import dual_arm_urdf, random_chain_urdf  # noqa: E402

H = 1e-5


def robots(folder: Path) -> dict[str, SpaceRobot]:
    (folder / "dual.urdf").write_text(dual_arm_urdf())
    (folder / "chain.urdf").write_text(random_chain_urdf(12, seed=0))
    return {
        "two_link": SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF),
        "panda_on_base": SpaceRobot.from_example_robot("panda", base_mass=400.0, base_inertia=(60.0, 70.0, 80.0)),
        "dual_arm": SpaceRobot.from_urdf(folder / "dual.urdf"),
        "random_chain12": SpaceRobot.from_urdf(folder / "chain.urdf"),
    }


def moved(robot: SpaceRobot, q: np.ndarray, direction: np.ndarray, step: float) -> np.ndarray:
    q_full = pin.integrate(robot.model, robot.full_configuration(q), np.concatenate([np.zeros(6), step * direction]))
    return robot.joint_coordinates(q_full, near=q)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))


def residuals(robot: SpaceRobot, states: int, seed: int = 0) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    worst: dict[str, float] = {}
    for _ in range(states):
        q, dq = robot.random_state(rng)
        n = robot.n
        M, C = robot.generalized_inertia_and_coriolis(q, dq)
        Mdot = (robot.generalized_inertia(moved(robot, q, dq, H))
                - robot.generalized_inertia(moved(robot, q, dq, -H))) / (2 * H)
        dM = np.empty((n, n, n))
        for k in range(n):
            e = np.eye(n)[k]
            dM[:, :, k] = (robot.generalized_inertia(moved(robot, q, e, H))
                           - robot.generalized_inertia(moved(robot, q, e, -H))) / (2 * H)
        christoffel = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 1, 0)) @ dq
        tau = 10 * rng.standard_normal(n)
        ddq = robot.reduced_forward_dynamics(q, dq, tau)
        q_full = robot.full_configuration(q)
        M_python, C_python = reduction.generalized_inertia_and_coriolis(robot.model, robot.data, q_full, dq)
        Hm = pin.crba(robot.model, robot.data, q_full)
        A = pin.computeCentroidalMap(robot.model, robot.data, q_full)
        pose = np.concatenate([rng.uniform(-5, 5, 3), pin.Quaternion(pin.SE3.Random().rotation).coeffs()])
        found = {
            "P2": rel(C + C.T, Mdot),
            "christoffel": rel(C, christoffel),
            "rnea_bias": rel(C @ dq, robot.reduced_bias(q, dq)),
            "aba": rel(M @ ddq + C @ dq, tau),
            "centroidal": rel(np.linalg.solve(A[:, :6], A[:, 6:]), np.linalg.solve(Hm[:6, :6], Hm[:6, 6:])),
            "base_pose": rel(reduction.generalized_inertia(robot.model, robot.data,
                                                           robot.full_configuration(q, pose)),
                             reduction.generalized_inertia(robot.model, robot.data, q_full)),
            "kernel": max(rel(M, M_python), rel(C, C_python)),
        }
        for key, value in found.items():
            worst[key] = max(worst.get(key, 0.0), value)
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--states", type=int, default=10, help="random states per robot")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        table = {name: residuals(robot, args.states) for name, robot in robots(Path(folder)).items()}
    keys = list(next(iter(table.values())))
    print(f"{'robot':<16}" + "".join(f"{k:>13}" for k in keys))
    for name, row in table.items():
        print(f"{name:<16}" + "".join(f"{row[k]:>13.2e}" for k in keys))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
