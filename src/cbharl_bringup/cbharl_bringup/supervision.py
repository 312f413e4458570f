"""The node processes of a run: started, watched, stopped (no rclpy: it runs programs and reads their exit codes).

Each node runs in a process of its own (or every node in one container, ``--compose``), started
in its own session with the workspace environment: its parameters in ``<out>/params/<node>.yaml``,
its output in ``<out>/logs/<node>.log``, its pid in ``<out>/logs/pids.json``. They are stopped as
``ros2 launch`` stops its nodes: SIGINT to each process group, SIGTERM to those left after
:data:`SIGINT_GRACE`, SIGKILL after :data:`SIGTERM_GRACE` more.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

from cbharl_bringup.status import RunStatus
from cbharl_framework import ros_env
from cbharl_framework.files import atomic_write_text

SIGINT_GRACE = 5.0  # [s] after SIGINT, then SIGTERM: ros2 launch's sigterm_timeout; a learner's final save takes far less
SIGTERM_GRACE = 5.0  # [s] after SIGTERM, then SIGKILL: ros2 launch's sigkill_timeout
SIGKILL_WAIT = 5.0  # [s] for the SIGKILLed to end (a loaded machine took seconds); the outputs are written after it anyway
STOP_POLL = 0.02  # [s] between looks at the stopping processes: the stop ends this soon after the last one exits
REAP_TIMEOUT = 1.0  # [s] per process at the end, to collect the exit code of one that has just ended for run.json
LOG_TAIL = 8  # lines of a dead node's log quoted in the run's failure
STARTED_LINE = "started {name} (pid {pid})"  # said at each start of a node
PIDS_FILE = "pids.json"  # in <out>/logs/: every node process started, by node name, rewritten at each start

# Started in each child before its module: the child gets SIGTERM if the launcher dies
# (Linux PR_SET_PDEATHSIG), so that no node outlives a killed launcher.
_CHILD = (
    "import ctypes, runpy, signal, sys\n"
    "try:\n    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)\nexcept (OSError, AttributeError):\n    pass\n"
    "module = sys.argv.pop(1)\nsys.argv[0] = module\n"
    "try:\n    runpy.run_module(module, run_name='__main__', alter_sys=True)\n"
    "except KeyboardInterrupt:\n    print(module.rsplit('.', 1)[-1] + ': interrupted while starting', file=sys.stderr)\n    sys.exit(130)\n"
)


def started_pids(out: pathlib.Path | str) -> dict[str, list[int]]:
    """Every node process the launcher writing to ``out`` has started so far, by node name, in order ({} before any)."""
    try:
        return json.loads((pathlib.Path(out) / "logs" / PIDS_FILE).read_text())
    except FileNotFoundError:
        return {}


@dataclasses.dataclass(frozen=True)
class NodeKind:
    """What a node of the graph is: one record of the launcher's table (:data:`cbharl_bringup.ros.nodes.NODES`)."""

    node: str  # its ROS name (a per-robot node's namespace is its robot's: /attacker1/learner)
    module: str  # what its process runs (python -m MODULE)
    settings: tuple[type, ...] = ()  # the settings dataclasses it declares as parameters (asked for run.json)
    learner: bool = False  # it learns: it saves checkpoints, and a respawn resumes from its last one
    per_robot: bool = False  # one per attacker, in the robot's namespace
    cases: bool = False  # only for the algorithms that use the case base (algorithms.GRAPH_CASES)
    tool: bool = False  # --record, --foxglove: it takes every topic, so it starts before the other nodes
    heartbeat: bool = False  # it says its status on /diagnostics every second: the stall watch hears it


@dataclasses.dataclass
class NodeSpec:
    """One node process of the graph (or the container of ``--compose``)."""

    name: str  # for messages and log files: simulator, retrieval, learner_attacker1, ...
    kind: NodeKind
    namespace: str  # the node's namespace ("" = /)
    params: dict  # written to <out>/params/<name>.yaml
    extra_params_files: list = dataclasses.field(default_factory=list)
    robot: int | None = None  # a per-robot node's robot

    @property
    def node_name(self) -> str:
        """The node's fully qualified ROS name."""
        return f"{self.namespace}/{self.kind.node}"


class Child:
    """A running node process, or a container of several nodes (``members``)."""

    def __init__(self, spec: NodeSpec, argv: list[str], proc: subprocess.Popen, members: list[NodeSpec] | None = None) -> None:
        self.spec, self.argv, self.proc = spec, argv, proc
        self.members = members or [spec]
        self.respawns = 0
        self.resumes: list[dict] = []  # learners: per respawn, what it resumed from (trials learned before, checkpoint's)
        self.exit_codes: list[int] = []  # of the processes before the current one
        self.noticed: int | None = None  # pid whose exit was handled

    def all_exit_codes(self) -> list:
        """Exit codes of every process of this node so far (None: still running)."""
        return self.exit_codes + ([] if self.noticed == self.proc.pid else [self.proc.returncode])


def params_yaml(values: dict) -> str:
    """A params file for whichever node loads it (key ``/**``), values in YAML."""
    if not values:
        return "/**:\n  ros__parameters: {}\n"
    lines = ["/**:", "  ros__parameters:"]
    for name, value in values.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, float):
            text = repr(float(value))
        elif isinstance(value, int):
            text = str(value)
        else:
            text = json.dumps(str(value))  # a JSON string is a YAML string
        lines.append(f"    {name}: {text}")
    return "\n".join(lines) + "\n"


class Supervisor:
    """The run's node processes: started with their ``--ros-args`` (``remaps`` for the graph's namespace), watched, stopped."""

    def __init__(self, out: pathlib.Path, remaps: list[str], status: RunStatus) -> None:
        self.out, self.remaps, self.status = out, remaps, status
        self.env: dict[str, str] = {}  # every node process starts with this environment (the workspace's)
        self.children: dict[str, Child] = {}  # by spec name: a node's process, or the container
        self.host: dict[str, str] = {}  # node spec name -> the child running it (itself, or the container)
        self.started_nodes: collections.Counter = collections.Counter()  # fully qualified node name -> processes of it started
        self.pids: dict[str, list[int]] = {}  # spec name -> the pid of each start (<out>/logs/pids.json)
        self.pids_unwritten = False  # a write of pids.json failed (warned once)
        self.stopping = False

    def prepare(self) -> str | None:
        """Make the output folders and the nodes' environment, before anything starts: None, or the one line of a
        refusal (a folder that cannot be made or written, a bad ROS environment, the workspace not built)."""
        try:
            (self.out / "logs").mkdir(parents=True, exist_ok=True)
            (self.out / "checkpoints").mkdir(parents=True, exist_ok=True)
        except OSError as err:
            return f"--out {self.out}: cannot create it ({err.strerror or err})"
        for folder in (self.out, self.out / "logs", self.out / "checkpoints"):
            problem = ros_env.unwritable(folder)
            if problem:  # a run whose learning or results cannot be saved is not started
                return f"--out: {problem}"
        ros_env.apply_defaults(os.environ)
        try:
            ros_env.check_environment(os.environ)  # the launcher's own rclpy; its nodes check theirs
            env = ros_env.workspace_environ()
        except (ros_env.EnvironmentProblem, ros_env.WorkspaceError) as err:
            return str(err)
        self.env = env | {"PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0", "ROS_LOG_DIR": str(self.out / "logs" / "ros")}
        for stale in [*(self.out / "checkpoints").glob("*.ckpt"), *(self.out / "logs").glob("*.log")]:
            stale.unlink()  # a new run: the learners start fresh
        return None

    def ros_args(self, spec: NodeSpec) -> list[str]:
        """Node ``spec``'s ``--ros-args`` (its params file written first)."""
        params_file = self.out / "params" / f"{spec.name}.yaml"
        atomic_write_text(params_file, params_yaml(spec.params))
        ros_args = ["--ros-args"]
        if spec.namespace:
            ros_args += ["-r", f"__ns:={spec.namespace}"]
        ros_args += self.remaps + ["--params-file", str(params_file)]
        for extra in spec.extra_params_files:
            ros_args += ["--params-file", str(pathlib.Path(extra).resolve())]
        return ros_args

    def start(self, spec: NodeSpec, members: list[NodeSpec] | None = None, member_option: str = "") -> Child:
        """Start node ``spec``'s process; or, with ``members``, one container (``spec``) running those nodes, each given
        to it after ``member_option``."""
        argv = [sys.executable, "-c", _CHILD, spec.kind.module]
        if members is None:
            argv += self.ros_args(spec)
        else:
            for member in members:
                argv += [member_option, member.kind.module, *self.ros_args(member)]
        log = open(self.out / "logs" / f"{spec.name}.log", "ab")  # noqa: SIM115 - kept by the child
        try:
            proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=self.env,
                                    start_new_session=True)  # fmt: skip
        finally:
            log.close()
        child = self.children.get(spec.name)
        if child is None:
            child = self.children[spec.name] = Child(spec, argv, proc, members)
        else:
            child.argv, child.proc = argv, proc
        for member in child.members:
            self.started_nodes[member.node_name] += 1
            self.host[member.name] = spec.name
        self.pids.setdefault(spec.name, []).append(proc.pid)
        try:  # for tools that watch the run; a run does not fail for it (a full disk fails it where it matters)
            atomic_write_text(self.out / "logs" / PIDS_FILE, json.dumps(self.pids))
        except OSError as err:
            if not self.pids_unwritten:
                self.pids_unwritten = True
                self.status.warnings.append(f"cannot write logs/{PIDS_FILE} ({err.strerror or err}): it lists the nodes' "
                                            f"pids up to its last write only")  # fmt: skip
        self.status.say(STARTED_LINE.format(name=spec.name, pid=proc.pid))
        return child

    def child_of(self, node: str) -> Child:
        """The process that runs node ``node`` (a spec name): its own, or the container."""
        return self.children[self.host[node]]

    def exits(self) -> list[tuple[str, Child, int]]:
        """(name, child, exit code) of each process that ended since the last look (none once the run stops)."""
        ended = []
        for name, child in list(self.children.items()):
            code = child.proc.poll()
            if code is None or self.stopping or child.noticed == child.proc.pid:
                continue
            child.noticed = child.proc.pid
            child.exit_codes.append(code)
            ended.append((name, child, code))
        return ended

    def ended_while_starting(self, nodes: list[str]) -> tuple[str, int] | None:
        """(process name, exit code) of the first process of nodes ``nodes`` that has ended, else None (a container once)."""
        for name in dict.fromkeys(self.host[node] for node in nodes):
            code = self.children[name].proc.poll()
            if code is not None:
                return name, code
        return None

    def log_tail(self, name: str, lines: int = LOG_TAIL) -> str:
        try:
            text = (self.out / "logs" / f"{name}.log").read_text(errors="replace").rstrip().splitlines()
        except OSError:
            return ""
        return "\n".join("    " + line for line in text[-lines:])

    def last_error(self, name: str) -> str:
        """The last line of a node's log that says what went wrong: its refusal or its last error, not rclpy's noise after it."""
        lines = self.log_tail(name, lines=20).splitlines()
        for line in reversed(lines):
            line = line.strip()
            if line and "Failed to publish log message to rosout" not in line and (not line.startswith("[") or "[ERROR]" in line):
                return line
        return lines[-1].strip() if lines else ""

    def refused(self, name: str, code: int) -> bool:
        """A node that exited with code 2 refused its start-up input: the run fails as bad setup, with the node's one line."""
        if code != 2:
            return False
        self.status.failed, self.status.bad_setup = self.last_error(name) or f"{name} refused to start (exit code 2)", True
        return True

    def kill(self, name: str) -> None:
        """SIGKILL process ``name``'s group (a stopped process too): its exit is seen at the next look, as any death."""
        os.killpg(self.children[name].proc.pid, signal.SIGKILL)

    def stop(self, while_waiting=None) -> None:
        """SIGINT to every node; SIGTERM after SIGINT_GRACE; SIGKILL after SIGTERM_GRACE more.

        ``while_waiting()`` runs once the nodes have their SIGINT, while they shut down.
        """
        self.stopping = True
        running = [c for c in self.children.values() if c.proc.poll() is None]
        for sig, grace in ((signal.SIGINT, SIGINT_GRACE), (signal.SIGTERM, SIGTERM_GRACE), (signal.SIGKILL, SIGKILL_WAIT)):
            for child in running:
                try:
                    os.killpg(child.proc.pid, sig)
                except ProcessLookupError:
                    pass
            if sig != signal.SIGINT:
                self.status.say(f"sent {signal.Signals(sig).name} to " + ", ".join(c.spec.name for c in running))
            elif while_waiting is not None:
                while_waiting()
            deadline = time.monotonic() + grace
            while running and time.monotonic() < deadline:
                running = [c for c in running if c.proc.poll() is None]
                time.sleep(STOP_POLL)
            if not running:
                break
        for child in self.children.values():
            try:
                child.proc.wait(timeout=REAP_TIMEOUT)
            except subprocess.TimeoutExpired:
                pass
