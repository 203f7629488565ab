"""Files the command line cannot read or write: one ``ffsr-pin: error:`` line naming the file, exit 2, nothing lost.

The command line's error boundary (``cli._main``) turns every refusal of the operating system into one line
naming the path (``FileAccessError``), and the readers of the package's files (``results.reading``) name a
damaged file. Running as root, a read-only folder does not stop a write: that refusal is made here by
making the operating system's call fail (monkeypatch), as it does for another user.
"""

from __future__ import annotations

import errno
import io
import os
import tempfile
import zipfile
from pathlib import Path

import pytest

import ffsr_pin
from ffsr_pin import cli
from ffsr_pin.exceptions import ConfigurationError, ResultFileError
from ffsr_pin.model.check import check_robot
from scenario_factory import scenario_toml

SHORT = scenario_toml(name="short", duration=0.02)


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = cli.main(list(argv))
    return code, capsys.readouterr().err


def one_error_line(err: str, *names: str) -> str:
    """The single error line of ``err``; it names each of ``names``."""
    lines = [line for line in err.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith("ffsr-pin: error: ")]
    assert len(errors) == 1 and "Traceback" not in err, err
    for name in names:
        assert name in errors[0], (name, errors[0])
    return errors[0]


@pytest.fixture(scope="module")
def result_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("result")
    scenario = folder / "short.toml"
    scenario.write_text(SHORT)
    assert cli.main(["simulate", str(scenario), "--out", str(folder), "--no-figures", "--quiet"]) == 0
    return folder / "pd.npz"


def _damaged(kind: str, good: bytes) -> bytes:
    if kind == "truncated":
        return good[: len(good) // 3]
    if kind == "empty":
        return b""
    if kind == "crc":  # one flipped byte inside the array q's compressed data: the archive opens, a CRC fails
        with zipfile.ZipFile(io.BytesIO(good)) as archive:
            info = archive.getinfo("q.npy")
        header = 30 + len(info.filename.encode()) + int.from_bytes(good[info.header_offset + 28:
                                                                        info.header_offset + 30], "little")
        data = bytearray(good)
        data[info.header_offset + header + info.compress_size // 2] ^= 0xFF
        return bytes(data)
    return b"this is not an archive\n"  # "text"


@pytest.mark.parametrize("kind", ["truncated", "empty", "crc", "text"])
def test_a_damaged_result_file_is_one_line_naming_it(result_file: Path, tmp_path: Path, kind: str, capsys) -> None:
    bad = tmp_path / f"{kind}.npz"
    bad.write_bytes(_damaged(kind, result_file.read_bytes()))
    with pytest.raises(ResultFileError, match=f"{kind}.npz: cannot read a simulation result"):
        ffsr_pin.SimulationResult.load(bad)
    code, err = run(capsys, "view", str(bad), "--html", str(tmp_path / "page.html"))
    assert code == 2
    one_error_line(err, str(bad), "cannot read a simulation result")
    assert not (tmp_path / "page.html").exists()


def test_an_output_folder_that_is_a_file_is_refused_before_any_run(tmp_path: Path, capsys, monkeypatch) -> None:
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    in_the_way = tmp_path / "a_file"
    in_the_way.write_text("keep me\n")

    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("a run started although its output folder cannot be written")

    monkeypatch.setattr(ffsr_pin.scenario.presets.Scenario, "run", no_run)
    for command in ("simulate", "compare"):
        for out, reason in ((in_the_way, "exists and is not a folder"),
                            (in_the_way / "sub", "a part of the path is a file, not a folder")):
            code, err = run(capsys, command, str(scenario), "--out", str(out), "--no-figures")
            assert code == 2
            one_error_line(err, str(out), reason)
    assert in_the_way.read_text() == "keep me\n"  # nothing written over


def test_a_folder_that_refuses_files_is_refused_before_any_run(tmp_path: Path, capsys, monkeypatch) -> None:
    """A read-only output folder (made so by the operating system's refusal: root is not refused)."""
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    read_only = tmp_path / "read_only"
    read_only.mkdir()
    real = tempfile.TemporaryFile

    def refused(*args: object, dir: object = None, **kwargs: object) -> object:  # noqa: A002 - tempfile's name
        if dir is not None and Path(str(dir)) == read_only:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(read_only / "tmpabcd"))
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "TemporaryFile", refused)
    ran: list[bool] = []
    monkeypatch.setattr(ffsr_pin.scenario.presets.Scenario, "run", lambda *a, **k: ran.append(True))
    code, err = run(capsys, "simulate", str(scenario), "--out", str(read_only), "--no-figures")
    assert code == 2 and not ran
    line = one_error_line(err, str(read_only), "permission denied")
    assert "tmpabcd" not in line  # the folder is named, not the probe's temporary file


def test_a_write_the_system_refuses_names_the_file_and_keeps_the_old_one(result_file: Path, tmp_path: Path,
                                                                          monkeypatch) -> None:
    """Every write goes through ``atomic_write_bytes``: its refusal names the destination, never the temporary
    file, is an ``OSError`` too, and leaves the file that was there."""
    from ffsr_pin.exceptions import FileAccessError

    result = ffsr_pin.SimulationResult.load(result_file)
    path = tmp_path / "kept.npz"
    path.write_bytes(b"old")

    def refused(*args: object, **kwargs: object) -> object:
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(tmp_path / ".kept.npz.x1.tmp"))

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    with pytest.raises(FileAccessError, match=r"kept\.npz: permission denied") as caught:
        result.save(path)
    assert isinstance(caught.value, OSError) and ".tmp" not in str(caught.value)
    assert path.read_bytes() == b"old"


def test_an_html_page_onto_a_folder_is_one_line(result_file: Path, tmp_path: Path, capsys) -> None:
    folder = tmp_path / "page.html"
    folder.mkdir()
    code, err = run(capsys, "view", str(result_file), "--html", str(folder))
    assert code == 2
    line = one_error_line(err, str(folder), "is a folder, not a file")
    assert ".tmp" not in line
    assert folder.is_dir() and not any(folder.iterdir())


@pytest.mark.parametrize("seed", ["-1", "-7"])
def test_check_with_a_negative_seed_is_one_line(capsys, seed: str) -> None:
    code, err = run(capsys, "check", "two_link", "--seed", seed)
    assert code == 2
    one_error_line(err, "seed must be an integer >= 0", seed)
    robot = ffsr_pin.SpaceRobot.from_urdf(ffsr_pin.TWO_LINK_URDF)
    with pytest.raises(ConfigurationError, match="seed"):
        check_robot(robot, seed=int(seed))


def test_the_boundary_still_lets_a_closed_pipe_through(monkeypatch, capsys) -> None:
    """BrokenPipeError is an OSError: the boundary leaves it to ``main`` (exit 141, no message)."""
    def closed(args: object) -> int:
        raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(cli, "cmd_check", closed)  # build_parser reads the name when main() builds it
    code, err = run(capsys, "check", "two_link")
    assert code == cli.EXIT_BROKEN_PIPE and "error" not in err


def test_a_campaign_store_that_is_a_file_is_refused_before_any_run(tmp_path: Path, capsys) -> None:
    pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")
    scenario = tmp_path / "short.toml"
    scenario.write_text(SHORT)
    in_the_way = tmp_path / "a_file"
    in_the_way.write_text("keep me\n")
    code, err = run(capsys, "campaign", str(scenario), "--samples", "1", "--controllers", "pd", "--out",
                    str(in_the_way), "--workers", "1", "--no-progress")
    assert code == 2  # refused when the manifest is written, before the cluster starts
    one_error_line(err, str(in_the_way), "exists and is not a folder")
    assert in_the_way.read_text() == "keep me\n"
