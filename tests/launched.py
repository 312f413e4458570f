"""A cbharl-launch run as tests and tools/soak.py drive it: one harness for every launched graph.

The launcher's output (stdout and stderr) is collected by a thread; the pids of the
node processes it started come from its ``<out>/logs/pids.json``
(:func:`cbharl_bringup.supervision.started_pids`), not from its log lines.
"""

from __future__ import annotations

import csv
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time
from typing import Callable

from cbharl_bringup.results import CSV_FIELDS
from cbharl_bringup.supervision import started_pids

#: The columns of trials.csv that hold a learner's statistics of the trial (not the simulator's figures).
STATS_COLUMNS = [name for name in CSV_FIELDS if name.endswith(("_attacker1", "_attacker2"))
                 and not name.startswith(("return_", "decisions_"))]  # fmt: skip


class LaunchedGraph:
    """One ``cbharl-launch --out OUT ARGS...`` process, in its own session, with ``env`` (default: this one's)."""

    def __init__(self, out: pathlib.Path | str, *args: str, env: dict | None = None) -> None:
        self.out = pathlib.Path(out)
        argv = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--no-progress", "--out", str(self.out), *args]
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True, env=dict(os.environ if env is None else env))  # fmt: skip
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")), daemon=True)
        self._reader.start()

    def pids(self) -> dict[str, list[int]]:
        """Every node process the launcher has started so far, by node name, in order."""
        return started_pids(self.out)

    def rows(self) -> list[dict]:
        """The rows of the run's ``trials.csv``."""
        with (self.out / "trials.csv").open() as rows:
            return list(csv.DictReader(rows))

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def log_tails(self, lines: int = 6) -> str:
        """The last ``lines`` of each node's log, for a failure message."""
        return "\n".join(f"--- {log.name}:\n" + "\n".join(log.read_text(errors="replace").splitlines()[-lines:])
                         for log in sorted((self.out / "logs").glob("*.log")))  # fmt: skip

    def wait_until(self, condition: Callable[[], bool], timeout: float) -> None:
        """Return once ``condition()`` holds; AssertionError, with the launcher's output, if the run ends first or
        ``timeout`` s pass."""
        deadline = time.monotonic() + timeout
        while not condition():
            assert self.proc.poll() is None and time.monotonic() < deadline, self.output
            time.sleep(0.1)

    def wait(self, timeout: float) -> int | None:
        """The launcher's exit code, or None if it is still running after ``timeout`` s."""
        try:
            code = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None
        self._reader.join(timeout=10)
        return code

    def interrupt(self, timeout: float) -> int:
        """Ctrl-C; its exit code (SIGKILL of its group if it has not ended after ``timeout`` s)."""
        os.kill(self.proc.pid, signal.SIGINT)
        code = self.wait(timeout)
        if code is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            code = self.proc.wait()
        return code

    def end(self) -> None:
        """Whatever happened: no process of the run outlives its test or tool."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        for pids in self.pids().values():
            for pid in pids:
                try:
                    os.killpg(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        self._reader.join(timeout=5)
        self.proc.stdout.close()
