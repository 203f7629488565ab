"""``ffsr_pin.model.description`` resolves mesh paths as Pinocchio does: checked against Pinocchio's own URDF loader."""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin
import pytest

from ffsr_pin import description
from urdf_factory import TRIANGLE_STL, meshed_urdf


def pinocchio_path(filename: str, package_dirs: list[str]) -> str | None:
    """The file Pinocchio loads for one visual mesh, or ``None`` when it cannot find it."""
    text = meshed_urdf([filename, filename])
    model = pin.buildModelFromXML(text, pin.JointModelFreeFlyer())
    try:
        geometry = pin.buildGeomFromUrdfString(model, text, pin.GeometryType.VISUAL, package_dirs=package_dirs)
    except ValueError:
        return None
    return str(Path(geometry.geometryObjects[0].meshPath).resolve())


def test_resolution_agrees_with_pinocchio(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for folder in ("first", "second", "ros", "ament/share"):
        (tmp_path / folder / "pkg").mkdir(parents=True)
    (tmp_path / "second" / "pkg" / "only_second.stl").write_text(TRIANGLE_STL)
    for folder in ("first", "second"):
        (tmp_path / folder / "pkg" / "both.stl").write_text(TRIANGLE_STL)
    (tmp_path / "ros" / "pkg" / "ros.stl").write_text(TRIANGLE_STL)
    (tmp_path / "ament" / "share" / "pkg" / "ament.stl").write_text(TRIANGLE_STL)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ros"))
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "ament"))
    dirs = [str(tmp_path / "first"), str(tmp_path / "second")]
    absolute = str(tmp_path / "first" / "pkg" / "both.stl")
    names = ["package://pkg/both.stl", "package://pkg/only_second.stl", "model://pkg/both.stl", "pkg/both.stl",
             absolute, f"file://{absolute}", "package://pkg/ros.stl", "package://pkg/ament.stl",
             "package://pkg/missing.stl", "pkg/missing.stl", str(tmp_path / "missing.stl")]
    found = 0
    for name in names:
        ours = description.resolve_mesh(name, dirs)
        assert (None if ours is None else str(Path(ours).resolve())) == pinocchio_path(name, dirs), name
        found += ours is not None
    assert found == 8  # every form resolves somewhere, and the missing ones do not
    text = meshed_urdf(names[:2] + names[-3:])
    assert description.missing_meshes(text, dirs) == names[-3:]
