"""Thread discipline: a closed loop started as a user starts it, next to a process that uses BLAS on all cores.

A control loop works on small arrays; a BLAS thread pool gains it nothing and, on a machine doing other
things, makes every small product wait for threads that another process is using (docs/performance.md,
*Thread pools*). This benchmark runs the same command twice per round, interleaved:

* **as a user starts it**: ``ffsr-pin simulate FILE --controller NAME`` with the environment as it is
  (no ``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS``: NumPy's OpenBLAS starts one thread per core);
* **every pool forced to one thread**: the same command with ``OMP_NUM_THREADS=1``,
  ``OPENBLAS_NUM_THREADS=1``, ``MKL_NUM_THREADS=1``;

while a competing process multiplies 1000 x 1000 matrices with BLAS on all cores. It reports the loop's
own time (``meta.wall_time`` of ``metrics.json``: the control loop, without start-up) and the wall time
of the whole command, best of ``--repeat``, and their ratio (floor: <= 1.3).

    python benchmarks/bench_threads.py [--file examples/panda_on_base.toml] [--controller robust] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMPETITOR = """
import numpy as np
a = np.random.default_rng(0).random((1000, 1000))
while True:
    a = a @ a
    a /= np.abs(a).max()
"""
ONE_THREAD = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
POOL_VARIABLES = (*ONE_THREAD, "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load {one:.2f}/{five:.2f} (1/5 min) on {os.cpu_count()} cores"


def command() -> list[str]:
    """``ffsr-pin`` as installed next to this interpreter (what a user types), else ``python -m ffsr_pin.cli``."""
    script = Path(sys.executable).with_name("ffsr-pin")
    return [str(script)] if script.exists() else [sys.executable, "-m", "ffsr_pin.cli"]


def run(args: argparse.Namespace, out: Path, limited: bool) -> tuple[float, float]:
    """``(loop seconds, command seconds)`` of one ``ffsr-pin simulate``."""
    env = {k: v for k, v in os.environ.items() if k not in POOL_VARIABLES}  # as a user's shell: nothing set
    if limited:
        env.update(ONE_THREAD)
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    subprocess.run([*command(), "simulate", args.file, "--controller", args.controller, "--out", str(out),
                    "--no-figures", "-q"], env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    meta = json.loads((out / "metrics.json").read_text())["meta"]
    return float(meta["wall_time"]), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--file", default="examples/panda_on_base.toml")
    parser.add_argument("--controller", default="robust")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-competitor", action="store_true", help="measure on the machine as it is")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bench_threads_"))
    competitor = None if args.no_competitor else subprocess.Popen(
        [sys.executable, "-c", COMPETITOR], env={k: v for k, v in os.environ.items() if k not in POOL_VARIABLES})
    best: dict[bool, tuple[float, float]] = {}
    try:
        time.sleep(1.0)
        print(f"ffsr-pin simulate {args.file} --controller {args.controller}"
              f"{'' if args.no_competitor else ', a BLAS process on all cores beside it'}; {load()}")
        for r in range(args.repeat):
            for limited in (False, True):
                loop, wall = run(args, root / f"run-{int(limited)}", limited)
                old = best.get(limited)
                best[limited] = (min(loop, old[0]), min(wall, old[1])) if old else (loop, wall)
                label = "every pool one thread" if limited else "as a user starts it "
                print(f"  [{r}] {label}: loop {loop:7.2f} s, command {wall:7.2f} s  {load()}")
    finally:
        if competitor is not None:
            competitor.kill()
            competitor.wait()
        shutil.rmtree(root, ignore_errors=True)
    (user_loop, user_wall), (one_loop, one_wall) = best[False], best[True]
    print(f"best of {args.repeat}: loop {user_loop:.2f} s vs {one_loop:.2f} s: ratio {user_loop / one_loop:.2f} "
          f"(floor <= 1.3); whole command {user_wall:.2f} s vs {one_wall:.2f} s: ratio {user_wall / one_wall:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "file": args.file, "controller": args.controller, "competitor": not args.no_competitor,
            "loop": {"user": user_loop, "one_thread": one_loop, "ratio": user_loop / one_loop},
            "command": {"user": user_wall, "one_thread": one_wall, "ratio": user_wall / one_wall}}, indent=2))


if __name__ == "__main__":
    main()
