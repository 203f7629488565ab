"""Docs that stay true: the figures, tables and outputs the documentation quotes, produced from the code.

Each generated block sits between ``<!-- BEGIN generated: NAME (...) -->`` and ``<!-- END generated: NAME -->``
in a page (the markers of ``ffsr_pin.control.registry.update_docs``, one mechanism for every generated block):

* ``scenario-keys`` (docs/cli.md): every table and key of a scenario file, written from the declared schema
  (``ffsr_pin.scenario.files.reader.key_list``: the tables of ``scenario.files.schema``), whose completeness
  ``tests/test_docs_numbers.py`` checks against the keys the reader accepts (cheap);
* ``check-two-link`` (docs/cli.md): what ``ffsr-pin check two_link`` prints (about a second);
* ``reproduction-table`` (docs/reproduction.md): the comparison table of the paper scenario's six
  controllers (examples/two_link.py's runs, about 30 s on one core; wall times left out);
* ``own-urdf-check`` (docs/tutorials/own-urdf.md): what ``ffsr-pin check`` prints for the tutorial's URDF;
* ``own-urdf-compare``, ``arm-on-satellite-compare`` (the tutorials): what ``ffsr-pin compare`` prints for the
  tutorial's own URDF and scenario file (taken from the page's code blocks) and for
  examples/panda_on_base.toml (about 40 s; wall times left out).

``python benchmarks/docs_numbers.py`` rewrites the blocks (and, with ``--figures``, the ``robust`` figures in
docs/img/); ``--check`` exits 1, printing a diff, when a committed block differs from what the code prints now
(``--quick``: only the cheap blocks). CI runs ``--check``.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import io
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ["paper", "robust", "model_free", "nn_nominal", "pd", "computed_torque"]
ROBUST_FIGURES = ["fig1_model", "fig2_tracking_joint1", "fig3_tracking_joint2", "fig4_torque_joint1",
                  "fig5_torque_joint2", "errors", "base"]


def scenario_keys() -> str:
    """Every table and key of a scenario file: the declared schema's key list, in file order."""
    from ffsr_pin.scenario.files.reader import key_list

    return "```toml\n" + key_list() + "\n```"


def _check(target: str, folder: Path | None = None) -> str:
    """What ``ffsr-pin check TARGET`` prints, run in ``folder`` (the package path shortened to ``.../ffsr_pin``)."""
    import ffsr_pin
    from ffsr_pin import cli

    stream = io.StringIO()
    here = os.getcwd()
    try:
        if folder is not None:
            os.chdir(folder)
        with contextlib.redirect_stdout(stream):
            code = cli.main(["check", target])
    finally:
        os.chdir(here)
    assert code == 0, f"{target} fails its check"
    package = str(Path(ffsr_pin.__file__).resolve().parent)
    printed = stream.getvalue().replace(package, ".../ffsr_pin").rstrip()
    return f"```text\n$ ffsr-pin check {target}\n{printed}\n```"


def check_two_link() -> str:
    """``ffsr-pin check two_link`` as a newcomer sees it."""
    return _check("two_link")


def own_urdf_check() -> str:
    """The own-URDF tutorial's ``check``, run on the URDF the tutorial itself shows."""
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        (Path(folder) / "my_robot.urdf").write_text(_code_block("docs/tutorials/own-urdf.md", "xml", "<robot"))
        return _check("my_robot.urdf", Path(folder))


def reproduction_table(figures: Path | None = None) -> str:
    """The comparison table of the paper scenario's six controllers (no wall times: they vary from run to run)."""
    from ffsr_pin.analysis import metrics, plots
    from ffsr_pin.analysis.tables import comparison_table
    from ffsr_pin.scenario.presets import paper_two_link

    scenario = paper_two_link()
    summaries = {}
    for name in CONTROLLERS:
        controller = scenario.controller(name)
        result = scenario.run(controller, record_f=hasattr(controller, "Lambda"), progress=False)
        summaries[name] = metrics.summary(result)
        if figures is not None and name == "robust":
            plots.paper_figures(result, figures, prefix="robust_", label=name)
    return comparison_table(summaries, exclude=("wall_time",))


def _code_block(page: str, language: str, containing: str) -> str:
    """The first fenced ``language`` block of ``page`` whose text contains ``containing``."""
    text = (ROOT / page).read_text(encoding="utf-8")
    for match in re.finditer(rf"^```{language}\n(.*?)^```", text, flags=re.M | re.S):
        if containing in match.group(1):
            return match.group(1)
    raise SystemExit(f"{page}: no ```{language} block containing {containing!r}")


def _compare(scenario: Path, controllers: str, shown: str) -> str:
    """What ``ffsr-pin compare`` prints for ``scenario`` (its short table, without the wall times)."""
    import tempfile

    from ffsr_pin import cli
    from ffsr_pin.analysis import metrics
    from ffsr_pin.analysis.tables import terminal_table
    from ffsr_pin.results import SimulationResult

    with tempfile.TemporaryDirectory() as out:
        with contextlib.redirect_stdout(io.StringIO()):
            code = cli.main(["-q", "compare", str(scenario), "--controllers", controllers, "--out", out,
                             "--no-figures"])
        assert code == 0, f"compare {scenario} failed"
        summaries = {name: metrics.summary(SimulationResult.load(Path(out) / f"{name}.npz"))
                     for name in controllers.split(",")}
    return f"```text\n$ {shown}\n{terminal_table(summaries, exclude=('wall_time',))}\n```"


def own_urdf_compare() -> str:
    """The own-URDF tutorial's compare, run on the URDF and scenario file the tutorial itself shows."""
    import tempfile

    page = "docs/tutorials/own-urdf.md"
    with tempfile.TemporaryDirectory() as folder:
        (Path(folder) / "my_robot.urdf").write_text(_code_block(page, "xml", "<robot"))
        (Path(folder) / "my_robot.toml").write_text(_code_block(page, "toml", "[controller]"))
        return _compare(Path(folder) / "my_robot.toml", "computed_torque,pd",
                        "ffsr-pin compare my_robot.toml --controllers computed_torque,pd --out cmp")


def arm_on_satellite_compare() -> str:
    """The arm-on-satellite tutorial's compare of examples/panda_on_base.toml."""
    return _compare(ROOT / "examples" / "panda_on_base.toml", "computed_torque,pd,robust",
                    "ffsr-pin compare examples/panda_on_base.toml --controllers computed_torque,pd,robust "
                    "--out out/panda-cmp")


#: (page, block name, generator, cheap) of every generated block.
BLOCKS: list[tuple[str, str, Callable[[], str], bool]] = [
    ("docs/cli.md", "scenario-keys", scenario_keys, True),
    ("docs/cli.md", "check-two-link", check_two_link, False),
    ("docs/reproduction.md", "reproduction-table", reproduction_table, False),
    ("docs/tutorials/own-urdf.md", "own-urdf-check", own_urdf_check, False),
    ("docs/tutorials/own-urdf.md", "own-urdf-compare", own_urdf_compare, False),
    ("docs/tutorials/arm-on-satellite.md", "arm-on-satellite-compare", arm_on_satellite_compare, False),
]


def _pattern(name: str) -> re.Pattern[str]:
    name = re.escape(name)
    return re.compile(rf"<!-- BEGIN generated: {name}[^\n]*-->\n.*?<!-- END generated: {name} -->", re.S)


def block(name: str, body: str) -> str:
    return (f"<!-- BEGIN generated: {name} (benchmarks/docs_numbers.py; edit the code, not this) -->\n{body}\n"
            f"<!-- END generated: {name} -->")


def committed(page: str, name: str) -> str:
    """The generated block ``name`` as committed in ``page``."""
    match = _pattern(name).search((ROOT / page).read_text(encoding="utf-8"))
    if match is None:
        raise SystemExit(f"{page}: no generated block {name!r}")
    return match.group(0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="exit 1 when a committed block differs")
    parser.add_argument("--quick", action="store_true", help="only the cheap blocks")
    parser.add_argument("--figures", action="store_true", help="also rewrite the robust figures in docs/img/")
    args = parser.parse_args(argv)
    drift = 0
    for page, name, make, cheap in BLOCKS:
        if args.quick and not cheap:
            continue
        if make is reproduction_table and args.figures and not args.check:
            body = reproduction_table(ROOT / "docs" / "img")
        else:
            body = make()
        new, old = block(name, body), committed(page, name)
        if new == old:
            continue
        if args.check:
            drift += 1
            sys.stdout.writelines(difflib.unified_diff(old.splitlines(True), new.splitlines(True),
                                                       f"{page} (committed)", f"{page} (the code now)"))
            print(f"\n{page}: block {name!r} drifted from what the code prints; run python benchmarks/docs_numbers.py")
        else:
            path = ROOT / page
            text = path.read_text(encoding="utf-8")
            path.write_text(text.replace(old, new), encoding="utf-8")
            print(f"updated {page}: {name}")
    return 1 if drift else 0


if __name__ == "__main__":
    raise SystemExit(main())
