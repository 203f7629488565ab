"""What a campaign runs on: the scenario (an object, the built-in name or a TOML file), the spreads, and the
description of every run that a store records so that a resume cannot mix campaigns (:func:`describe_runs`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import types
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import ConfigurationError
from ..model.robot import SpaceRobot
from ..scenario.perturbation import Uncertainty
from ..scenario.presets import Scenario
from ..sim.options import SimOptions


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


# ---------------------------------------------------------------------------------------------- what the runs are
#: Arrays with at most this many entries are written out in a run description; larger ones by their digest.
INLINE_ARRAY = 8


def describe_runs(scenario: Scenario, simulate_options: SimOptions | Mapping[str, Any],
                  controllers: Sequence[str]) -> dict[str, Any]:
    """Everything the runs of a campaign compute with, flattened to ``{"path.to[0].leaf": value}``.

    Three parts: ``scenario`` (the :class:`Scenario` object: robot and nominal model, trajectory,
    disturbance, initial state, timing, shared gains, target, events), ``simulate_options`` (what every run
    passes to :func:`~ffsr_pin.simulate`: a file's ``[simulation]`` table and ``[[wrench]]`` tables, and
    the caller's own) and ``controllers.NAME`` (each controller as ``scenario.controller(NAME)`` builds it:
    every parameter it runs with). It describes the resolved OBJECTS, not the file that made them, through
    :func:`describe_value`: an option or attribute added later is part of it without being listed anywhere.
    """
    # the scenario's own options are described with the campaign's, as the runs take them (Scenario.run_options)
    given = scenario.options.merged(SimOptions.from_mapping(simulate_options)).given()
    tree = {"scenario": scenario, "simulate_options": given,
            "controllers": {name: scenario.controller(name) for name in controllers}}
    out: dict[str, Any] = {}

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict) and node:
            for key, item in node.items():
                walk(item, f"{path}.{key}" if path else key)
        elif isinstance(node, list) and any(isinstance(item, (dict, list)) for item in node):
            for i, item in enumerate(node):
                walk(item, f"{path}[{i}]")
        else:
            out[path] = node

    described = describe_value(tree)
    described["scenario"].pop("options", None)  # in "simulate_options"
    # a file's [controller.options] are in the controllers' descriptions (every parameter they run with): not twice,
    # so that stores made before scenarios carried them still resume
    described["scenario"].pop("controller_options", None)
    walk(described, "")
    return out


def describe_value(value: Any) -> Any:
    """A canonical, JSON-serializable description of ``value``: what a computation made with it depends on.

    Generic, so that nothing has to be listed by hand: numbers, strings, lists and mappings as themselves
    (mappings by sorted key; NaN and infinities as strings, so that equal descriptions compare equal);
    NumPy arrays as their values (at most :data:`INLINE_ARRAY` entries) or ``"sha256:... dtype shape"`` of
    their bytes; functions and classes by qualified name; a :class:`~ffsr_pin.SpaceRobot` by its name and
    the dynamics of its Pinocchio model (joints, placements, inertias, limits, damping, friction, armature,
    frames), not by the file it came from; any other object by its type (key ``"(type)"``) and its state
    (dataclass fields, ``__getstate__``, ``__dict__`` or, for compiled objects such as ``pin.Inertia``, what
    they pickle with). Visual geometry and Pinocchio's ``Data`` (work space) are left out.
    """
    return _describe(value, frozenset())


def _describe(value: Any, parents: frozenset[int]) -> Any:
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, (np.ndarray, np.generic)):
        array = np.asarray(value)
        if array.dtype == object:
            return [_describe(item, parents) for item in array.ravel()]
        if array.size > INLINE_ARRAY:
            digest = hashlib.sha256(np.ascontiguousarray(array).tobytes()).hexdigest()[:20]
            return f"sha256:{digest} {array.dtype} {array.shape}"
        flat = [_describe(item.item(), parents) for item in array.ravel()]
        return flat if array.ndim <= 1 else {"shape": list(array.shape), "values": flat}
    if isinstance(value, (types.FunctionType, types.BuiltinFunctionType, types.MethodType, type)):
        return f"{getattr(value, '__module__', '?')}.{getattr(value, '__qualname__', type(value).__name__)}"
    if isinstance(value, (pin.Data, pin.GeometryModel, pin.GeometryData)):
        return None  # work space and visuals: a run does not depend on them
    if id(value) in parents:
        return "(cycle)"
    inner = parents | {id(value)}
    if isinstance(value, Mapping):
        return {str(k): _describe(v, inner) for k, v in sorted(value.items(), key=lambda item: str(item[0]))}
    if isinstance(value, (list, tuple)):
        return [_describe(item, inner) for item in value]
    if isinstance(value, (set, frozenset)):
        return sorted((_describe(item, inner) for item in value), key=lambda d: json.dumps(d, sort_keys=True))
    if isinstance(value, pin.Model):
        return _describe(_model_dynamics(value), inner)
    if isinstance(value, SpaceRobot):  # by its dynamics: the same robot from another file is the same robot
        return {"(type)": "SpaceRobot", "name": value.name, "model": _describe(value.model, inner)}
    if isinstance(value, np.random.Generator):
        return {"(type)": "numpy.random.Generator", "state": _describe(value.bit_generator.state, inner)}
    kind = f"{type(value).__module__}.{type(value).__qualname__}"
    state: Any
    if dataclasses.is_dataclass(value):
        state = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    elif type(value).__getstate__ is not object.__getstate__:
        state = value.__getstate__()
    elif getattr(value, "__dict__", None):
        state = vars(value)
    else:  # compiled objects (pin.SE3, pin.Inertia...): what they pickle with
        try:
            state = list(value.__reduce_ex__(4)[1:3])
        except Exception:  # noqa: BLE001 - an object that cannot say what it holds: its type alone
            state = None
    described = _describe(state, inner)
    return {"(type)": kind, **described} if isinstance(described, dict) else {"(type)": kind, "(state)": described}


def _model_dynamics(model: pin.Model) -> dict[str, Any]:
    """What the dynamics of a Pinocchio model depends on, as arrays and names."""
    return {
        "joints": [f"{name}:{joint.shortname()}" for name, joint in zip(model.names, model.joints, strict=True)],
        "parents": list(model.parents),
        "placements": np.array([placement.homogeneous for placement in model.jointPlacements]),
        "inertias": np.array([inertia.toDynamicParameters() for inertia in model.inertias]),
        "position_limits": np.array([model.lowerPositionLimit, model.upperPositionLimit]),
        "velocity_limit": np.array(model.velocityLimit), "effort_limit": np.array(model.effortLimit),
        "damping": np.array(model.damping), "friction": np.array(model.friction),
        "armature": np.array(model.armature), "gravity": np.array(model.gravity.vector),
        "frames": [f"{frame.name}:{frame.parentJoint}" for frame in model.frames],
        "frame_placements": np.array([frame.placement.homogeneous for frame in model.frames]),
    }
