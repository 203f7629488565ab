"""Short scenario files for tests: the paper's two-link robot on the paper's trajectory, for a fraction of a second.

One text for the many tests that need a scenario file but not a particular one (the command line, file errors,
the reader's checks, wrenches, controller parameters, torque limits); each test adds or replaces what it is about.
"""

from __future__ import annotations

#: The gains of the ``pd`` controller that the file-reading tests give explicitly.
PD_GAINS = "Kp = 20.0\nKd = 15.0\n"


def scenario_toml(*, duration: float, name: str | None = None, urdf: str = "two_link", controller: str = "pd",
                  controller_lines: str = "", disturbance: bool = False, control_period: float | None = 0.001) -> str:
    """The TOML text of a short scenario: ``[robot]``, ``[controller]`` (``name`` then the lines ``controller_lines``),
    ``[trajectory] kind = "paper"``, with ``disturbance`` the paper's ``[disturbance]``, and ``[simulation]``
    (``duration`` [s], ``control_period`` [s], omitted when ``None``); a top-level ``name`` when given."""
    lines = ["", *([f'name = "{name}"'] if name is not None else []),
             "[robot]", f'urdf = "{urdf}"', "[controller]", f'name = "{controller}"', *controller_lines.splitlines(),
             "[trajectory]", 'kind = "paper"', *(["[disturbance]", 'kind = "paper"'] if disturbance else []),
             "[simulation]", f"duration = {duration!r}",
             *([f"control_period = {control_period!r}"] if control_period is not None else [])]
    return "\n".join(lines) + "\n"
