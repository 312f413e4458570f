"""The DDS environment the launcher gives its nodes: the user's discovery range wins over the LOCALHOST default.

(The default, and a packet capture that sees no UDP of the graphs outside loopback,
are checked on the launcher runs of ``test_learner_graph.py``.)
"""

from __future__ import annotations

import pathlib
import re
import sys
import time

import pytest

from conftest import wait_for_line
from rosprobe import alive, environ_of, stop

pytestmark = pytest.mark.graph


def environ_after_exec(pid: int, module: str, deadline: float = 60.0) -> dict[str, str]:
    """The environment of ``pid`` once it runs ``module`` (read in the middle of its exec, /proc shows none)."""
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        if module in pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
            return environ_of(pid)
        time.sleep(0.1)
    raise AssertionError(f"pid {pid} did not run {module} within {deadline:.0f} s")


def test_a_users_discovery_range_reaches_every_node_the_launcher_starts(spawn, tmp_path, monkeypatch):
    # OFF: no discovery at all, so this stays on loopback too; the launcher then waits for a simulator it cannot see.
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
    launcher = spawn(sys.executable, "-m", "cbharl_bringup.ros.launch", "--no-progress", "--algorithm", "cbhaql", "--trials", "1",
                     "--out", str(tmp_path))  # fmt: skip
    started = [wait_for_line(launcher, re.compile(rf"started {name} \(pid (\d+)\)"), 120) for name in ("simulator", "retrieval")]
    pids = [int(re.search(r"pid (\d+)", line).group(1)) for line in started]
    ranges = [environ_after_exec(pid, module).get("ROS_AUTOMATIC_DISCOVERY_RANGE")
              for pid, module in zip(pids, ("cbharl_sim.ros.simulator_node", "cbharl_cbr.ros.retrieval_node"))]
    assert ranges == ["OFF", "OFF"]
    stop(launcher)  # Ctrl-C
    assert launcher.returncode == 130
    assert not [pid for pid in pids if alive(pid)]
