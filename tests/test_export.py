"""``ffsr-pin export``: a result as MATLAB ``.mat`` (every array under its result name) or CSV (a header
naming units), written atomically (``ffsr_pin.analysis.export``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from ffsr_pin import cli
from ffsr_pin.analysis import export
from ffsr_pin.exceptions import UsageError
from ffsr_pin.results import SimulationResult
from ffsr_pin.scenario.presets import paper_two_link


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> tuple[SimulationResult, Path]:
    """A short closed-loop run with the network's internals and the true f, plus a 3-D time series
    (as a task-space run's ``ee_rotation``) and one array that is not a time series."""
    scenario = paper_two_link()
    scenario.t_final = 0.02
    run = scenario.run("robust", record_f=True, progress=False)
    rng = np.random.default_rng(0)
    arrays = dict(run.arrays, ee_rotation=rng.normal(size=(len(run), 3, 3)), centres=rng.normal(size=(5, 4)))
    result = SimulationResult(arrays, run.meta, robot_description=run.robot_description,
                              events=[{"time": 0.01, "kind": "switch", "details": {"to": "pd"}}])
    path = tmp_path_factory.mktemp("export") / "robust.npz"
    result.save(path)
    return result, path


def test_mat_holds_every_array_under_its_result_name(saved: tuple[SimulationResult, Path], tmp_path: Path) -> None:
    result, path = saved
    written, notes = export.export_result(path, "mat", tmp_path / "r.mat")
    assert written == tmp_path / "r.mat" and notes == []
    mat = scipy.io.loadmat(written)
    for name, array in result.arrays.items():
        stored = mat[name]
        expected = array.reshape(-1, 1) if array.ndim == 1 else array  # MATLAB has no 1-D arrays: columns
        np.testing.assert_array_equal(stored, expected, err_msg=name)
    assert mat["units"]["tau"][0, 0][0] == "N m" and mat["units"]["q"][0, 0][0] == "rad"
    assert json.loads(str(mat["meta"][0])) == json.loads(json.dumps(result.meta))
    assert json.loads(str(mat["events"][0])) == result.events


def test_csv_header_names_every_column_and_its_unit(saved: tuple[SimulationResult, Path], tmp_path: Path) -> None:
    result, path = saved
    written, notes = export.export_result(path, "csv", tmp_path / "r.csv")
    with open(written, newline="") as stream:
        rows = list(csv.reader(stream))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert data.shape[0] == len(result)
    column = {title: data[:, i] for i, title in enumerate(header)}
    np.testing.assert_array_equal(column["t [s]"], result["t"])  # exact: floats written as repr
    np.testing.assert_array_equal(column["q_2 [rad]"], result["q"][:, 1])
    np.testing.assert_array_equal(column["tau_1 [N m]"], result["tau"][:, 0])
    np.testing.assert_array_equal(column["lambda_hat [-]"], result["lambda_hat"])
    np.testing.assert_array_equal(column["momentum_2 [N s]"], result["momentum"][:, 1])
    np.testing.assert_array_equal(column["momentum_6 [N m s]"], result["momentum"][:, 5])
    np.testing.assert_array_equal(column["ee_rotation_2_3 [-]"], result["ee_rotation"][:, 1, 2])
    assert all(title.endswith("]") and " [" in title for title in header)
    series = [a for a in result.arrays.values() if a.shape[0] == len(result)]
    assert len(header) == sum(int(np.prod(a.shape[1:])) for a in series)
    assert notes == ["not in the CSV (not time series): centres"]


def test_a_failed_export_leaves_the_old_file(saved: tuple[SimulationResult, Path], tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    _, path = saved
    target = tmp_path / "r.mat"
    target.write_bytes(b"old")

    def broken(*args: object, **kwargs: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(scipy.io, "savemat", broken)
    with pytest.raises(OSError, match="disk full"):
        export.export_result(path, "mat", target)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.mat"]  # no temporary file left


def test_unknown_format_is_refused_before_anything_is_read(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="unknown export format 'xlsx'; choose one of mat, csv"):
        export.export_result(tmp_path / "missing.npz", "xlsx")


def test_command_writes_beside_the_result_by_default(saved: tuple[SimulationResult, Path], tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    result, path = saved
    copy = tmp_path / "run.npz"
    copy.write_bytes(path.read_bytes())
    assert cli.main(["export", str(copy), "--format", "csv"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {tmp_path / 'run.csv'}"
    assert cli.main(["-q", "export", str(copy), "--format", "mat", "--out", str(tmp_path / "x.mat")]) == 0
    np.testing.assert_array_equal(scipy.io.loadmat(tmp_path / "x.mat")["q"], result["q"])
    assert cli.main(["export", str(tmp_path / "nothing.npz"), "--format", "mat"]) == 2
    assert "ffsr-pin: error: " in capsys.readouterr().err
