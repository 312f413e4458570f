"""Session setup for every test: a private ROS domain and the project's DDS defaults.

This runs before any test module imports rclpy, so the test process and every
child it starts (children inherit os.environ) use them. The workspace
environment itself must be in place when pytest starts (the dynamic loader reads
LD_LIBRARY_PATH only at process start): `make test` or `tools/wsrun python -m pytest`.
"""

from __future__ import annotations

import os
import re
import secrets
import select
import signal
import subprocess
import time

import pytest

# Domain 0 is everyone's default; 1..101 keeps Fast DDS's ports in the valid range on Linux.
# A random domain per run keeps parallel runs on this machine apart.
if "ROS_DOMAIN_ID" not in os.environ:
    os.environ["ROS_DOMAIN_ID"] = str(1 + secrets.randbelow(101))

try:
    from cbharl_sim import ros_env
except ImportError:
    pytest.exit("cbharl_sim is not importable: run the tests with 'make test' (or 'tools/wsrun python -m pytest')", 2)

ros_env.apply_defaults(os.environ)
_missing = ros_env.missing(os.environ)
if _missing:
    pytest.exit(
        f"the workspace environment is not applied ({', '.join(_missing)} incomplete): "
        "run the tests with 'make test' (or 'tools/wsrun python -m pytest')",
        2,
    )


def pytest_report_header() -> str:
    return f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}"


def wait_for_line(proc: subprocess.Popen, expected: str | re.Pattern, timeout: float) -> str:
    """Read ``proc``'s stdout until a line equals ``expected`` (or, a pattern, matches it); return that line.

    Fails after ``timeout`` s, or when the process ends first. Reads the pipe itself (not
    through ``proc.stdout``'s buffer, which ``select`` cannot see into) and keeps what it
    read past the line for the next call.
    """
    deadline = time.monotonic() + timeout
    fd = proc.stdout.fileno()
    pending, seen = getattr(proc, "unread_output", ""), []
    while True:
        while "\n" in pending:
            line, pending = pending.split("\n", 1)
            seen.append(line)
            if line.strip() == expected if isinstance(expected, str) else expected.search(line):
                proc.unread_output = pending
                return line
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not select.select([fd], [], [], remaining)[0]:
            break
        chunk = os.read(fd, 65536)
        if not chunk:  # the process ended
            break
        pending += chunk.decode(errors="replace")
    pytest.fail(f"{proc.args} did not print {expected!r} within {timeout:g} s; printed: {seen + [pending]!r}")


@pytest.fixture
def spawn():
    """Start processes in their own sessions; teardown ends them and their children, always."""
    procs: list[subprocess.Popen] = []

    def start(*argv: str) -> subprocess.Popen:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)  # rclpy shuts down cleanly on SIGINT
    for proc in procs:
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stdout.close()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile the numba kernels once, before any test starts node processes.

    On a fresh clone numba's cache is empty; without this every node process of a
    graph test would compile the same kernels at once, minutes on two cores.
    """
    import numpy as np

    from cbharl_agents.teams import make_team, play
    from cbharl_sim.config import SimConfig
    from cbharl_sim.soccer import SoccerBatch

    play(SoccerBatch(SimConfig(), 0, [0]), make_team("q", 0, [0]), 1)
    assert np.isfinite(make_team("q", 0, [0]).learners[0].tables.q).all()
