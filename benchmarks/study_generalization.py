r"""Generalization study: the control presets over seeded families of cases (issue 11, item 5).

Every run is scored by the six targets (:func:`ffsr_pin.analysis.metrics.relative_figures` against
``benchmarks/acceptance.py``'s limits)
(with the PD run of the same case for the PD ratio) against the required
torque :func:`ffsr_pin.analysis.metrics.desired_torque` of the TRUE robot of the case
(the perturbed plant, the heavier payload after the change, the Panda). The
nominal model handed to the controllers is always the scenario's own.

Families (``--quick``: one small case each, 1 s runs, 2 plant samples):

* ``paper``: the paper scenario as it is.
* ``plant``: the TRUE plant perturbed +/-30 % uniform on link masses, principal
  second moments, centre-of-mass offsets and link lengths
  (:class:`ffsr_pin.scenario.perturbation.Uncertainty`, ``link_length=0.3``), nothing else
  (no base, disturbance, initial-state, noise or delay spread), ``--samples``
  samples (default 100) through :func:`ffsr_pin.campaign.run_campaign` with the
  time series stored, then scored here.
* ``sines``: the paper's sums of sines with frequencies times ``f`` in [1, 2] and
  amplitudes times ``a`` in [1, 1.5] (case 0: ``f = 2, a = 1.5``; case 1:
  ``f = a = 1.5``; the others seeded).
* ``quintic``: rest-to-rest quintic moves with holds: 0.5 s at rest, then three
  moves to seeded goals in [-1, 1] rad, each over 1.5-2.5 s, with 0.5-1 s holds.
* ``delayed``: a delayed start with a large initial error: the paper path joined
  ``t_s`` in [1, 4] s late (``q_d(t + t_s)``, moving at the start) from rest at
  seeded ``q0`` in [-0.5, 0.5] rad.
* ``noise``: the paper scenario with Gaussian sensor noise on the ``q`` and ``dq``
  the controller sees (:class:`ffsr_pin.scenario.perturbation.PerturbedController`, seeded
  per case; every preset of a case sees the same sequence): 1e-4 rad and 1e-3
  rad/s (cases 0-2), 1e-3 rad and 1e-2 rad/s (case 3).
* ``rate_1kHz``, ``rate_500Hz``, ``rate_200Hz``: the paper path and quintic case 0
  with the controller sampled at that rate (the plant still integrated every 1 ms:
  ``substeps = dt / 1 ms``).
* ``payload``: the end link's mass (and its inertia with it) x1.5 at t = 5 s on the
  paper path and on quintic case 1: two runs spliced, the second starting from the
  first's final state (joint and base state, momentum) on the heavier plant, with
  the same controller object, not reset, so its adaptive state carries over (its
  ``compute`` is called twice at t = 5 s: one extra adaptation step).
  Also reported: max |e| over [6, 10] s.
* ``panda``: the 7-DOF Panda on a 500 kg base, :func:`ffsr_pin.scenario.presets.arm_on_base`
  with seeds 0 and 1 (its own sums of sines). Also reported: the overall peak
  torque against 2x required + 1 % of the largest joint's required peak.

Usage::

    python benchmarks/study_generalization.py --quick --out out/study_quick
    python benchmarks/study_generalization.py --out out/study          # full: >= 100 plant samples

Writes ``OUT/table.md`` (the Markdown table), ``OUT/study.json`` (every run's
figures and the case parameters) and ``OUT/raw/FAMILY.json`` (one per family, so
``--families`` can add or redo families into the same folder).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from acceptance import PAPER_RUN_LIMITS  # benchmarks/acceptance.py, beside this script
from study_arms import (  # benchmarks/study_arms.py: issue 20's families, and the building blocks shared with them
    ARM_FAMILIES,
    ARM_PRESETS,
    PLANT_UNCERTAINTY,
    STRESS_FAMILIES,
    Shifted,
    quintic_moves,
    run_arm_study,
    run_in_pool,
)

from ffsr_pin import metrics, scenarios
from ffsr_pin.control.base import Controller, ControllerWrapper
from ffsr_pin.control.registry import available_controllers
from ffsr_pin.disturbances import Disturbance
from ffsr_pin.exceptions import SimulationDiverged
from ffsr_pin.model.robot import SpaceRobot
from ffsr_pin.results import SimulationResult, atomic_write_text
from ffsr_pin.scenario.perturbation import (
    PerturbedController,
    Sample,
    Uncertainty,
    draw_sample,
    perturbed_robot,
)
from ffsr_pin.sim.loop import simulate
from ffsr_pin.trajectories import Reference, SumOfSines, paper_trajectory

#: The presets of issue 11 the study runs (those registered today).
PRESETS = ("paper", "robust", "nn_nominal", "pd", "computed_torque", "model_free")
FAMILIES = ("paper", "plant", "sines", "quintic", "delayed", "noise", "rate_1kHz", "rate_500Hz", "rate_200Hz",
            "payload", "panda")
TARGET_KEYS = tuple(PAPER_RUN_LIMITS)
PAYLOAD_SCALE = 1.5
PLANT_DT = 1e-3  # [s] the plant's integration step in the rate families


# ---------------------------------------------------------------------------------------------- building blocks
class ShiftedDisturbance(Disturbance):
    """``inner`` at ``t + shift`` (the second half of a spliced run keeps the first half's clock)."""

    def __init__(self, inner: Disturbance, shift: float) -> None:
        self.inner, self.shift = inner, float(shift)

    def __call__(self, t: float, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return self.inner(t + self.shift, q, dq)


class Continued(ControllerWrapper):
    """``inner`` continued after ``t_offset`` [s]: ``reset`` keeps its state, its clock is offset."""

    def __init__(self, inner: Controller, t_offset: float) -> None:
        super().__init__(inner)
        self.t_offset = float(t_offset)

    def reset(self) -> None:  # the adaptive state carries over the splice
        pass

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, ref: Reference) -> np.ndarray:
        return self.inner.compute(t + self.t_offset, q, dq, ref)


def scaled_trajectory(frequency: float, amplitude: float) -> SumOfSines:
    """The paper's sums of sines with frequencies x ``frequency`` and amplitudes x ``amplitude``."""
    base = paper_trajectory()
    return SumOfSines(base.amplitudes * amplitude, base.frequencies * frequency, base.phases, base.offset)


def payload_robot(robot: SpaceRobot, scale: float = PAYLOAD_SCALE) -> SpaceRobot:
    """``robot`` with its last body's mass (and rotational inertia, the same shape) times ``scale``."""
    links = robot.model.njoints - 2
    sample = draw_sample(robot, Uncertainty.none(), 0, 0)
    mass = np.ones(links)
    mass[-1] = scale
    return perturbed_robot(robot, dataclasses.replace(sample, link_mass_scale=mass))


# ---------------------------------------------------------------------------------------------- cases
@dataclasses.dataclass
class Case:
    """One closed-loop set-up: a scenario (TRUE plant, nominal model, path, timing) and how to run it."""

    family: str
    index: int
    params: dict[str, Any]
    scenario: scenarios.Scenario
    noise: tuple[float, float] = (0.0, 0.0)
    noise_seed: list[int] = dataclasses.field(default_factory=list)
    substeps: int = 1
    payload_time: float | None = None


def build_case(family: str, index: int, quick: bool, seed: int) -> Case:
    """Case ``index`` of ``family`` (deterministic in ``(family, index, quick, seed)``)."""
    t_final = 1.0 if quick else 10.0
    rng = np.random.default_rng([seed, FAMILIES.index(family), index])
    paper = dataclasses.replace(scenarios.paper_two_link(), t_final=t_final)
    params: dict[str, Any] = {}
    if family == "paper":
        return Case(family, index, params, paper)
    if family == "sines":
        f, a = [(2.0, 1.5), (1.5, 1.5)][index] if index < 2 else (rng.uniform(1.0, 2.0), rng.uniform(1.0, 1.5))
        params = {"frequency_scale": float(f), "amplitude_scale": float(a)}
        return Case(family, index, params, dataclasses.replace(paper, trajectory=scaled_trajectory(f, a)))
    if family == "quintic":
        return Case(family, index, {"path_seed": index},
                    dataclasses.replace(paper, trajectory=quintic_moves(2, index, t_final)))
    if family == "delayed":
        shift, q0 = rng.uniform(1.0, 4.0), rng.uniform(-0.5, 0.5, 2)
        params = {"start_delay": float(shift), "q0": q0.tolist()}
        return Case(family, index, params,
                    dataclasses.replace(paper, trajectory=Shifted(paper_trajectory(), shift), q0=q0))
    if family == "noise":
        noise = (1e-4, 1e-3) if index < 3 else (1e-3, 1e-2)
        params = {"noise_q": noise[0], "noise_dq": noise[1]}
        return Case(family, index, params, paper, noise=noise, noise_seed=[seed, index, 1])
    if family.startswith("rate_"):
        hz = {"rate_1kHz": 1000, "rate_500Hz": 500, "rate_200Hz": 200}[family]
        dt = 1.0 / hz
        trajectory = paper_trajectory() if index == 0 else quintic_moves(2, 0, t_final)
        params = {"rate_hz": hz, "path": "paper" if index == 0 else "quintic 0"}
        return Case(family, index, params, dataclasses.replace(paper, dt=dt, trajectory=trajectory),
                    substeps=int(round(dt / PLANT_DT)))
    if family == "payload":
        trajectory = paper_trajectory() if index == 0 else quintic_moves(2, 1, t_final)
        params = {"path": "paper" if index == 0 else "quintic 1", "payload_time": t_final / 2,
                  "end_mass_scale": PAYLOAD_SCALE}
        return Case(family, index, params, dataclasses.replace(paper, trajectory=trajectory),
                    payload_time=t_final / 2)
    if family == "panda":
        return Case(family, index, {"arm_seed": index}, scenarios.arm_on_base("panda", seed=index, t_final=t_final))
    raise ValueError(f"unknown family {family!r}")


def case_count(family: str, quick: bool) -> int:
    if quick:
        return 1
    return {"paper": 1, "sines": 8, "quintic": 4, "delayed": 4, "noise": 4, "rate_1kHz": 2, "rate_500Hz": 2,
            "rate_200Hz": 2, "payload": 2, "panda": 2}[family]


# ---------------------------------------------------------------------------------------------- runs and scores
def run_case_preset(case: Case, preset: str) -> tuple[SimulationResult | None, str, SpaceRobot | None]:
    """One run: ``(result, status, robot of the second half)``; a divergence keeps its partial result."""
    scenario = case.scenario
    controller: Controller = scenario.controller(preset)
    record_f = hasattr(controller, "Lambda")
    if case.noise != (0.0, 0.0):
        controller = PerturbedController(controller, noise_q=case.noise[0], noise_dq=case.noise[1],
                                         seed=case.noise_seed)
    options = {"record_f": record_f, "substeps": case.substeps, "progress": False}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if case.payload_time is None:
                return scenario.run(controller, **options), "ok", None
            return payload_run(scenario, controller, case.payload_time, options)
    except SimulationDiverged as error:
        return error.partial, "diverged", None


def payload_run(scenario: scenarios.Scenario, controller: Controller, t_switch: float,
                options: dict[str, Any], heavy: SpaceRobot | None = None) -> tuple[SimulationResult, str, SpaceRobot]:
    """Two runs spliced at ``t_switch``: the second on ``heavy`` (default :func:`payload_robot`) from the
    first's final state, with ``controller`` continued (:class:`Continued`)."""
    first = dataclasses.replace(scenario, t_final=t_switch).run(controller, **options)
    heavy = payload_robot(scenario.robot) if heavy is None else heavy
    pose = np.concatenate([first["base_position"][-1], first["base_quaternion"][-1]])
    disturbance = None if scenario.disturbance is None else ShiftedDisturbance(scenario.disturbance, t_switch)
    second = simulate(heavy, Continued(controller, t_switch), Shifted(scenario.trajectory, t_switch),
                      t_final=scenario.t_final - t_switch, dt=scenario.dt, disturbance=disturbance,
                      q0=first["q"][-1], dq0=first["dq"][-1], base_pose0=pose, momentum0=first["momentum"][-1],
                      **options)
    arrays = {}
    for key in first.arrays:
        tail = second[key]
        if key == "t":
            tail = tail + t_switch
        arrays[key] = np.concatenate([first[key][:-1], tail])
    return SimulationResult(arrays, dict(first.meta, t_final=scenario.t_final, payload_time=t_switch)), "ok", heavy


def required_torque(case: Case, t: np.ndarray, robot: SpaceRobot, heavy: SpaceRobot | None) -> np.ndarray:
    """``metrics.desired_torque`` of the TRUE robot at ``t`` (the heavier one after a payload change)."""
    trajectory = case.scenario.trajectory
    if heavy is None or case.payload_time is None:
        return metrics.desired_torque(robot, trajectory, t)
    before = t < case.payload_time - 1e-9
    return np.concatenate([metrics.desired_torque(robot, trajectory, t[before]),
                           metrics.desired_torque(heavy, trajectory, t[~before])])


def learning_ratio(result: SimulationResult) -> float | None:
    """The learning metric of issue 11 item 4 if this version of ``metrics`` has it, else ``None``."""
    fn: Callable[..., Any] | None = getattr(metrics, "learning_ratio", None)
    if fn is None:
        return None
    try:
        value = fn(result)
    except Exception:  # noqa: BLE001 - absent inputs (e.g. no nominal term): not reported
        return None
    return None if value is None else float(np.max(value))


def score(case: Case, preset: str, result: SimulationResult | None, status: str, desired: np.ndarray | None,
          pd: SimulationResult | None, wall: float) -> dict[str, Any]:
    """The figures of one run (``status != "ok"``: every target failed, errors infinite)."""
    row: dict[str, Any] = {"family": case.family, "case": case.index, "preset": preset, "status": status,
                           "params": case.params, "wall_time": wall}
    if status != "ok" or result is None or desired is None:
        row.update(values=None, passed={k: False for k in TARGET_KEYS}, max_error=math.inf)
        return row
    figures = metrics.within_limits(metrics.relative_figures(result, desired, pd if pd is not result else None),
                                    PAPER_RUN_LIMITS)
    values = figures["values"]
    if pd is result:  # the PD run itself: its ratio to itself is 1
        values["pd_ratio"] = [1.0] * result.n
        figures["pass"]["pd_ratio"] = False
    row.update(values=values, passed=figures["pass"], max_error=float(np.max(values["max_error"])),
               peak_overall=float(np.max(values["peak_overall"])),
               peak_after_1s=float(np.max(values["peak_after_1s"])),
               variation=float(np.max(values["variation"])),
               model_error=None if values["model_error"] is None else float(np.max(values["model_error"])),
               learning_ratio=learning_ratio(result))
    if case.payload_time is not None:
        window = metrics.Window.seconds(case.payload_time + 0.1 * case.scenario.t_final, math.inf)
        row["max_error_after_change"] = float(metrics.max_error(result, window).max())
    if case.family == "panda":
        ref_peak = np.abs(desired).max(axis=0)
        bound = 2.0 * ref_peak + 0.01 * ref_peak.max()
        row["peak_within_panda_bound"] = bool(np.all(metrics.torque_peak(result) <= bound))
    return row


def run_case(family: str, index: int, quick: bool, seed: int, presets: Sequence[str]) -> list[dict[str, Any]]:
    """Every preset on case ``index`` of ``family`` (a process-pool task); PD first, the reference of target 6."""
    case = build_case(family, index, quick, seed)
    rows, pd = [], None
    desired: np.ndarray | None = None
    for preset in ["pd", *[p for p in presets if p != "pd"]]:
        start = time.perf_counter()
        result, status, heavy = run_case_preset(case, preset)
        if status == "ok" and result is not None and (desired is None or case.payload_time is not None):
            desired = required_torque(case, result["t"], case.scenario.robot, heavy)
        if preset == "pd":
            pd = result if status == "ok" else None
        if preset in presets:
            rows.append(score(case, preset, result, status, desired, pd, time.perf_counter() - start))
    return rows


# ---------------------------------------------------------------------------------------------- the plant family
def run_plant_family(out: Path, samples: int, seed: int, presets: Sequence[str], quick: bool,
                     workers: int) -> list[dict[str, Any]]:
    """The +/-30 % plant family through :func:`ffsr_pin.campaign.run_campaign` (series stored, then scored)."""
    from ffsr_pin import campaign

    scenario = dataclasses.replace(scenarios.paper_two_link(), t_final=1.0 if quick else 10.0)
    adaptive = [p for p in ["pd", *presets] if hasattr(scenario.controller(p), "Lambda")]
    plain = [p for p in dict.fromkeys(["pd", *presets]) if p not in adaptive]
    stores = {}
    for label, names, options in (("with_f", adaptive, {"record_f": True}), ("plain", plain, {})):
        if not names:
            continue
        store = out / "plant_store" / label
        resume = (store / "campaign.json").exists()
        print(f"plant family: campaign of {samples} samples x {names} -> {store}", flush=True)
        summary = campaign.run_campaign(scenario, samples=samples, seed=seed, controllers=names, store=store,
                                        uncertainty=PLANT_UNCERTAINTY, workers=workers, save_series=True,
                                        report=False, simulate_options=options, resume=resume)
        print(summary.table(), flush=True)
        for name in names:
            stores[name] = store
    rows = []
    for index in range(samples):
        sample: Sample = draw_sample(scenario.robot, PLANT_UNCERTAINTY, seed, index)
        true_robot = perturbed_robot(scenario.robot, sample)
        params = {k: v for k, v in sample.parameters().items() if "scale" in k or "shift" in k}
        case = Case("plant", index, {"sample": index, **params}, dataclasses.replace(scenario, robot=true_robot))

        def load(name: str, index: int = index) -> SimulationResult | None:
            path = stores[name] / "series" / name / f"sample-{index:06d}.npz"
            return SimulationResult.load(path) if path.exists() else None

        pd = load("pd")
        status_of = {}
        for name in stores:
            table = campaign.load_store(stores[name], columns=["sample", "controller", "status"]).to_pylist()
            status_of.update({(r["sample"], r["controller"]): r["status"] for r in table if r["sample"] == index})
        desired = metrics.desired_torque(true_robot, scenario.trajectory, pd["t"]) if pd is not None else None
        for name in presets:
            result = load(name)
            status = status_of.get((index, name), "missing")
            rows.append(score(case, name, result, status, desired, pd if name != "pd" else result, 0.0))
    return rows


# ---------------------------------------------------------------------------------------------- the table
def _rate(rows: list[dict[str, Any]], key: str) -> str:
    applicable = [r for r in rows if r["values"] is None or r["values"].get(key) is not None]
    if not applicable:
        return "n/a"
    return f"{100.0 * sum(r['passed'][key] for r in applicable) / len(applicable):.0f}"


def _all_applicable(row: dict[str, Any]) -> bool:
    if row["values"] is None:
        return False
    return all(row["passed"][k] for k in TARGET_KEYS if row["values"].get(k) is not None)


def _median(values: list[float | None], fmt: str = "{:.2f}") -> str:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return "n/a"
    if len(finite) < len(values):
        return fmt.format(float(np.median([math.inf if v is None else v for v in values])))
    return fmt.format(float(np.median(finite)))


def table(rows: list[dict[str, Any]], families: Sequence[str], presets: Sequence[str]) -> str:
    """Markdown: per family x preset, success rates [%] of each target and of all that apply, and figures."""
    head = ("| family | preset | runs | all | max e | f̂ err | pk >1s | pk | TV | λ̂ | PD x10 "
            "| max abs(e) median / worst [mrad] | pk ratio med | TV ratio med | f̂ err med | learn med | extra |")
    lines = [head, "|" + "---|" * 17]
    for family in families:
        for preset in presets:
            group = [r for r in rows if r["family"] == family and r["preset"] == preset]
            if not group:
                continue
            errors = [r["max_error"] for r in group]
            diverged = sum(r["status"] != "ok" for r in group)
            worst = max(errors)
            worst_text = f"{1e3 * worst:.3g}" if math.isfinite(worst) else f"div. ({diverged})"
            extra = ""
            if family == "payload":
                extra = "[6,10] s: " + "/".join(f"{1e3 * r.get('max_error_after_change', math.inf):.1f}"
                                                for r in group)
            if family == "panda":
                extra = "pk bound: " + "/".join("ok" if r.get("peak_within_panda_bound") else "no" for r in group)
            all_rate = f"{100.0 * sum(_all_applicable(r) for r in group) / len(group):.0f}"
            lines.append(
                f"| {family} | {preset} | {len(group)} | {all_rate} | " + " | ".join(
                    _rate(group, k) for k in TARGET_KEYS)
                + f" | {1e3 * float(np.median(errors)):.3g} / {worst_text}"
                + f" | {_median([r.get('peak_overall') for r in group])}"
                + f" | {_median([r.get('variation') for r in group])}"
                + f" | {_median([r.get('model_error') for r in group], '{:.3f}')}"
                + f" | {_median([r.get('learning_ratio') for r in group], '{:.3f}')} | {extra} |")
    return "\n".join(lines) + "\n"


def code_version() -> str:
    try:
        root = Path(__file__).resolve().parents[1]
        return subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except Exception:  # noqa: BLE001 - not a git checkout
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, help="output folder (table.md, study.json, raw/)")
    parser.add_argument("--quick", action="store_true", help="one small case per family, 1 s runs, 2 samples")
    parser.add_argument("--samples", type=int, default=None, help="plant-family samples (default 100; quick 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--families", default=",".join(FAMILIES), help=f"comma-separated subset of {FAMILIES}")
    parser.add_argument("--presets", default=None, help="comma-separated presets (default: those of "
                                                        f"{PRESETS} registered today)")
    parser.add_argument("--keep-series", action="store_true", help="keep the plant campaign's time series")
    parser.add_argument("--table-only", action="store_true",
                        help="only rewrite OUT/table.md from OUT/raw (no run; study.json's meta kept)")
    parser.add_argument("--arm-cases", type=int, default=3, help="seeded cases per arm or stress family (issue 20)")
    return parser


def run_case_families(args: argparse.Namespace, families: list[str], presets: list[str], raw: Path,
                      start: float) -> None:
    """The seeded cases of every family but ``plant``, in a process pool: ``raw/<family>.json``."""
    tasks = [(f, i) for f in families if f != "plant" for i in range(case_count(f, args.quick))]
    if not tasks:
        return
    run_in_pool(run_case, (args.quick, args.seed, presets), tasks, args.workers, raw,
                lambda r: (r["case"], presets.index(r["preset"])), start)


def write_study(args: argparse.Namespace, argv: list[str] | None, presets: list[str], samples: int,
                start: float) -> None:
    """``OUT/table.md`` and ``OUT/study.json`` (the meta and every run) from ``OUT/raw``."""
    everything = []
    for family in FAMILIES:
        path = args.out / "raw" / f"{family}.json"
        if path.exists():
            everything.extend(json.loads(path.read_text()))
    present = [f for f in FAMILIES if any(r["family"] == f for r in everything)]
    text = table(everything, present, presets)
    command = "python benchmarks/study_generalization.py " + " ".join(sys.argv[1:] if argv is None else argv)
    meta = {"code": code_version(), "command": command, "mode": "quick" if args.quick else "full",
            "seed": args.seed, "plant_samples": samples, "presets": presets, "families": present,
            "wall_time": time.perf_counter() - start, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "targets": PAPER_RUN_LIMITS, "plant_uncertainty": PLANT_UNCERTAINTY.as_dict()}
    atomic_write_text(args.out / "table.md", text)
    atomic_write_text(args.out / "study.json", json.dumps({"meta": meta, "runs": everything}, indent=1,
                                                          default=float))
    print(text)
    print(f"wrote {args.out / 'table.md'} and {args.out / 'study.json'} in {meta['wall_time']:.0f} s")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    registered = set(available_controllers())
    presets = [p for p in (args.presets.split(",") if args.presets else PRESETS) if p in registered]
    families = [f for f in args.families.split(",") if f]
    if families == ["arms"]:  # every family of issue 20
        families = list(ARM_FAMILIES + STRESS_FAMILIES)
    unknown = sorted(set(families) - set(FAMILIES + ARM_FAMILIES + STRESS_FAMILIES))
    if unknown:
        parser.error(f"unknown families {unknown}; valid: {', '.join(FAMILIES + ARM_FAMILIES + STRESS_FAMILIES)}, "
                     "or 'arms' (all of issue 20's)")
    new = [f for f in families if f in ARM_FAMILIES + STRESS_FAMILIES]
    if new:  # issue 20's families: their own runner and table (robust and model_free)
        arm_presets = [p for p in (args.presets.split(",") if args.presets else ARM_PRESETS) if p in ARM_PRESETS]
        print(f"issue-20 families {new}; presets {arm_presets}; {args.arm_cases} cases each; {args.workers} "
              f"workers; code {code_version()}", flush=True)
        print(run_arm_study(args.out, new, args.arm_cases, args.seed, arm_presets, args.workers))
        families = [f for f in families if f not in new]
        if not families:
            return 0
    samples = args.samples or (2 if args.quick else 100)
    raw = args.out / "raw"
    if args.table_only:
        files = [raw / f"{f}.json" for f in FAMILIES if (raw / f"{f}.json").exists()]
        rows = [r for path in files for r in json.loads(path.read_text())]
        text = table(rows, [f for f in FAMILIES if any(r["family"] == f for r in rows)], presets)
        atomic_write_text(args.out / "table.md", text)
        print(text)
        return 0
    raw.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    print(f"presets {presets}; families {families}; {'quick' if args.quick else 'full'}; "
          f"{args.workers} workers; code {code_version()}", flush=True)
    run_case_families(args, families, presets, raw, start)
    if "plant" in families:
        rows = run_plant_family(args.out, samples, args.seed, presets, args.quick, args.workers)
        atomic_write_text(raw / "plant.json", json.dumps(rows, indent=1, default=float))
        if not args.keep_series:
            for store in (args.out / "plant_store").glob("*/series"):
                shutil.rmtree(store)
    write_study(args, argv, presets, samples, start)
    return 0

if __name__ == "__main__":
    raise SystemExit(main())
