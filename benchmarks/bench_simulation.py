"""Closed-loop simulation speed against MuJoCo as the plant, and integrator work-precision.

Measures, in one process and interleaved (best of many repeats, so that a
loaded machine slows both sides alike):

1. The paper scenario (two-link robot, 10 s at 1 kHz, RK4) with the PD and the
   computed-torque controllers: wall time, microseconds per closed-loop step,
   and the ratio of ``ffsr_pin.simulate`` to the same loop with MuJoCo as the
   plant (the URDF converted to MJCF with a free joint, zero gravity, no
   contacts or joint limits, RK4, the same dt, the same controller object and
   trajectory). MuJoCo holds ``qfrc_applied`` over its step, so there the
   paper's disturbance is sampled once per period, while ffsr_pin evaluates it
   at every Runge-Kutta stage; the runs without disturbance have identical
   physics. Reports the largest joint-angle difference of the two runs.
2. The plant step alone: ``FreeFloatingPlant.step`` against setting
   ``qfrc_applied`` plus ``mujoco.mj_step`` (RK4), and the floor of four bare
   ``pin.aba`` calls.
3. Work-precision of the integrators (euler, rk2, rk3, rk4, with substeps) on
   the closed loop with PD: error of the joint angles and of the base pose
   against rk4 with 64 substeps, versus microseconds per control period.

Usage::

    python benchmarks/bench_simulation.py [--quick] [--clock wall|cpu] [--json PATH]

``--quick`` shortens every run (for CI smoke tests); ``--clock cpu`` times the
closed loops in this process's CPU time (``time.process_time``) instead of wall
time: on a machine loaded by other processes the ratios then do not count the
time either loop waited for a core; ``--json PATH`` also writes the figures as JSON.
Needs the ``bench`` extra (``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import timeit
from typing import Any

import numpy as np
import pinocchio as pin

import ffsr_pin
from ffsr_pin import scenarios
from ffsr_pin.sim.loop import FreeFloatingPlant, simulate

try:
    import mujoco
except ImportError:  # pragma: no cover - optional benchmark dependency
    sys.exit("bench_simulation needs MuJoCo: pip install -e '.[bench]'  (or: pip install mujoco)")


def mujoco_model(urdf: str, dt: float) -> Any:
    """The URDF as a MuJoCo model: root body on a free joint, zero gravity, RK4, no contacts or limits."""
    return mujoco_spec(urdf, dt).compile()


def mujoco_spec(urdf: str, dt: float) -> Any:
    """The ``mujoco.MjSpec`` of :func:`mujoco_model`, before compiling (to add bodies to it)."""
    spec = mujoco.MjSpec.from_file(urdf)
    spec.worldbody.first_body().add_freejoint()
    for joint in spec.joints:
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    spec.option.timestep = dt
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_LIMIT
    return spec


def mujoco_loop(scenario: scenarios.Scenario, controller: Any, model: Any, *, t_final: float,
                disturbance: Any) -> dict[str, np.ndarray]:
    """The sampled-data loop of ``simulate`` with MuJoCo as the plant (q0 = dq0 = 0, zero momentum).

    Logs what a user would: t, q, dq, tau, the references and the base pose (one row per sample).
    """
    data = mujoco.MjData(model)
    trajectory, dt = scenario.trajectory, scenario.dt
    steps = int(round(t_final / dt))
    n = scenario.robot.n
    qpos, qvel, qfrc = data.qpos, data.qvel, data.qfrc_applied
    times, rows, refs = [], [], []
    controller.reset()
    for k in range(steps + 1):
        t = k * dt
        q, dq = qpos[7:].copy(), qvel[6:].copy()
        ref = trajectory.sample(t)
        tau = np.asarray(controller.compute(t, q, dq, ref), dtype=float)
        times.append(t)
        rows.append(np.concatenate((q, dq, tau, qpos[:7])))
        refs.append((ref.q, ref.dq, ref.ddq))
        if k == steps:
            break
        qfrc[6:] = tau if disturbance is None else tau - disturbance(t, q, dq)
        mujoco.mj_step(model, data)
    table = np.array(rows)
    return {"t": np.array(times), "q": table[:, :n], "dq": table[:, n:2 * n], "tau": table[:, 2 * n:3 * n]}


#: The clock of :func:`best_of` (``--clock``): wall time, or this process's CPU time.
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
_clock = CLOCKS["wall"]


def best_of(functions: dict[str, Any], repeats: int) -> dict[str, float]:
    """Best time [s] (wall or CPU, ``--clock``) of each zero-argument function, calls interleaved round-robin."""
    best = {name: np.inf for name in functions}
    for _ in range(repeats):
        for name, function in functions.items():
            start = _clock()
            function()
            best[name] = min(best[name], _clock() - start)
    return best


def closed_loop(scenario: scenarios.Scenario, model: Any, t_final: float, repeats: int) -> list[dict[str, Any]]:
    steps = int(round(t_final / scenario.dt))
    table = []
    for with_disturbance in (True, False):
        disturbance = scenario.disturbance if with_disturbance else None
        for name in ("pd", "computed_torque"):
            controller = scenario.controller(name)  # ONE object, reset by both loops
            out: dict[str, Any] = {}

            def ours(controller: Any = controller, disturbance: Any = disturbance, out: dict = out) -> None:
                out["ours"] = simulate(scenario.robot, controller, scenario.trajectory, t_final=t_final,
                                       dt=scenario.dt, disturbance=disturbance, q0=scenario.q0, dq0=scenario.dq0)

            def peer(controller: Any = controller, disturbance: Any = disturbance, out: dict = out) -> None:
                out["peer"] = mujoco_loop(scenario, controller, model, t_final=t_final, disturbance=disturbance)

            best = best_of({"ours": ours, "peer": peer}, repeats)
            diff = float(np.abs(out["ours"].q - out["peer"]["q"]).max())
            table.append({
                "controller": name, "disturbance": with_disturbance, "steps": steps,
                "ours_s": best["ours"], "mujoco_s": best["peer"],
                "ours_us_per_step": 1e6 * best["ours"] / steps, "mujoco_us_per_step": 1e6 * best["peer"] / steps,
                "ratio": best["ours"] / best["peer"], "max_joint_diff_rad": diff,
            })
    return table


def plant_step(scenario: scenarios.Scenario, model: Any, repeats: int, number: int) -> dict[str, float]:
    plant = FreeFloatingPlant(scenario.robot, None, "rk4")
    pmodel = plant.model
    pdata = pmodel.createData()  # for the floor of four bare pin.aba calls
    rng = np.random.default_rng(0)
    q = pin.integrate(pmodel, pin.neutral(pmodel), 0.3 * rng.standard_normal(pmodel.nv))
    v = 0.3 * rng.standard_normal(pmodel.nv)
    tau = rng.standard_normal(plant.robot.n)
    u = np.concatenate([np.zeros(6), tau])
    h = scenario.dt
    data = mujoco.MjData(model)
    data.qvel[:] = v

    def ours() -> None:
        plant.step(0.0, q, v, tau, h)

    def peer() -> None:
        data.qfrc_applied[6:] = tau
        mujoco.mj_step(model, data)

    def floor() -> None:
        pin.aba(pmodel, pdata, q, v, u)
        pin.aba(pmodel, pdata, q, v, u)
        pin.aba(pmodel, pdata, q, v, u)
        pin.aba(pmodel, pdata, q, v, u)

    best = {name: np.inf for name in ("ours", "peer", "floor")}
    for _ in range(repeats):
        for name, function in (("ours", ours), ("peer", peer), ("floor", floor)):
            best[name] = min(best[name], timeit.timeit(function, number=number) / number)
    return {"ours_us": 1e6 * best["ours"], "mujoco_rk4_us": 1e6 * best["peer"], "four_aba_us": 1e6 * best["floor"],
            "ratio": best["ours"] / best["peer"], "ratio_to_floor": best["ours"] / best["floor"]}


def work_precision(scenario: scenarios.Scenario, t_final: float, repeats: int) -> list[dict[str, Any]]:
    def run(integrator: str, substeps: int) -> ffsr_pin.SimulationResult:
        return simulate(scenario.robot, scenario.controller("pd"), scenario.trajectory, t_final=t_final,
                        dt=scenario.dt, disturbance=scenario.disturbance, integrator=integrator, substeps=substeps)

    reference = run("rk4", 64)
    steps = int(round(t_final / scenario.dt))
    table = []
    for integrator, substeps_list in (("euler", (1, 4, 16)), ("rk2", (1, 2, 4)), ("rk3", (1, 2)), ("rk4", (1, 2))):
        for substeps in substeps_list:
            out: dict[str, Any] = {}

            def go(integrator: str = integrator, substeps: int = substeps, out: dict = out) -> None:
                out["r"] = run(integrator, substeps)

            wall = best_of({"run": go}, repeats)["run"]
            result = out["r"]
            quat = result.base_quaternion * np.sign(np.sum(result.base_quaternion * reference.base_quaternion,
                                                           axis=1))[:, None]
            table.append({
                "integrator": integrator, "substeps": substeps, "us_per_period": 1e6 * wall / steps,
                "joint_error_rad": float(np.abs(result.q - reference.q).max()),
                "base_pose_error": float(max(np.abs(result.base_position - reference.base_position).max(),
                                             np.abs(quat - reference.base_quaternion).max())),
                "momentum_drift": result.meta["momentum_drift"],
            })
    return table


def machine() -> dict[str, Any]:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    cpu = "unknown"
    if os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as handle:
            cpu = next((line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")), cpu)
    return {"cpu": cpu, "cores": os.cpu_count(), "load_average": list(load), "python": platform.python_version(),
            "numpy": np.__version__, "pinocchio": pin.__version__, "mujoco": mujoco.__version__,
            "ffsr_pin": ffsr_pin.__version__}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="short runs, few repeats (smoke test)")
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall",
                        help="time the closed loops in wall time (default) or this process's CPU time")
    parser.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = parser.parse_args(argv)
    global _clock
    _clock = CLOCKS[args.clock]

    scenario = scenarios.paper_two_link()
    model = mujoco_model(ffsr_pin.TWO_LINK_URDF, scenario.dt)
    t_loop, loop_repeats = (1.0, 2) if args.quick else (scenario.t_final, 7)
    t_wp, wp_repeats = (0.5, 1) if args.quick else (2.0, 3)
    step_repeats, step_number = (5, 500) if args.quick else (30, 2000)

    info = machine()
    print(f"machine: {info['cpu']}, {info['cores']} cores, load average {info['load_average']}; "
          f"pinocchio {info['pinocchio']}, mujoco {info['mujoco']}, numpy {info['numpy']}")

    loop = closed_loop(scenario, model, t_loop, loop_repeats)
    print(f"\nClosed loop, paper scenario ({t_loop:g} s at {1 / scenario.dt:g} Hz, RK4), best of {loop_repeats} "
          f"({args.clock} time)")
    print(f"{'controller':<16}{'disturbance':<12}{'ours [s]':>10}{'MuJoCo [s]':>12}{'ours us/step':>14}"
          f"{'MuJoCo us/step':>16}{'ratio':>8}{'max |dq| [rad]':>16}")
    for row in loop:
        print(f"{row['controller']:<16}{'yes' if row['disturbance'] else 'no':<12}{row['ours_s']:>10.3f}"
              f"{row['mujoco_s']:>12.3f}{row['ours_us_per_step']:>14.1f}{row['mujoco_us_per_step']:>16.1f}"
              f"{row['ratio']:>8.2f}{row['max_joint_diff_rad']:>16.2e}")

    step = plant_step(scenario, model, step_repeats, step_number)
    print(f"\nPlant step alone (RK4, two-link, best of {step_repeats} x {step_number})")
    print(f"  FreeFloatingPlant.step {step['ours_us']:.2f} us, MuJoCo qfrc_applied + mj_step "
          f"{step['mujoco_rk4_us']:.2f} us, 4 x pin.aba {step['four_aba_us']:.2f} us; "
          f"ratio to MuJoCo {step['ratio']:.2f}, "
          f"to the aba floor {step['ratio_to_floor']:.2f}")

    wp = work_precision(scenario, t_wp, wp_repeats)
    print(f"\nWork-precision, PD closed loop with disturbance, {t_wp:g} s, reference rk4 x 64 substeps")
    print(f"{'integrator':<12}{'substeps':>9}{'us/period':>11}{'joint error [rad]':>19}{'base pose error':>17}"
          f"{'momentum drift':>16}")
    for row in wp:
        print(f"{row['integrator']:<12}{row['substeps']:>9}{row['us_per_period']:>11.1f}"
              f"{row['joint_error_rad']:>19.2e}{row['base_pose_error']:>17.2e}{row['momentum_drift']:>16.2e}")

    if args.json:
        payload = {"machine": info, "quick": args.quick, "clock": args.clock, "closed_loop": loop, "plant_step": step,
                   "work_precision": wp}
        with open(args.json, "w") as handle:
            json.dump(payload, handle, indent=2)
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
