"""Session setup for every test: the two tiers, a private ROS domain and the project's DDS defaults.

Every test module declares one tier with ``pytestmark`` (pytest.ini registers both):

* ``unit``: the pure core (no rclpy, no node, no built workspace); runs under plain
  ``.venv/bin/python -m pytest -m unit`` (this file then puts the packages' source
  directories on ``sys.path``);
* ``graph``: ROS processes and the built workspace. Its environment must be in place
  when pytest starts (the dynamic loader reads LD_LIBRARY_PATH only at process
  start): ``make test`` or ``tools/wsrun .venv/bin/python -m pytest``. Without it a
  graph-tier module is a collection error that says so; ``-m unit`` deselects them.

The domain and the DDS defaults are set before any test module imports rclpy, so the
test process and every child it starts (children inherit os.environ) use them.
"""

from __future__ import annotations

import os
import pathlib
import re
import secrets
import select
import signal
import subprocess
import sys
import time

import pytest
from process_groups import stop_groups

TIERS = ("unit", "graph")
ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents", "cbharl_bringup")  # the pure-Python packages (cbharl_msgs is built)

# Domain 0 is everyone's default; 1..101 keeps Fast DDS's ports in the valid range on Linux.
# A random domain per run keeps parallel runs on this machine apart.
if not os.environ.get("ROS_DOMAIN_ID", "").strip():  # unset or empty (ROS reads empty as unset)
    os.environ["ROS_DOMAIN_ID"] = str(1 + secrets.randbelow(101))
elif not os.environ["ROS_DOMAIN_ID"].strip().isdecimal() or not 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 232:
    sys.exit(f"conftest: ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID'][:20]!r} is not a domain: an integer 0 to 232, or unset")

# The domains a test may use besides its own (launcher runs that must not see each other's graphs):
# ROS_DOMAIN_ID + 1 .. ROS_DOMAIN_ID + EXTRA_DOMAINS, so a run started with ROS_DOMAIN_ID=N keeps to N..N+20.
EXTRA_DOMAINS = 20
MAX_DOMAIN = 232  # the highest domain whose Fast DDS ports (7400 + 250 * domain + ...) are valid UDP ports


def domain_after(k: int) -> int:
    """The k-th domain after ROS_DOMAIN_ID; past MAX_DOMAIN it wraps to 1."""
    return (int(os.environ["ROS_DOMAIN_ID"]) - 1 + k) % MAX_DOMAIN + 1


# pytest-xdist's worker k (gw<k>) keeps to the k-th block of 1 + EXTRA_DOMAINS domains after the run's:
# each worker's graphs are apart from the other's.
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if _WORKER.startswith("gw") and _WORKER[2:].isdecimal() and int(_WORKER[2:]) > 0:  # gw0 keeps the run's
    os.environ["ROS_DOMAIN_ID"] = str(domain_after((1 + EXTRA_DOMAINS) * int(_WORKER[2:])))

try:
    from cbharl_framework import ros_env
except ImportError:  # plain pytest, no workspace environment: the pure packages from their sources (for children too)
    sources = [str(ROOT / "src" / package) for package in PACKAGES]
    sys.path[:0] = sources
    os.environ["PYTHONPATH"] = os.pathsep.join(sources + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
    from cbharl_framework import ros_env

ros_env.apply_defaults(os.environ)


def ros_environment_problem() -> str | None:
    """Why the graph tier cannot run in this process (None: it can)."""
    try:
        missing = ros_env.missing(os.environ)
    except ros_env.WorkspaceError as err:
        return str(err)
    if missing:
        return f"the workspace environment is not applied ({', '.join(missing)} incomplete)"
    return None


ROS_PROBLEM = ros_environment_problem()
GRAPH_HINT = "run them with 'make test' (or 'tools/wsrun .venv/bin/python -m pytest'), or the unit tier alone with '-m unit'"


def declared_tiers(path: pathlib.Path) -> list[str]:
    """The tiers the module-level ``pytestmark`` of test file ``path`` names, read without importing it."""
    found = re.findall(r"^pytestmark\s*=\s*(.+)$", path.read_text(), flags=re.M)
    return [tier for line in found for tier in TIERS if re.search(rf"pytest\.mark\.{tier}\b", line)]


def _selects_graph(config) -> bool:
    """Whether ``-m`` (if given) can select a graph-tier test."""
    markexpr = config.getoption("markexpr", "")
    if not markexpr:
        return True
    from _pytest.mark.expression import Expression

    return Expression.compile(markexpr).evaluate(lambda name: name == "graph")


class NeedsRosEnvironment(pytest.File):
    """A graph-tier module in a process without the ROS environment: one clear collection error, not an import error."""

    def collect(self):
        raise self.CollectError(f"{self.path.name} is graph-tier and {ROS_PROBLEM}: {GRAPH_HINT}")


def pytest_ignore_collect(collection_path, config):
    if ROS_PROBLEM and collection_path.suffix == ".py" and collection_path.name.startswith("test_"):
        if declared_tiers(collection_path) == ["graph"] and not _selects_graph(config):
            return True  # deselected anyway: not imported (it imports rclpy and cbharl_msgs)
    return None


def pytest_pycollect_makemodule(module_path, parent):
    if ROS_PROBLEM and module_path.name.startswith("test_") and "graph" in declared_tiers(module_path):
        return NeedsRosEnvironment.from_parent(parent, path=module_path)
    return None


def pytest_collection_modifyitems(config, items):
    """Every test has exactly one tier marker (its module's ``pytestmark``)."""
    wrong = [f"{item.nodeid}: {[m.name for m in item.iter_markers() if m.name in TIERS]}" for item in items
             if len([m for m in item.iter_markers() if m.name in TIERS]) != 1]  # fmt: skip
    if wrong:
        raise pytest.UsageError("tests without exactly one tier marker (unit or graph):\n" + "\n".join(wrong))


def other_domain(k: int) -> int:
    """The k-th domain (1 <= k <= EXTRA_DOMAINS) after the test's own; past MAX_DOMAIN it wraps to 1."""
    assert 1 <= k <= EXTRA_DOMAINS, k
    return domain_after(k)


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
    try:  # whether it ended (and how) or still runs: a hang and a death print the same nothing
        state = f"it exited with code {proc.wait(timeout=1)}"
    except subprocess.TimeoutExpired:
        state = "it still runs"
    pytest.fail(f"{proc.args} did not print {expected!r} within {timeout:g} s ({state}); printed: {seen + [pending]!r}")


@pytest.fixture
def spawn():
    """Start processes in their own sessions; teardown ends them and their children, always."""
    procs: list[subprocess.Popen] = []

    def start(*argv: str) -> subprocess.Popen:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        procs.append(proc)
        return proc

    yield start
    stop_groups(procs, signal.SIGINT, 5.0)  # rclpy shuts down cleanly on SIGINT
    for proc in procs:
        proc.stdout.close()


LAUNCH_TIMEOUT = 240.0  # [s] for a launcher run of the ``launch`` fixture to end (a busy two-core machine)


@pytest.fixture
def launch():
    """``launch(out, *args, dom=D, env=E)``: a cbharl-launch run (seed 4, more ``args``, more environment ``E``) in ROS
    domain ``D`` (each test's runs in domains of their own: :func:`other_domain`); ``run.wait()`` fails the test with its output if it has not ended
    within LAUNCH_TIMEOUT. Teardown ends every run and its nodes, whatever happened."""
    from launched import LaunchedGraph

    class Launch(LaunchedGraph):
        def wait(self, timeout: float = LAUNCH_TIMEOUT) -> int:
            code = super().wait(timeout)
            if code is None:
                pytest.fail(f"the launcher did not end within {timeout:g} s; its output:\n{self.output}")
            return code

    runs: list[Launch] = []

    def start(out, *args: str, dom: int, env: dict[str, str] | None = None) -> Launch:
        runs.append(Launch(out, "--seed", "4", *args, env=dict(os.environ, **(env or {}), ROS_DOMAIN_ID=str(dom))))
        return runs[-1]

    yield start
    for run in runs:
        run.end()


@pytest.fixture(scope="session", autouse=True)
def compiled_kernels():
    """Compile the numba kernels once, before any test starts node processes.

    On a fresh clone numba's cache is empty; without this every node process of a
    graph test would compile the same kernels at once, minutes on two cores.
    """
    from cbharl_agents.teams import make_team, play
    from cbharl_sim.config import SimConfig
    from cbharl_sim.soccer import SoccerBatch

    play(SoccerBatch(SimConfig(), 0, [0]), make_team("q", 0, [0]), 1)
