"""Throughput of Monte-Carlo campaigns: runs/s with 1 and 2 Dask workers, parallel efficiency, Dask overhead.

Measures, on the paper's two-link scenario cut to ``--t-final`` seconds (the
same seeded samples everywhere):

* a plain loop on one core (``campaign.run_batch`` plus the Parquet part
  writes, no Dask) -- the reference;
* the Dask path with 1 worker and with 2 workers (embedded ``LocalCluster``);
  runs/s is counted from the first submission to the last part written, and
  again including the cluster's start-up;
* parallel efficiency ``rate(2) / (2 rate(1))`` (target >= 85 %) and the
  overhead of the Dask path over the plain loop on one core (target <= 10 %);
* every worker (and the plain loop) is warmed before the clock starts
  (``campaign.warm_up``: imports, the scenario, a short run per controller),
  as a long campaign amortizes it; the warm-up is reported with the start-up;
* repetitions are interleaved (plain, 1 worker, 2 workers, plain, ...) and each
  figure is the best of ``--repeat`` (default 2);
* with ``--batching``, 1 worker with one sample per task vs the default batch;
* with ``--vectorized``, runs/s of "robust" and "pd" stepped one at a time vs ``--vectorize B`` for
  B in ``--lanes`` (default 8, 32, 128, 512) on one core (``run_batch`` in this process, warmed, no
  Dask), then the Dask path with 1 and 2 workers at ``--vectorize 64`` (256 samples: 4 tasks); each B runs ``max(B,
  --samples)`` samples, the one-at-a-time rate ``--samples`` (a per-run rate: it does not depend on
  the count). Interleaved and best of ``--repeat`` like the rest.

``--cli`` measures the command a user types, end to end (wall time of the process: start-up, cluster,
warm-up, runs, report): ``ffsr-pin campaign FILE --samples N --controllers C --workers 1 --vectorize B``
for B in ``--cli-lanes`` (default 32 and 1), interleaved, best of ``--repeat``; it checks that every stored
metric of the stores is the same to 1e-9 (relative) and prints how many runs each store stepped together
(the ``stepped`` column). ``--cli-full`` times ``ffsr-pin campaign FILE --samples 1000 --controllers
robust,pd --workers 2`` (default options) the same way, and reports its CPU time too (user + system of the
command and its workers: what it costs whatever else the machine runs); ``--cli-full-samples 100`` runs it scaled
down, ``--cli-full-only`` skips the ``--vectorize`` comparison.

``--full`` then runs the 1 000-sample campaign of the full 10 s paper scenario
for "robust" and "pd" ("computed_torque" if "robust" is not registered) and
reports its wall time and success rates. A run succeeds when it does not
diverge and ``max_j max_{t in [3, 10] s} |e_j| <= bound``; rates are given
for several bounds. The machine's load average is printed with every figure
(other processes share the cores).

    python benchmarks/bench_campaign.py [--samples 48] [--t-final 2] [--batching] [--vectorized] [--full]
                                        [--vectorize B] [--out DIR]
    python benchmarks/bench_campaign.py --full-only --cli [--cli-file examples/paper_two_link.toml]
                                        [--cli-samples 64] [--cli-controllers robust] [--cli-full]
    python benchmarks/bench_campaign.py --full-only --cli --cli-full-only [--cli-full-samples 100]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import pickle
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from ffsr_pin import campaign
from ffsr_pin.scenario.perturbation import Uncertainty
from ffsr_pin.scenario.presets import CONTROLLERS, Scenario, paper_two_link

BOUNDS = (0.005, 0.05, 0.1)  # [rad] success bounds reported by --full


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.2f}/{five:.2f} (1/5 min) on {os.cpu_count()} cores"


def plain_loop(scenario: Scenario, samples: int, controllers: list[str], store: Path, batch: int) -> float:
    """The same work without Dask, in this process, as a worker does it. Seconds of the steady-state loop.

    Same scenario unpickling (``campaign.scenario_from_bytes``), same warm-up
    (``campaign.warm_up``, off the clock as on the workers), then the same
    batches through ``run_batch`` (rows, metrics) and the same Parquet part writes.
    """
    uncertainty = Uncertainty()
    schema = campaign.store_schema(scenario, uncertainty)
    options = campaign.RunOptions()
    payload = pickle.dumps(scenario, protocol=pickle.HIGHEST_PROTOCOL)
    token = hashlib.sha256(payload).hexdigest()
    campaign.warm_up(token, payload, uncertainty, 0, controllers, options)
    (store / "runs").mkdir(parents=True)
    start = time.perf_counter()
    for first in range(0, samples, batch):
        work = [(i, controllers) for i in range(first, min(samples, first + batch))]
        rows = campaign.run_batch_task(token, payload, uncertainty, 0, work, options)
        campaign.write_part(store, rows, schema)
    return time.perf_counter() - start


def dask_run(scenario: Scenario, samples: int, controllers: list[str], store: Path, workers: int,
             batch: int | None) -> campaign.CampaignSummary:
    # one run at a time, as the plain loop: this part measures what Dask costs, not the vectorized loop
    return campaign.run_campaign(scenario, samples=samples, seed=0, controllers=controllers, store=store,
                                 workers=workers, batch_size=batch, vectorize=1, progress=False, report=False)


def utilisation(summary: campaign.CampaignSummary) -> tuple[float, float]:
    """``(sum of run CPU times / (workers x run_time), sum of run wall times / (workers x run_time))``.

    The first is the share of the workers' time that was simulation CPU; below
    the second when other processes took the cores (a run's wall > its CPU).
    """
    table = campaign.load_store(summary.store, columns=["cpu_time", "wall_time"])
    span = summary.workers * summary.run_time
    return (sum(table.column("cpu_time").to_pylist()) / span, sum(table.column("wall_time").to_pylist()) / span)


def throughput(args: argparse.Namespace, root: Path) -> dict[str, Any]:
    scenario = dataclasses.replace(paper_two_link(), t_final=args.t_final)
    controllers = ["pd"]
    runs = args.samples * len(controllers)
    batch = campaign.default_batch_size(args.samples, 2)
    out: dict[str, Any] = {"samples": args.samples, "t_final": args.t_final, "controllers": controllers}
    print(f"throughput: {runs} runs of {args.t_final} s (pd), batch {batch} samples/task; {load()}")

    # Interleaved repetitions (plain, 1 worker, 2 workers, plain, ...), best of each: a job of another user
    # that loads the cores for a while then hurts every measurement alike, not one of them.
    walls: list[float] = []
    best: dict[int, campaign.CampaignSummary] = {}
    for r in range(args.repeat):
        walls.append(plain_loop(scenario, args.samples, controllers, root / f"plain{r}", batch))
        print(f"  [{r}] plain loop, 1 core : {runs / walls[-1]:6.2f} runs/s ({walls[-1]:.2f} s)  {load()}")
        for workers in (1, 2):
            s = dask_run(scenario, args.samples, controllers, root / f"dask{workers}-{r}", workers, batch)
            print(f"  [{r}] dask, {workers} worker(s)  : {s.runs_per_second:6.2f} runs/s ({s.run_time:.2f} s; "
                  f"warm-up {s.warm_up_time:.2f} s)  {load()}")
            if workers not in best or s.run_time < best[workers].run_time:
                best[workers] = s
    wall = min(walls)
    out["plain"] = {"seconds": wall, "runs_per_s": runs / wall, "all_seconds": walls, "load": load()}
    print(f"best of {args.repeat}:")
    print(f"  plain loop, 1 core : {runs / wall:6.2f} runs/s ({wall:.2f} s)")
    for workers in (1, 2):
        s = best[workers]
        cpu, busy = utilisation(s)
        out[f"dask{workers}"] = {"run_time": s.run_time, "wall_time": s.wall_time, "startup": s.startup_time,
                                 "warm_up": s.warm_up_time,
                                 "runs_per_s": s.runs_per_second, "runs_per_s_with_startup": runs / s.wall_time,
                                 "cpu_utilisation": cpu, "busy_fraction": busy, "load": load()}
        print(f"  dask, {workers} worker(s)  : {s.runs_per_second:6.2f} runs/s ({s.run_time:.2f} s; "
              f"{runs / s.wall_time:.2f} runs/s with {s.startup_time:.2f} s start-up incl. {s.warm_up_time:.2f} s "
              f"warm-up; workers in runs {100 * busy:.0f} % of the time, simulation CPU {100 * cpu:.0f} %)")
    one, two = out["dask1"], out["dask2"]
    out["efficiency"] = two["runs_per_s"] / (2 * one["runs_per_s"])
    out["efficiency_with_startup"] = two["runs_per_s_with_startup"] / (2 * one["runs_per_s_with_startup"])
    out["overhead"] = one["run_time"] / wall - 1.0
    out["overhead_with_startup"] = one["wall_time"] / wall - 1.0
    print(f"  parallel efficiency (2 workers): {100 * out['efficiency']:.1f} % "
          f"({100 * out['efficiency_with_startup']:.1f} % with start-up); target >= 85 %")
    print(f"  Dask overhead vs plain loop (1 core): {100 * out['overhead']:+.1f} % "
          f"({100 * out['overhead_with_startup']:+.1f} % with start-up); target <= 10 %")
    if args.batching:
        s = dask_run(scenario, args.samples, controllers, root / "batch1", 1, 1)
        out["batch1"] = {"runs_per_s": s.runs_per_second, "run_time": s.run_time, "load": load()}
        print(f"  1 worker, 1 sample/task: {s.runs_per_second:6.2f} runs/s vs {one['runs_per_s']:.2f} with "
              f"{batch} samples/task  {load()}")
    return out


def in_process_rate(scenario: Scenario, samples: int, name: str, vectorize: int) -> float:
    """Runs/s of ``run_batch`` in this process (one core, warmed, no Dask, no store) for one controller."""
    uncertainty, options = Uncertainty(), campaign.RunOptions()
    campaign.run_batch(dataclasses.replace(scenario, t_final=min(scenario.t_final, 0.2)), uncertainty, 0,
                       [(0, [name]), (1, [name])], options, min(vectorize, 2))  # warm-up
    work = [(i, [name]) for i in range(samples)]
    start = time.process_time()
    rows = campaign.run_batch(scenario, uncertainty, 0, work, options, vectorize)
    seconds = time.process_time() - start
    failed = sum(r["status"] != "ok" for r in rows)
    if failed:
        print(f"    ({failed} of {samples} runs did not finish)")
    return samples / seconds


def vectorized(args: argparse.Namespace, root: Path) -> dict[str, Any]:
    scenario = dataclasses.replace(paper_two_link(), t_final=args.t_final)
    scenario.controller("pd")  # registers the presets
    out: dict[str, Any] = {"t_final": args.t_final, "lanes": args.lanes, "clock": "process CPU time"}
    print(f"vectorized: runs of {args.t_final} s, one core, CPU time of this process; {load()}")
    for name in ("robust", "pd"):
        rates: dict[int, list[float]] = {}
        for _ in range(args.repeat):
            rates.setdefault(1, []).append(in_process_rate(scenario, args.samples, name, 1))
            print(f"  {name:<7} one at a time : {rates[1][-1]:8.2f} runs/s  {load()}")
            for lanes in args.lanes:
                rates.setdefault(lanes, []).append(in_process_rate(scenario, max(lanes, args.samples), name, lanes))
                print(f"  {name:<7} --vectorize {lanes:<4}: {rates[lanes][-1]:8.2f} runs/s "
                      f"(x{rates[lanes][-1] / rates[1][-1]:.1f})  {load()}")
        best = {lanes: max(r) for lanes, r in rates.items()}
        out[name] = {str(lanes): {"runs_per_s": rate, "speedup": rate / best[1]} for lanes, rate in best.items()}
        print(f"  {name} best of {args.repeat}: " + ", ".join(
            f"B={lanes}: {rate:.1f} runs/s (x{rate / best[1]:.1f})" for lanes, rate in best.items()))
    samples = max(256, args.samples)  # 4 tasks of 64 samples: 2 per worker with 2 workers
    for workers in (1, 2):
        s = campaign.run_campaign(scenario, samples=samples, seed=0, controllers=["robust", "pd"],
                                  store=root / f"vectorized-dask{workers}", workers=workers, vectorize=64,
                                  progress=False, report=False)
        out[f"dask{workers}"] = {"runs_per_s": s.runs_per_second, "run_time": s.run_time, "runs": s.executed,
                                 "vectorize": s.vectorize, "load": load()}
        print(f"  dask, {workers} worker(s), --vectorize 64: {s.runs_per_second:8.2f} runs/s "
              f"({s.executed} runs of robust and pd in {s.run_time:.1f} s)  {load()}")
    return out


def full(args: argparse.Namespace, root: Path) -> dict[str, Any]:
    scenario = paper_two_link()
    scenario.controller("pd")  # loads the registered control laws
    main = "robust" if "robust" in CONTROLLERS else "computed_torque"
    if main != "robust":
        print('  "robust" is not registered: using "computed_torque" instead')
    controllers = [main, "pd"]
    store = Path(args.out) if args.out else root / "full"
    print(f"full: {args.full_samples} samples x {controllers} of the 10 s paper scenario into {store} "
          f"(--vectorize {args.vectorize or 'default'}); {load()}")
    s = campaign.run_campaign(scenario, samples=args.full_samples, seed=args.seed, controllers=controllers,
                              store=store, workers=args.workers, resume=args.resume, progress=True,
                              vectorize=args.vectorize)
    out: dict[str, Any] = {"samples": args.full_samples, "controllers": controllers, "wall_time": s.wall_time,
                           "vectorize": s.vectorize,
                           "run_time": s.run_time, "executed": s.executed, "runs_per_s": s.runs_per_second,
                           "workers": s.workers, "store": str(store), "report": str(s.report), "load": load()}
    print(f"  {s.executed} runs executed in {s.wall_time:.1f} s end to end ({s.runs_per_second:.2f} runs/s, "
          f"{s.workers} workers, {s.vectorize} runs stepped together); {load()}")
    print(s.table())
    rates: dict[str, dict[str, float]] = {}
    for bound in BOUNDS:
        for name, c in campaign.summarize_store(store, controllers, success_bound=bound).items():
            rates.setdefault(name, {})[f"{bound:g}"] = c.success_rate
            print(f"  success rate of {name:<16} with max|e| <= {bound:g} rad over [3, 10] s: "
                  f"{100 * c.success_rate:.1f} % ({c.successes}/{c.runs}; statuses {c.statuses})")
    out["success_rates"] = rates
    return out


def cli_command() -> list[str]:
    """``ffsr-pin`` as installed next to this interpreter (what a user types), else ``python -m ffsr_pin.cli``."""
    script = Path(sys.executable).with_name("ffsr-pin")
    return [str(script)] if script.exists() else [sys.executable, "-m", "ffsr_pin.cli"]


def cli_campaign(arguments: list[str], store: Path) -> float:
    """Wall time [s] of ``ffsr-pin campaign ARGUMENTS --out STORE --no-progress`` (the whole process)."""
    return cli_campaign_cpu(arguments, store)[0]


def cli_campaign_cpu(arguments: list[str], store: Path) -> tuple[float, float]:
    """``(wall, cpu)`` [s] of ``ffsr-pin campaign ARGUMENTS --out STORE --no-progress``: the CPU time is user plus
    system of the process and of every process it waited for (the embedded cluster's workers), as
    ``/usr/bin/time`` counts it: what the command costs whatever else the machine runs."""
    shutil.rmtree(store, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([*cli_command(), "campaign", *arguments, "--out", str(store), "--no-progress"],
                          capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"ffsr-pin campaign failed ({done.returncode}):\n{done.stdout}\n{done.stderr}")
    print("    " + done.stdout.strip().splitlines()[-1])  # the summary line
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def stored_metrics(store: Path) -> dict[str, list[Any]]:
    table = campaign.load_store(store)
    return table.drop_columns([c for c in campaign.NONDETERMINISTIC_COLUMNS if c in table.column_names]).to_pydict()


def max_relative_difference(a: dict[str, list[Any]], b: dict[str, list[Any]]) -> float:
    """The largest relative difference of the numeric columns of two stores (``inf`` if they hold other runs)."""
    if a.keys() != b.keys() or a["sample"] != b["sample"] or a["controller"] != b["controller"]:
        return float("inf")
    worst = 0.0
    for name, column in a.items():
        for x, y in zip(column, b[name], strict=True):
            if isinstance(x, float) and isinstance(y, float):
                scale = max(abs(x), abs(y), 1e-300)
                # momentum_drift is a relative drift at the rounding level: compared absolutely, as the tests do
                worst = max(worst, abs(x - y) / (1.0 if name == "momentum_drift" else scale))
            elif x != y:
                return float("inf")
    return worst


def cli(args: argparse.Namespace, root: Path) -> dict[str, Any]:
    if args.cli_full_only:
        return {"full": cli_full(args, root)}
    base = [args.cli_file, "--samples", str(args.cli_samples), "--controllers", args.cli_controllers, "--workers", "1"]
    print(f"cli: ffsr-pin campaign {' '.join(base)} --vectorize B, B in {args.cli_lanes}; {load()}")
    walls: dict[int, list[float]] = {}
    for r in range(args.repeat):
        for lanes in args.cli_lanes:
            walls.setdefault(lanes, []).append(cli_campaign([*base, "--vectorize", str(lanes)], root / f"cli-{lanes}"))
            print(f"  [{r}] --vectorize {lanes:<4}: {walls[lanes][-1]:7.2f} s end to end  {load()}")
    best = {lanes: min(w) for lanes, w in walls.items()}
    stores = {lanes: stored_metrics(root / f"cli-{lanes}") for lanes in args.cli_lanes}
    one = args.cli_lanes[-1]
    out: dict[str, Any] = {"command": base, "seconds": walls, "load": load()}
    for lanes in args.cli_lanes[:-1]:
        table = campaign.load_store(root / f"cli-{lanes}")
        stepped = table.column("stepped").to_pylist() if "stepped" in table.column_names else [1] * table.num_rows
        together = sum(1 for s in stepped if s > 1)  # a store without the column (older versions): unknown, 0
        diff = max_relative_difference(stores[lanes], stores[one])
        out[str(lanes)] = {"speedup": best[one] / best[lanes], "max_relative_difference": diff,
                           "stepped_together": together, "runs": len(stepped)}
        print(f"  best of {args.repeat}: --vectorize {lanes} {best[lanes]:.2f} s vs --vectorize {one} "
              f"{best[one]:.2f} s: "
              f"x{best[one] / best[lanes]:.2f} (floor >= 5); {together} of {len(stepped)} runs stepped together; "
              f"stored metrics equal to {diff:.1e} (relative)")
    if args.cli_full:
        out["full"] = cli_full(args, root)
    return out


def cli_full(args: argparse.Namespace, root: Path) -> dict[str, Any]:
    """``ffsr-pin campaign FILE --samples N --controllers robust,pd --workers 2`` (default options; N =
    ``--cli-full-samples``, 1 000 for the floor): wall and CPU time of the whole command, with the load."""
    full_args = [args.cli_file, "--samples", str(args.cli_full_samples), "--controllers", "robust,pd",
                 "--workers", "2"]
    start_load = load()
    print(f"cli full: ffsr-pin campaign {' '.join(full_args)}; {start_load}")
    wall, cpu = cli_campaign_cpu(full_args, root / "cli-full")
    floor = " (floor <= 60 s)" if args.cli_full_samples == 1000 else ""
    print(f"  {wall:.1f} s end to end{floor}, {cpu:.1f} CPU-s (user + system, the workers included)  {load()}")
    return {"command": full_args, "seconds": wall, "cpu_seconds": cpu, "load_before": start_load, "load": load()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=48, help="samples of the throughput runs")
    parser.add_argument("--t-final", type=float, default=2.0, help="duration of the throughput runs [s]")
    parser.add_argument("--repeat", type=int, default=2, help="repetitions of each measurement (best kept)")
    parser.add_argument("--batching", action="store_true", help="also measure one sample per task")
    parser.add_argument("--vectorized", action="store_true", help="runs/s one at a time vs --vectorize B")
    parser.add_argument("--lanes", type=int, nargs="+", default=[8, 32, 128, 512], help="the B of --vectorized")
    parser.add_argument("--vectorize", type=int, default=None, help="--vectorize of the --full campaign")
    parser.add_argument("--full", action="store_true", help="run the 1 000-sample paper campaign")
    parser.add_argument("--full-only", action="store_true", help="skip the throughput part")
    parser.add_argument("--full-samples", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--resume", action="store_true", help="resume the --full store in --out")
    parser.add_argument("--out", default=None, help="store of the --full campaign (default: a temporary folder)")
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    parser.add_argument("--cli", action="store_true", help="time ffsr-pin campaign FILE --vectorize B end to end")
    parser.add_argument("--cli-file", default="examples/paper_two_link.toml")
    parser.add_argument("--cli-samples", type=int, default=64)
    parser.add_argument("--cli-controllers", default="robust")
    parser.add_argument("--cli-lanes", type=int, nargs="+", default=[32, 1], help="the last one is the reference")
    parser.add_argument("--cli-full", action="store_true", help="with --cli: the 1 000-sample campaign, 2 workers")
    parser.add_argument("--cli-full-samples", type=int, default=1000,
                        help="samples of --cli-full (e.g. 100 to iterate; the floor is on 1000)")
    parser.add_argument("--cli-full-only", action="store_true", help="with --cli: only the --cli-full campaign")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench_campaign_"))
    figures: dict[str, Any] = {}
    try:
        if not args.full_only:
            figures["throughput"] = throughput(args, root)
        if args.vectorized:
            figures["vectorized"] = vectorized(args, root)
        if args.cli:
            figures["cli"] = cli(args, root)
        if args.full or (args.full_only and not args.cli):
            figures["full"] = full(args, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)  # the --full store survives only in --out
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
