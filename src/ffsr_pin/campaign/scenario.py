"""What a campaign runs on: the scenario (an object, the built-in name or a TOML file) and the spreads."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..exceptions import ConfigurationError
from ..scenario.perturbation import Uncertainty
from ..scenario.presets import Scenario


def resolve_scenario(scenario_or_path: Scenario | str | os.PathLike[str]) -> Scenario:
    """A :class:`Scenario` as is, the built-in name ``"paper_two_link"``, or a TOML file (``config.load_scenario``)."""
    return resolve_scenario_and_options(scenario_or_path)[0]


def resolve_scenario_and_options(scenario_or_path: Scenario | str | os.PathLike[str], *,
                                 package_dirs: Sequence[str] = ()) -> tuple[Scenario, dict[str, Any]]:
    """:func:`resolve_scenario` and the :func:`~ffsr_pin.simulate` options a scenario FILE states (its
    ``[simulation]`` table and ``[[wrench]]`` tables, ``config.run_options``): every run of the campaign
    gets them, as ``ffsr-pin simulate FILE`` would. ``{}`` for a :class:`Scenario` or the built-in name.
    ``package_dirs`` are searched first for a file's ``package://`` meshes."""
    if isinstance(scenario_or_path, Scenario):
        return scenario_or_path, {}
    text = os.fspath(scenario_or_path)
    if text == "paper_two_link":
        from ..scenario.presets import paper_two_link

        return paper_two_link(), {}
    if not os.path.isfile(text):
        raise ConfigurationError(f"no scenario file {text!r} (or use the built-in name 'paper_two_link')")
    from ..scenario.files.reader import load_spec, run_options, scenario_from_spec

    spec = load_spec(text)
    scenario = scenario_from_spec(spec, base_dir=Path(text).resolve().parent, source=text,
                                  package_dirs=package_dirs)
    return scenario, run_options(spec)


def load_uncertainty(option: str | None) -> Uncertainty | None:
    """The spreads of ``--uncertainty``: ``None`` (the default spreads), ``"none"`` or a TOML file
    with an ``[uncertainty]`` table (or top-level keys).

    Raises:
        ConfigurationError: the file cannot be read, or holds an unknown key or a bad value.
    """
    if option is None:
        return None
    if option == "none":
        return Uncertainty.none()
    import tomllib

    try:
        with open(option, "rb") as handle:
            data = tomllib.load(handle)
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ConfigurationError(f"{option}: cannot read the uncertainty file ({error})") from None
    return Uncertainty.from_mapping(data.get("uncertainty", data))
