"""``ffsr-pin campaign``: a Monte-Carlo robustness campaign on Dask, streamed into a Parquet store."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from ..control.registry import resolve_controller
from ..exceptions import ConfigurationError, FeatureUnavailable
from .common import EXIT_CHECK_FAILED, EXIT_OK, PROG, Command, Output, add_package_dir, package_dir_option


def cmd_campaign(args: argparse.Namespace) -> int:
    """``ffsr-pin campaign``: a Monte-Carlo campaign into a Parquet store; exit 1 when runs are missing."""
    from .. import campaign

    out = Output(args.quiet)
    scenario: Any = args.scenario
    file_options: dict[str, Any] = {}
    if args.package_dir and os.path.isfile(scenario):  # the scenario file's robot searches those folders first
        scenario, file_options = campaign.resolve_scenario_and_options(scenario, package_dirs=package_dir_option(args))
    try:
        summary = campaign.run_campaign(
            scenario, samples=args.samples, seed=args.seed, controllers=campaign_controllers(args), store=args.out,
            scheduler=args.scheduler, resume=args.resume, workers=args.workers,
            uncertainty=campaign.load_uncertainty(args.uncertainty),
            progress=not (args.no_progress or args.quiet),
            batch_size=args.batch_size, vectorize=args.vectorize, success_bound=args.success_bound,
            save_series=args.series, simulate_options=file_options)
    except ImportError as error:  # Dask or pyarrow missing: the install hint
        raise FeatureUnavailable(str(error)) from None
    out.result(summary.table())
    out.result(f"{summary.executed} runs executed ({summary.skipped} already stored), {summary.failures} failed, "
               f"{summary.wall_time:.1f} s (--vectorize {summary.vectorize}: {summary.stepping()}); "
               f"store {summary.store}; "
               f"report {summary.report}")
    if not summary.complete:
        print(f"{PROG}: campaign incomplete: {summary.expected - summary.stored} runs missing "
              f"({summary.lost_batches} lost batches); rerun with --resume", file=sys.stderr)
        return EXIT_CHECK_FAILED
    return EXIT_OK


def campaign_controllers(args: argparse.Namespace) -> list[str]:
    """The registered names of ``--controllers`` (presets, ``module:Class``, ``path/to/file.py:Class``); by default
    the scenario file's controller and ``robust`` (``paper`` and ``robust`` for the built-in paper_two_link)."""
    if args.controllers is not None:
        names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    elif os.path.isfile(args.scenario):
        from ..scenario.files.reader import load_spec

        names = [load_spec(args.scenario)["controller"]["name"], "robust"]
    else:
        names = ["paper", "robust"]
    try:
        return list(dict.fromkeys(resolve_controller(name) for name in names))
    except ConfigurationError as error:
        raise ConfigurationError(f"--controllers: {error}") from None


def add_campaign(sub: Any, common: argparse.ArgumentParser, func: Command) -> None:
    """The ``campaign`` subcommand's arguments, run by ``func``."""
    from ..campaign.options import DEFAULT_SUCCESS_BOUND

    p = sub.add_parser(
        "campaign", parents=[common], help="Monte-Carlo robustness campaign on Dask",
        description="Sample the uncertainty of a scenario and run every sample for each controller "
                    "(embedded LocalCluster, or --scheduler tcp://host:port). Results stream into a Parquet store.")
    p.add_argument("scenario", help="scenario TOML file, or the built-in name paper_two_link")
    p.add_argument("--samples", type=int, required=True, help="number of samples N")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    p.add_argument("--out", required=True, help="store directory")
    p.add_argument("--controllers", default=None, metavar="A,B,...",
                   help="comma-separated presets, module:Class or path/to/file.py:Class (default: the file's "
                        "controller and robust; paper,robust for paper_two_link)")
    p.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    p.add_argument("--resume", action="store_true", help="run only the pairs missing from the store")
    p.add_argument("--workers", type=int, default=None, help="workers of the embedded cluster (default: cores)")
    p.add_argument("--batch-size", type=int, default=None, help="samples per task (default: --vectorize, or "
                   "N / (4 workers) between 1 and 8 when runs go one at a time)")
    p.add_argument("--vectorize", type=int, default=None, metavar="B",
                   help="runs of a controller stepped together as one array computation inside a task "
                        "(1: one at a time; default N / (2 workers), at most 128); results do not depend on it")
    p.add_argument("--uncertainty", default=None,
                   help="TOML file with an [uncertainty] table (or top-level keys), or 'none'")
    p.add_argument("--success-bound", type=float, default=DEFAULT_SUCCESS_BOUND,
                   help=f"success bound on the worst tracking error [rad] (default {DEFAULT_SUCCESS_BOUND})")
    p.add_argument("--series", action="store_true", help="also store every run's time series")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (as --quiet)")
    add_package_dir(p)
    p.set_defaults(func=func)
