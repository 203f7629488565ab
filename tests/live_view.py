"""``ffsr-pin view RESULT.npz`` as a subprocess, for the live-viewer tests (test_viz.py, test_browser.py).

:class:`ViewCommand` starts the command with this worktree's sources first
on the path and stdin not a terminal, reads its output lines in a thread
(so waits have timeouts), finds the meshcat server it started (its child
process running ``ffsr_pin.viz._serve``) and tells whether a process is gone
(exited, or a zombie nobody reaps). Linux only (``/proc``).
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
URL = re.compile(r"http://127\.0\.0\.1:\d+/static/")


def children(pid: int) -> list[int]:
    """Live child processes of ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()  # after "(comm)": state, ppid, ...
            if int(fields[1]) == pid and fields[0] != "Z":
                found.append(int(entry.name))
    return found


def gone(pid: int) -> bool:
    """``pid`` has exited (or is a zombie: it runs no more)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] == "Z"


def wait_gone(pid: int, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if gone(pid):
            return True
        time.sleep(0.1)
    return gone(pid)


class ViewCommand:
    """``python -m ffsr_pin.cli view RESULT [ARGS]`` running in the background."""

    def __init__(self, result: Path, *args: str) -> None:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (str(SRC), os.environ.get("PYTHONPATH")) if p))
        self.process = subprocess.Popen([sys.executable, "-m", "ffsr_pin.cli", "view", str(result), *args],
                                        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self.server: int | None = None
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.put(line.rstrip("\n"))

    def line(self, timeout: float = 60.0) -> str:
        """The next line of stdout (fails after ``timeout`` seconds, with stderr)."""
        try:
            text = self.lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"no output within {timeout} s; so far {self.seen}; {self.stderr()}") from None
        self.seen.append(text)
        return text

    def stderr(self) -> str:
        if self.process.poll() is None or self.process.stderr is None:
            return "(still running)"
        return "stderr: " + self.process.stderr.read()[-2000:]

    def server_pid(self, timeout: float = 10.0) -> int:
        """The meshcat server process this command started."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for pid in children(self.process.pid):
                try:
                    cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
                except OSError:
                    continue
                if "ffsr_pin.viz import _serve" in cmdline:
                    self.server = pid
                    return pid
            time.sleep(0.1)
        raise AssertionError(f"no meshcat server child of {self.process.pid}")

    def close(self) -> None:
        """Kill the command and its server if they still run (test clean-up, also when a test failed)."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait(timeout=10)
        if self.server is not None and not gone(self.server):
            os.kill(self.server, 9)
