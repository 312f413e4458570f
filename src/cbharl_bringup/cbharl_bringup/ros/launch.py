"""cbharl-launch: the whole graph (simulator, retrieval service, two learners) as separate processes, or in one.

    cbharl-launch --algorithm cbhaql --trials 300 [--mode lockstep|realtime] [--seed 0] [--out DIR]
                  [--namespace NS] [--respawn | --compose] [--checkpoint-every K] [--sim-params FILE] [--no-progress]
    python -m cbharl_bringup.ros.launch ...

Every option is a field of :class:`LaunchSettings` (``--help`` lists them with their
ranges); one that sets a node's setting takes that setting's default and range.

A plain Python launcher (``ros2 launch`` is not installable from PyPI). It

1. applies the ROS environment defaults (:mod:`cbharl_framework.ros_env`) and starts every
   node with the workspace environment, in its own session, with its output in
   ``<out>/logs/<node>.log`` (its pids in ``<out>/logs/pids.json``) and its parameters in a params file ``<out>/params/<node>.yaml``;
2. starts the simulator (``max_trials`` = ``--trials``) and, for cbhaql and cbr, the
   retrieval service; waits until its own ``/trial_result`` subscription is matched to
   the simulator and the service answers, so that no trial result is missed (in
   lockstep nothing moves before the attackers answer); then starts one learner per
   attacker in its namespace;
3. shows a live progress line (trial, moving-average goal rate, outcome counts);
4. stops after ``--trials`` trials (once both learners reported the last one) or on
   Ctrl-C, as ``ros2 launch`` does: SIGINT to every node, SIGTERM to those left after
   5 s, SIGKILL after 5 more. The learners save their final checkpoints on the way out.
   A node that dies before makes the launcher stop the graph and exit 1 naming it,
   or, with ``--respawn``, start it again (a learner resumes from its checkpoint; a
   simulator plays the trials left);
5. writes ``<out>/``: ``trials.csv`` (per trial: outcome, steps, duration, returns,
   decisions, the learners' statistics), ``checkpoints/attacker{1,2}.ckpt`` (the final
   Q-tables), ``learning_curve.png`` (moving averages of goal/close/block/out) and
   ``run.json`` (the launcher's settings, the configs the nodes run with, seed, git
   commit, command line, nodes, figures), each atomically, and prints the outcome
   table (first and last 100 trials). The configs are what each node said, before the
   first trial, its parameters are (``~/get_parameters``): the launcher's values and
   those of the extra params files (``--sim-params`` ...) as the node merged them.

``--compose`` starts every node in one process instead (``cbharl_framework.ros.container``, each
node with its own ``--ros-args``): the same nodes, topics, services and trials; the simulator
starts paused (``start_paused``) and is resumed once every node is seen. A node then cannot be
respawned alone, so ``--respawn`` is refused with it.

``--namespace NS`` runs the whole graph under ``/NS``: every node's namespace is
prefixed, and the graph's absolute names (``/field_state``, ``/trial_result``,
``/retrieve_case``, ``/clock``, ...: every absolute name of :mod:`cbharl_framework.ros.graph`)
are remapped under it (``-r /field_state:=/NS/field_state``), so two graphs can run in
one ROS domain without seeing each other.
"""

from __future__ import annotations

import argparse
import collections
import csv
import dataclasses
import datetime
import functools
import io
import json
import math
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import numpy as np

from cbharl_agents import algorithms, checkpoint
from cbharl_agents.agent import LearnerNodeSettings
from cbharl_agents.curves import moving_average
from cbharl_framework.files import atomic_write, atomic_write_text, git_commit
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.retrieval import RetrievalConfig, RetrievalNodeSettings
from cbharl_framework import ros_env
from cbharl_framework.node_settings import NodeSettings
from cbharl_sim.config import SimConfig, SimulatorSettings
from cbharl_sim.live_view import FoxgloveSettings
from cbharl_sim.recording import RecorderSettings
from cbharl_framework.inputs import InputFileError, read_input
from cbharl_framework.params_files import ParamsFileError, applies, params_file_sections
from cbharl_framework.settings import SettingError, add_options, build, describe, setting, setting_of
from cbharl_framework.ros import container
from cbharl_framework.ros.writers import ADVICE, WriterWatch
from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES, Outcome

SIGINT_GRACE = 5.0  # [s] after SIGINT, then SIGTERM
SIGTERM_GRACE = 5.0  # [s] after SIGTERM, then SIGKILL
START_TIMEOUT = 60.0  # [s] for the simulator and the service to appear
STATS_TIMEOUT = 10.0  # [s] after the last trial result, for the learners' last statistics
MAX_RESPAWNS = 5  # per node, unless --max-respawns
RESPAWN_CHECKPOINT_EVERY = 1  # trials: --respawn's --checkpoint-every unless given, so that a respawned learner loses nothing
# [s] for the nodes already in the domain to be seen, before any node is started: a Fast DDS participant
# announces itself to every peer every 3 s (leaseDuration_announcementperiod), so after 3.5 s each has been
# heard at least once, even one whose answer to this launcher's first announcements came late or was lost.
DISCOVERY_WAIT = 3.5
DISCOVERY_QUIET = 0.5  # [s] ... and then until no new one has been seen for this long
DISCOVERY_WAIT_MAX = 6.0  # [s] ... but at most this long
NAMES_CHECK_PERIOD = 0.25  # [s] until the first trial: another graph's nodes are looked for this often
PARAMETERS_TIMEOUT = 10.0  # [s] for the nodes to tell their parameters, before the first trial
REQUEST_TIMEOUT = 10.0  # [s] for the simulator to answer a pause or resume request: else the run fails
# [s] --stall-time's default: 10 heartbeats (/diagnostics, every second) of a node missed, on a busy machine too.
STALL_TIME = 10.0
NODE_SETTINGS = {  # node -> the settings dataclasses it declares as parameters
    "simulator": (SimulatorSettings, SimConfig),
    "retrieval": (RetrievalNodeSettings, RetrievalConfig),
    "learner": (LearnerNodeSettings, LearnerConfig),
    "recorder": (RecorderSettings,),
    "foxglove_bridge": (FoxgloveSettings,),
}
#: --record and --foxglove: node spec name -> its module. They start before the other nodes (see start_tools).
TOOL_MODULES = {"recorder": "cbharl_sim.ros.recorder_node", "foxglove_bridge": "cbharl_sim.ros.foxglove_node"}
CONTAINER, CONTAINER_MODULE = container.PROGRAM, container.__name__  # --compose: the one process
STARTED_LINE = "started {name} (pid {pid})"  # said at each start of a node
PIDS_FILE = "pids.json"  # in <out>/logs/: every node process started, by node name, rewritten at each start


def started_pids(out: pathlib.Path | str) -> dict[str, list[int]]:
    """Every node process the launcher writing to ``out`` has started so far, by node name, in order ({} before any)."""
    try:
        return json.loads((pathlib.Path(out) / "logs" / PIDS_FILE).read_text())
    except FileNotFoundError:
        return {}
DISCOVERY_SETTLE = 0.5  # [s] realtime: the simulator stays paused this long after it is seen
OUTCOMES = (Outcome.GOAL, Outcome.CLOSE, Outcome.BLOCK, Outcome.OUT, Outcome.TIMEOUT)
WINDOW = 100  # trials: the progress line's and the table's window
CURVE_WINDOW = 50  # trials: the learning curve's moving average


@dataclasses.dataclass(frozen=True)
class LaunchSettings:
    """Every option of ``cbharl-launch`` (``--name-with-dashes``; :func:`parser` makes them from these fields).

    An option that sets a node's setting takes that setting's default, description and
    range (:func:`~cbharl_framework.settings.setting_of`): ``--seed`` and ``--session`` go to
    the simulator and both learners, ``--mode`` too, ``--algorithm`` and
    ``--checkpoint-every`` to the learners, ``--rate-hz`` and ``--markers-hz`` to the
    simulator, ``--case-file`` to the retrieval service.
    """

    algorithm: str = setting_of(LearnerNodeSettings, "algorithm", description=(
        "The attackers' algorithm (q: Q-learning; haql: the HAQL rule; cbhaql: case-based heuristics; cbr: cases alone, "
        "no learning); the retrieval service runs for cbhaql and cbr"))  # fmt: skip
    trials: int = setting(
        300, "Trials to play (the simulator's max_trials); the launcher stops once both learners reported the last one",
        low=1, high=next(s.high for s in describe(SimulatorSettings) if s.name == "max_trials"),
    )
    mode: str = setting_of(SimulatorSettings, "mode", description=(
        "lockstep: as fast as possible, deterministic; realtime: one tick per timer period, for watching "
        "(the simulator's and the learners' mode)"))  # fmt: skip
    rate_hz: float = setting_of(SimulatorSettings, "rate_hz")
    markers_hz: float | None = setting_of(SimulatorSettings, "markers_hz", default=None, description=(
        f"Rate of /field_markers for RViz [Hz], 0: off (unset: the simulator's {SimulatorSettings().markers_hz:g} in realtime, "
        "off in lockstep)"))  # fmt: skip
    seed: int = setting_of(SimulatorSettings, "seed", description="Run seed of the simulator and the learners")
    session: int = setting_of(SimulatorSettings, "session", description="Session number of the simulator and the learners")
    executor: str = setting_of(NodeSettings, "executor", description=(
        "The rclpy executor of every node (single: SingleThreadedExecutor; events: the experimental EventsExecutor)"))  # fmt: skip
    out: str = setting("", "Output folder (empty: results/<algorithm>-seed<seed>)")
    namespace: str = setting("", "Run the whole graph under this extra namespace (empty: none)")
    compose: bool = setting(False, (
        "Run every node in one process, on one executor (a container, as ROS 2 composition: cbharl_framework.ros.container): "
        "the same graph, about three times faster in lockstep with --executor events; no node can be respawned alone"))
    respawn: bool = setting(False, "Start a node that dies again (a learner resumes from its checkpoint) instead of stopping")
    max_respawns: int = setting(MAX_RESPAWNS, "With --respawn: start each node again at most this many times", low=0,
                                high=1_000_000)  # fmt: skip
    checkpoint_every: int | None = setting_of(LearnerNodeSettings, "checkpoint_every", default=None, description=(
        "Learners save a checkpoint every this many trials, 0: only at the end (unset: "
        f"{LearnerNodeSettings().checkpoint_every}, or {RESPAWN_CHECKPOINT_EVERY} with --respawn)"))  # fmt: skip
    case_file: str = setting_of(RetrievalNodeSettings, "case_file", description=(
        "Case file of the retrieval service (empty: the installed one)"))  # fmt: skip
    sim_params: tuple[str, ...] = setting((), "Extra params file for the simulator, after the launcher's (repeatable)")
    learner_params: tuple[str, ...] = setting((), "Extra params file for the learners, after the launcher's (repeatable)")
    retrieval_params: tuple[str, ...] = setting((), "Extra params file for the retrieval service, after the launcher's (repeatable)")
    stall_time: float = setting(STALL_TIME, (
        "Seconds without progress (no tick, no trial ended) while not paused after which the graph is stalled: the "
        "launcher names the node that went quiet and, with --respawn, restarts it, else stops the run (exit 1)"),
        low=2.0, high=3600.0)  # fmt: skip
    no_progress: bool = setting(False, "No live progress line")
    quiet: bool = setting(False, "No progress line, no messages but errors, no table")
    record: str = setting("", "Record every topic of the graph to this new MCAP file, in ros2 bag's layout (the recorder "
                              "node, cbharl_sim.ros.recorder_node); empty: no recording")
    foxglove: int | None = setting_of(FoxgloveSettings, "port", default=None, description=(
        f"Serve the live field to Foxglove (WebSocket) on this port (--foxglove alone: {FoxgloveSettings().port}; 0: any free "
        "port); unset: no live view"))  # fmt: skip
    foxglove_host: str = setting_of(FoxgloveSettings, "host")


# Started in each child before its module: the child gets SIGTERM if the launcher dies
# (Linux PR_SET_PDEATHSIG), so that no node outlives a killed launcher.
_CHILD = (
    "import ctypes, runpy, signal, sys\n"
    "try:\n    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)\nexcept (OSError, AttributeError):\n    pass\n"
    "module = sys.argv.pop(1)\nsys.argv[0] = module\n"
    "try:\n    runpy.run_module(module, run_name='__main__', alter_sys=True)\n"
    "except KeyboardInterrupt:\n    print(module.rsplit('.', 1)[-1] + ': interrupted while starting', file=sys.stderr)\n    sys.exit(130)\n"
)


# ------------------------------------------------------------------ names and arguments
def graph_namespace(namespace: str) -> str:
    """``"field2"`` or ``"/field2/"`` -> ``"/field2"``; ``""`` -> ``""``."""
    parts = [part for part in namespace.split("/") if part]
    return "/" + "/".join(parts) if parts else ""


def absolute_names() -> list[str]:
    """Every absolute topic and service name of the graph module (the shared names to remap)."""
    from cbharl_framework.ros import graph

    return sorted({v for k, v in vars(graph).items() if k.isupper() and isinstance(v, str) and v.startswith("/")})


def node_names(namespace: str, algorithm: str) -> list[str]:
    """The fully qualified names of the nodes of a graph (the launcher's own included)."""
    ns = graph_namespace(namespace)
    names = [f"{ns}/launcher", f"{ns}/simulator"] + ([f"{ns}/retrieval"] if algorithm in algorithms.GRAPH_CASES else [])
    return names + [f"{ns}/{ROBOT_NAMES[r]}/learner" for r in range(N_ATTACKERS)]


def remap_args(namespace: str) -> list[str]:
    """``-r /name:=/<ns>/name`` for every shared absolute name; nothing without a namespace."""
    ns = graph_namespace(namespace)
    args: list[str] = []
    if ns:
        for name in absolute_names():
            args += ["-r", f"{name}:={ns}{name}"]
    return args


def learner_namespace(ns: str, robot: int) -> str:
    """The namespace of robot ``robot``'s learner in the graph namespace ``ns``."""
    return f"{ns}/{ROBOT_NAMES[robot]}"


def params_nodes(args: "LaunchSettings") -> dict[str, list[str]]:
    """Each extra params-file option -> the nodes (fully qualified) it is passed to."""
    from cbharl_framework.ros import graph

    ns = graph_namespace(args.namespace)
    return {"--sim-params": [f"{ns}/{graph.SIMULATOR_NODE}"], "--retrieval-params": [f"{ns}/{graph.RETRIEVAL_NODE}"],
            "--learner-params": [f"{learner_namespace(ns, r)}/{graph.LEARNER_NODE}" for r in range(N_ATTACKERS)]}  # fmt: skip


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


@dataclasses.dataclass
class NodeSpec:
    """One node process of the graph."""

    name: str  # for messages and log files: simulator, retrieval, learner_attacker1, ...
    module: str
    namespace: str  # the node's namespace ("" = /)
    params: dict  # written to <out>/params/<name>.yaml
    extra_params_files: list = dataclasses.field(default_factory=list)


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


# ------------------------------------------------------------------ outputs (pure)
def outcome_name(outcome: int) -> str:
    return Outcome(outcome).name.lower()


def outcome_table(outcomes: list[int], window: int = WINDOW) -> str:
    """Percentages of each outcome over the first and the last ``window`` trials and over all."""
    columns = [(f"first {min(window, len(outcomes))}", outcomes[:window]), (f"last {min(window, len(outcomes))}", outcomes[-window:]),
               (f"all {len(outcomes)}", outcomes)]  # fmt: skip
    head = f"{'outcome':10s}" + "".join(f"{title:>12s}" for title, _ in columns)
    lines = [head, "-" * len(head)]
    for outcome in OUTCOMES:
        cells = []
        for _, part in columns:
            share = 100.0 * sum(o == outcome for o in part) / len(part) if part else 0.0
            cells.append(f"{share:11.1f}%")
        lines.append(f"{outcome_name(outcome):10s}" + "".join(cells))
    to_goal = [sum(o in (Outcome.GOAL, Outcome.CLOSE) for o in part) / len(part) * 100 if part else 0.0 for _, part in columns]
    lines.append(f"{'to-goal':10s}" + "".join(f"{v:11.1f}%" for v in to_goal))
    return "\n".join(lines)


#: The note of a trial a reset cut short (its outcome: ``reset``); its learners learned nothing from it.
CUT_SHORT_NOTE = ("cut short by a reset (/simulator/reset_trial) after {steps} steps: no outcome; "
                  "the learners dropped its last decisions without an update")
CSV_FIELDS = ["trial", "outcome", "steps", "duration", "wall_time"] + [
    f"{what}_{ROBOT_NAMES[r]}"
    for what in ("return", "decisions", "mean_abs_td", "heuristic_decisions", "suggestions_followed", "cases_found",
                 "retrieval_timeouts", "retrieval_retries", "decision_latency_ms", "retrieval_latency_ms")
    for r in range(N_ATTACKERS)
] + ["notes"]  # fmt: skip


def trials_csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_FIELDS, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    return buffer.getvalue()


def load_plotting() -> None:
    """Import matplotlib (Agg): half a CPU second, better spent at start than on the way out (Ctrl-C must be quick)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.figure  # noqa: F401


def learning_curve_png(outcomes: list[int], title: str) -> bytes:
    """The moving averages of goal, close, block and out over the trials, as PNG bytes."""
    load_plotting()
    from matplotlib.figure import Figure

    window = CURVE_WINDOW
    figure = Figure(figsize=(8, 4.5), dpi=100)
    axes = figure.add_subplot()
    trials = np.arange(1, len(outcomes) + 1)
    array = np.asarray(outcomes)
    colours = {Outcome.GOAL: "tab:green", Outcome.CLOSE: "tab:olive", Outcome.BLOCK: "tab:blue", Outcome.OUT: "tab:red"}
    for outcome, colour in colours.items():
        axes.plot(trials, 100 * moving_average(array == outcome, window), color=colour, label=outcome_name(outcome))
    axes.set_xlabel("trial")
    axes.set_ylabel(f"% of the last {window} trials")
    axes.set_xlim(1, max(2, len(outcomes)))
    axes.grid(alpha=0.3)
    axes.legend(loc="upper center", ncol=4, frameon=False)
    axes.set_ylim(0, 105)
    axes.set_title(title)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


# ------------------------------------------------------------------ a stalled graph (pure)
@dataclasses.dataclass
class Stall:
    """A stalled graph: the node to blame (a launcher child's name) and the report (one line)."""

    node: str
    report: str


class StallWatch:
    """Whether a playing graph progresses, from what the launcher hears; :meth:`verdict` names the node to blame.

    Progress is a tick of the simulator (its ``ticks`` on ``/diagnostics``) or a trial result.
    A node that publishes ``/diagnostics`` (the simulator and the learners, every second) is heard
    while its process runs its callbacks: a stopped or hung one goes quiet. While the simulator says
    it is paused nothing is a stall, and a pause's end starts the wait again.

    The simulator waiting for a learner's command blames that learner, unless the learner was
    restarted during that very wait: then a new learner process did not help, the fault is at
    the link's other end (seen: a respawned simulator that Fast DDS's shared-memory transport left
    unable to receive one learner's messages, from any of its processes), and the simulator is blamed.
    """

    def __init__(self, stall_time: float, now: float, nodes: list[str]) -> None:
        self.stall_time = stall_time
        self.progress_at = now
        self.heard_at = dict.fromkeys(nodes, now)  # node -> its last heartbeat (from the watch's start)
        self.ticks: int | None = None
        self.paused = False
        self.waiting: dict[int, float] = {}  # robot -> how long the simulator has waited for its command [s]
        self.retries: dict[int, int] = {}  # robot -> its learner's retrieval retries in its last heartbeat
        self.grace: dict[str, float] = {}  # restarted node -> until when it may start up unheard
        self.restarted_at: dict[str, float] = {}  # node -> when it was last restarted
        self.dying: set[str] = set()  # nodes killed to be restarted, not restarted yet

    def heard(self, node: str, now: float) -> None:
        self.heard_at[node] = now
        if node not in self.dying and self.grace.pop(node, None) is not None:
            self.progress_at = max(self.progress_at, now)

    def simulator_said(self, ticks: int, paused: bool, waiting: dict[int, float], now: float) -> None:
        if ticks != self.ticks or paused or self.paused:
            self.progress_at = now
        self.ticks, self.paused, self.waiting = ticks, paused, waiting

    def learner_said(self, robot: int, retries: int) -> None:
        self.retries[robot] = retries

    def progressed(self, now: float) -> None:
        self.progress_at = now

    def killed(self, node: str, now: float, startup: float) -> None:
        """``node`` is killed to be restarted: until :meth:`restarted`, what it sent before it ended does not end its grace
        (a loaded machine took seconds to end a SIGKILLed learner, and its last heartbeat made it quiet and killed again)."""
        self.restarted(node, now, startup)
        self.dying.add(node)

    def restarted(self, node: str, now: float, startup: float) -> None:
        """``node`` is being restarted: it may take ``startup`` seconds to be heard again."""
        self.dying.discard(node)
        self.grace[node] = now + startup
        self.heard_at[node] = self.progress_at = self.restarted_at[node] = now
        self.ticks = None

    def verdict(self, now: float, retrieval: str | None = None) -> Stall | None:
        """The stall, if the graph has made no progress or a node has been quiet for ``stall_time``; else None."""
        self.grace = {node: until for node, until in self.grace.items() if until > now}
        if self.paused or self.grace:
            return None
        still = now - self.progress_at
        quiet = sorted((now - at, node) for node, at in self.heard_at.items() if now - at > self.stall_time)
        head = f"the graph is stalled (--stall-time {self.stall_time:g} s, not paused): "
        if quiet:
            seconds, node = quiet[-1]
            progress = f"no progress for {still:.0f} s" if node == "simulator" or still > self.stall_time else "the simulator still ticks"
            return Stall(node, head + f"{node} went quiet (nothing from it on /diagnostics for {seconds:.0f} s); {progress}")
        if still <= self.stall_time:
            return None
        waited = max(self.waiting.items(), key=lambda item: item[1], default=None)
        if waited is None or waited[1] <= 0:
            return Stall("simulator", head + f"no progress for {still:.0f} s: the simulator answers but does not tick")
        robot, seconds = waited
        learner = f"learner_{ROBOT_NAMES[robot]}"
        if retrieval is not None and self.retries.get(robot, 0) > 0:
            return Stall(retrieval, head + f"no progress for {still:.0f} s: the simulator has waited {seconds:.0f} s for "
                         f"{ROBOT_NAMES[robot]}'s command, whose learner asks {retrieval} again and again without an answer "
                         f"({self.retries[robot]} retries in its last second): {retrieval} went quiet")  # fmt: skip
        if self.restarted_at.get(learner, -math.inf) < now - seconds:  # not restarted since the wait began
            return Stall(learner, head + f"no progress for {still:.0f} s: the simulator has waited {seconds:.0f} s for "
                         f"{ROBOT_NAMES[robot]}'s command: {learner} sends none")  # fmt: skip
        return Stall("simulator", head + f"no progress for {still:.0f} s: the simulator has waited {seconds:.0f} s for "
                     f"{ROBOT_NAMES[robot]}'s command, since before {learner} was restarted "
                     f"{now - self.restarted_at[learner]:.0f} s ago: the simulator does not receive its commands")  # fmt: skip


# ------------------------------------------------------------------ the launcher
class Launcher:
    def __init__(self, args: LaunchSettings) -> None:
        self.args = args = resolved(args)
        self.ns = graph_namespace(args.namespace)
        self.out = pathlib.Path(args.out)
        self.children: dict[str, Child] = {}
        self.node_pids: dict[str, list[int]] = {}  # node spec name -> the pid of each start (<out>/logs/pids.json)
        self.pids_unwritten = False  # a write of pids.json failed (warned once)
        self.rows: list[dict] = []  # one per trial result
        self.outcomes: list[int] = []
        self.stats_trial: list[int | None] = [None] * N_ATTACKERS  # trial of each learner's last statistics
        self.stats: list[list] = [[] for _ in range(N_ATTACKERS)]  # each learner's LearningStats messages
        self.stopping = False
        self.interrupted = False
        self.failed: str | None = None
        self.env: dict[str, str] = {}
        self.node = None
        self.bar = None
        self.started = time.monotonic()
        self.first_trial_time: float | None = None  # of the first result after this graph was resumed
        self.resumed = False  # this graph was told to play
        self.sim_trials = args.trials  # max_trials of the running simulator
        self.sim_done = False  # it played them all
        self.curve: bytes | None = None  # learning_curve.png, drawn while the nodes stop
        self.bad_setup = False  # a node refused its start-up input (exit 2): so does the launcher
        self.results_seen = WriterWatch()  # another simulator's results on this graph's topic
        self.stats_seen = [WriterWatch() for _ in range(N_ATTACKERS)]
        self.expected_nodes: collections.Counter = collections.Counter()  # node name -> processes of it started
        self.host: dict[str, str] = {}  # node spec name -> the child running it (itself, or the container)
        self.names_checked = 0.0
        self.respawned_at: list[list[int]] = [[] for _ in range(N_ATTACKERS)]  # per learner: results played at each respawn
        self.sim_restarted_at: list[int] = []  # results played at each respawn of the simulator
        self.warnings: list[str] = []  # said again at the end, and kept in run.json
        self.in_force: dict[str, dict[str, dict]] = {}  # node -> settings class name -> the values it runs with (it said)
        self.stall: StallWatch | None = None  # from the resume on
        self.heartbeats: dict[str, str] = {}  # a /diagnostics status's source -> the node (spec name) it is of

    # -------------------------------------------------------------- processes
    def specs(self) -> list[NodeSpec]:
        a = self.args
        ns = self.ns
        sim = {"executor": a.executor, "mode": a.mode, "seed": a.seed, "session": a.session, "max_trials": a.trials, "rate_hz": float(a.rate_hz)}
        sim["markers_hz"] = float(a.markers_hz)
        if a.compose:
            sim["start_paused"] = True  # every node starts at once: the simulator waits for the resume
        specs = self.tool_specs() + [NodeSpec("simulator", "cbharl_sim.ros.simulator_node", ns, sim, list(a.sim_params))]
        if a.algorithm in algorithms.GRAPH_CASES:
            retrieval = {"executor": a.executor} | ({"case_file": a.case_file} if a.case_file else {})
            specs.append(NodeSpec("retrieval", "cbharl_cbr.ros.retrieval_node", ns, retrieval, list(a.retrieval_params)))
        for r in range(N_ATTACKERS):
            learner = {
                "executor": a.executor, "algorithm": a.algorithm, "seed": a.seed, "session": a.session, "mode": a.mode,
                "checkpoint_dir": str(self.out / "checkpoints"), "checkpoint_every": checkpoint_every(a), "resume": False,
            }  # fmt: skip
            specs.append(
                NodeSpec(f"learner_{ROBOT_NAMES[r]}", "cbharl_agents.ros.learner_node", learner_namespace(ns, r), learner,
                         list(a.learner_params))
            )  # fmt: skip
        return specs

    def tool_specs(self) -> list[NodeSpec]:
        """The nodes of --record and --foxglove."""
        a = self.args
        tools = {"recorder": {"path": str(pathlib.Path(a.record).absolute())} if a.record else None,
                 "foxglove_bridge": {"port": a.foxglove, "host": a.foxglove_host} if a.foxglove is not None else None}
        return [NodeSpec(name, TOOL_MODULES[name], self.ns, {"executor": a.executor} | params)
                for name, params in tools.items() if params is not None]  # fmt: skip

    def start_tools(self, specs: dict[str, NodeSpec]) -> bool:
        """Start the nodes of --record and --foxglove, each in its process, and wait until they take this graph's
        topics: they then get every message from the first. (With --compose they are in the container.)"""
        tools = [specs[name] for name in TOOL_MODULES if name in specs]
        if self.args.compose or not tools:
            return True
        for spec in tools:
            self.start(spec)

        def taking() -> bool:
            from rclpy.node import NodeNameNonExistentError

            try:
                return all(any(topic == self.result_sub.topic_name
                               for topic, _ in self.node.get_subscriber_names_and_types_by_node(spec.name, spec.namespace or "/"))
                           for spec in tools)  # fmt: skip
            except NodeNameNonExistentError:  # not seen yet
                return False

        return self.wait_until(taking, " and ".join(spec.name for spec in tools), START_TIMEOUT, [spec.name for spec in tools])

    def ros_args(self, spec: NodeSpec) -> list[str]:
        """Node ``spec``'s ``--ros-args`` (its params file written first)."""
        params_file = self.out / "params" / f"{spec.name}.yaml"
        atomic_write_text(params_file, params_yaml(spec.params))
        ros_args = ["--ros-args"]
        if spec.namespace:
            ros_args += ["-r", f"__ns:={spec.namespace}"]
        ros_args += remap_args(self.ns) + ["--params-file", str(params_file)]
        for extra in spec.extra_params_files:
            ros_args += ["--params-file", str(pathlib.Path(extra).resolve())]
        return ros_args

    def argv(self, spec: NodeSpec) -> list[str]:
        return [sys.executable, "-c", _CHILD, spec.module, *self.ros_args(spec)]

    def start(self, spec: NodeSpec, members: list[NodeSpec] | None = None) -> Child:
        """Start node ``spec``'s process; or, with ``members``, one container (``spec``) running those nodes."""
        if members is None:
            argv = self.argv(spec)
        else:
            argv = [sys.executable, "-c", _CHILD, spec.module]
            for member in members:
                argv += [container.NODE_OPTION, member.module, *self.ros_args(member)]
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
            self.expected_nodes[self.node_name(member)] += 1
            self.host[member.name] = spec.name
        self.node_pids.setdefault(spec.name, []).append(proc.pid)
        try:  # for tools that watch the run; a run does not fail for it (a full disk fails it where it matters)
            atomic_write_text(self.out / "logs" / PIDS_FILE, json.dumps(self.node_pids))
        except OSError as err:
            if not self.pids_unwritten:
                self.pids_unwritten = True
                self.warnings.append(f"cannot write logs/{PIDS_FILE} ({err.strerror or err}): it lists the nodes' pids "
                                     f"up to its last write only")  # fmt: skip
        self.say(STARTED_LINE.format(name=spec.name, pid=proc.pid))
        return child

    def ask_parameters(self, specs: list[NodeSpec]) -> None:
        """Ask every node its settings (``~/get_parameters``), as it runs with them: for ``run.json``.

        What a node answers is what it read: its defaults, the launcher's params file and
        every extra one (``--sim-params`` ...), as rcl merged them. A node that does not
        answer within PARAMETERS_TIMEOUT is said in a warning (run.json then has the
        launcher's values for it, without the extra files).
        """
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        pending = {}
        for spec in specs:
            names = [s.name for cls in settings_classes(spec) for s in describe(cls)]
            client = self.node.create_client(GetParameters, f"{self.node_name(spec)}/get_parameters")
            pending[spec.name] = [spec, client, names, None]
        deadline = time.monotonic() + PARAMETERS_TIMEOUT
        while pending and time.monotonic() < deadline and not self.interrupted and not self.failed:
            for name, entry in list(pending.items()):
                spec, client, names, future = entry
                if self.children[self.host[name]].proc.poll() is not None:
                    self.node.destroy_client(client)
                    del pending[name]  # check_children says why
                elif future is None and client.service_is_ready():
                    entry[3] = client.call_async(GetParameters.Request(names=names))
                elif future is not None and future.done():
                    values = dict(zip(names, (parameter_value_to_python(v) for v in future.result().values)))
                    self.in_force[name] = {cls.__name__: {s.name: values.get(s.name) for s in describe(cls)}
                                           for cls in settings_classes(spec)}  # fmt: skip
                    self.node.destroy_client(client)
                    del pending[name]
            self.spin(0.02)
        for spec, client, _, _ in pending.values():
            if not self.interrupted and not self.failed:
                self.warnings.append(f"{spec.name} did not tell its parameters within {PARAMETERS_TIMEOUT:g} s: run.json has "
                                     "the launcher's values for it, without its extra params files")  # fmt: skip
        for _, client, _, _ in pending.values():
            self.node.destroy_client(client)

    def config_in_force(self, name: str, cls: type) -> dict:
        """The values of settings class ``cls`` that node ``name`` runs with: what it said, else what the launcher gave it."""
        said = self.in_force.get(name)
        if said is not None:
            return said[cls.__name__]
        running = [m for child in self.children.values() for m in child.members if m.name == name]
        spec = running[0] if running else next(s for s in self.specs() if s.name == name)
        fields = {s.name for s in describe(cls)}
        return dataclasses.asdict(cls()) | {k: v for k, v in spec.params.items() if k in fields}

    def node_name(self, spec: NodeSpec) -> str:
        base = "learner" if spec.module.endswith("learner_node") else spec.name
        return f"{spec.namespace}/{base}"

    def say(self, text: str) -> None:
        if not self.args.quiet:
            message = f"cbharl-launch: {text}"
            if self.bar is not None:
                self.bar.write(message, file=sys.stderr)
            else:
                print(message, file=sys.stderr, flush=True)

    def log_tail(self, name: str, lines: int = 8) -> str:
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
        self.failed, self.bad_setup = self.last_error(name) or f"{name} refused to start (exit code 2)", True
        return True

    def check_children(self) -> None:
        """Notice a node that died: respawn it or fail the run."""
        for name, child in list(self.children.items()):
            code = child.proc.poll()
            if code is None or self.stopping or child.noticed == child.proc.pid:
                continue
            child.noticed = child.proc.pid
            child.exit_codes.append(code)
            if self.refused(name, code):
                return
            what = f"{name} (pid {child.proc.pid}) exited with code {code}"
            if self.args.respawn and child.respawns < self.args.max_respawns:
                child.respawns += 1
                spec = child.spec
                if spec.module.endswith("learner_node"):
                    what += "; " + self.prepare_learner_respawn(child)
                elif name == "simulator":
                    left = self.args.trials - len(self.outcomes)
                    if left <= 0:
                        continue
                    spec.params["max_trials"] = left
                    self.sim_trials, self.sim_done = left, False
                    self.sim_restarted_at.append(len(self.rows))
                    warning = (f"the simulator is respawned after {len(self.rows)} trials: a new simulator numbers its trials "
                               "from 0 again and draws from the start of the run's random streams (the first trials' start "
                               "positions replay), with the parameters it was started with (changes made at runtime are lost)")  # fmt: skip
                    self.warnings.append(warning)
                    what += "; " + warning
                self.say(f"{what}; respawning it ({child.respawns} of {self.args.max_respawns})")
                self.start(spec)
                self.give_startup_time(name)
                continue
            self.failed = f"{what} before the run ended" + (f"; its log ends with:\n{self.log_tail(name)}" if self.log_tail(name) else "")
            return

    def learner_robot(self, child: Child) -> int:
        return ROBOT_NAMES.index(child.spec.namespace.rsplit("/", 1)[-1])

    def checkpoint_trials(self, robot: int) -> tuple[int | None, str]:
        """(trials learned, "") of robot ``robot``'s checkpoint on disk, or (None, why there is none to resume from)."""
        a = self.args
        path = self.out / "checkpoints" / f"{ROBOT_NAMES[robot]}.ckpt"
        if not path.exists():
            return None, self.failed_saves(robot) or f"no checkpoint was saved yet ({path.name}; --checkpoint-every {checkpoint_every(a)})"
        try:
            return checkpoint.load(path, algorithm=a.algorithm, seed=a.seed, session=a.session, robot=robot).trials, ""
        except checkpoint.CheckpointError as err:
            return None, str(err)

    def failed_saves(self, robot: int) -> str:
        """Why robot ``robot``'s learner saved no checkpoint, if it tried: its folder cannot be written, or its last
        save failure as its log says; "" if it did not try (or the log has no failure)."""
        problem = ros_env.unwritable(self.out / "checkpoints")
        if problem:
            return f"the checkpoint folder {problem}"
        name = f"learner_{ROBOT_NAMES[robot]}"
        failures = [line.strip() for line in self.log_tail(name, lines=200).splitlines() if "cannot save checkpoint" in line]
        return f"its saves failed: {failures[-1]}" if failures else ""

    def learned(self, robot: int) -> int:
        """Trials robot ``robot``'s learner reported learning, by its last statistics (0: none yet)."""
        return int(self.stats[robot][-1].trials_learned) if self.stats[robot] else 0

    def prepare_learner_respawn(self, child: Child) -> str:
        """Set up a dead learner's respawn: resume from its checkpoint, or say clearly that it cannot."""
        robot = self.learner_robot(child)
        self.respawned_at[robot].append(len(self.rows))
        learned = self.learned(robot)
        if self.args.algorithm not in algorithms.GRAPH_LEARNING:
            child.spec.params["resume"] = False
            return "it learns nothing, nothing to resume"
        trials, why = self.checkpoint_trials(robot)
        child.spec.params["resume"] = trials is not None
        child.resumes.append({"after_results": len(self.rows), "learned_before": learned, "resumed_from": trials})
        if trials is None:
            warning = (f"{child.spec.name} is respawned WITHOUT its learning: {why}; it starts from a fresh table, "
                       f"losing the {learned} trials it had learned")  # fmt: skip
            self.warnings.append(warning)
            return warning
        lost = learned - trials
        if lost > 0:
            self.warnings.append(f"{child.spec.name} resumed from its checkpoint after {trials} trials: the {lost} it learned since are lost")
        return f"it resumes from its checkpoint after {trials} trials" + (f" (it had learned {learned}: {lost} lost)" if lost > 0 else "")

    def check_final_checkpoints(self) -> None:
        """After the stop: each learner's checkpoint holds what it last reported learning, or the run says why not."""
        if self.args.algorithm not in algorithms.GRAPH_LEARNING:
            return
        lost: list[str] = []  # every learner's, in one line: a full disk costs both theirs
        learnable = sum(row["outcome"] != "reset" for row in self.rows)  # a trial cut short is not learned
        for robot in range(N_ATTACKERS):
            name = f"learner_{ROBOT_NAMES[robot]}"
            if name not in self.children:
                continue
            trials, why = self.checkpoint_trials(robot)
            learned = self.learned(robot)
            if trials is None or trials < learned:
                tail = self.last_error(name)
                have = why if trials is None else f"checkpoints/{ROBOT_NAMES[robot]}.ckpt holds {trials} trials"
                lost.append(f"{name}'s final checkpoint is not saved: {have}, its learner learned {learned}"
                            + (f"; its log ends with: {tail}" if tail and tail not in have else ""))  # fmt: skip
            elif trials < learnable:
                self.warnings.append(f"{name}'s table holds {trials} of the {learnable} trials played to an outcome: the "
                                     "others ended while it was down, or after its last checkpoint before it died")  # fmt: skip
            elif trials > learnable:
                self.warnings.append(f"{name}'s table holds {trials} trials, {trials - learnable} more than the "
                                     f"{learnable} played to an outcome in trials.csv: a simulator that died ended them, its results lost")  # fmt: skip
        if lost:
            self.failed = self.failed or "; ".join(lost)

    def check_other_graph(self, force: bool = False) -> None:
        """Until this graph plays: refuse to run beside another graph with this graph's names.

        Two kinds of sign, which discovery brings at different times: nodes with this graph's
        node names, and publishers or servers of this graph's topics and services that this
        launcher did not start (a simulator, a learner, a retrieval service). Its results can
        come before its node's name: they must not end the check, only this graph's own can.
        """
        now = time.monotonic()
        if not force and (not self.children or self.first_trial_time is not None or now - self.names_checked < NAMES_CHECK_PERIOD
                          or any(c.respawns for c in self.children.values())):  # fmt: skip
            return
        if self.failed:
            return
        self.names_checked = now
        present = collections.Counter(
            (ns.rstrip("/") + "/" + name) for name, ns in self.node.get_node_names_and_namespaces()
        )
        expected = self.expected_nodes + collections.Counter({f"{self.ns}/launcher": 1})
        taken = [name for name in node_names(self.ns, self.args.algorithm) if present[name] > expected[name]]
        started = set(self.host)
        sim, retrieval = int("simulator" in started), int("retrieval" in started)
        endpoints = [(self.node.count_publishers, self.result_sub.topic_name, sim, "a simulator publishing"),
                     (self.node.count_services, self.pause_name, sim, "a simulator serving"),
                     (self.node.count_services, self.retrieve_case_name, retrieval, "a retrieval service serving")]  # fmt: skip
        endpoints += [(self.node.count_publishers, sub.topic_name, int(f"learner_{ROBOT_NAMES[r]}" in started), "a learner publishing")
                      for r, sub in enumerate(self.stats_subs)]  # fmt: skip
        foreign = [f"{what} {name}" for count, name, ours, what in endpoints if count(name) > ours]
        if taken or foreign:
            domain = os.environ.get("ROS_DOMAIN_ID", "0")
            what = f"nodes named {', '.join(taken)}" if taken else f"{', '.join(foreign)} (nodes this launcher did not start)"
            self.failed, self.bad_setup = (
                f"ROS_DOMAIN_ID {domain} already has {what}: another graph runs there (or one "
                "killed less than 20 s ago); start this one with --namespace NS, or with another ROS_DOMAIN_ID"
            ), True  # fmt: skip

    def stop(self, while_waiting=None) -> None:
        """SIGINT to every node; SIGTERM after SIGINT_GRACE; SIGKILL after SIGTERM_GRACE more.

        ``while_waiting()`` runs once the nodes have their SIGINT, while they shut down.
        """
        self.stopping = True
        running = [c for c in self.children.values() if c.proc.poll() is None]
        for sig, grace in ((signal.SIGINT, SIGINT_GRACE), (signal.SIGTERM, SIGTERM_GRACE), (signal.SIGKILL, None)):
            for child in running:
                try:
                    os.killpg(child.proc.pid, sig)
                except ProcessLookupError:
                    pass
            if sig != signal.SIGINT:
                self.say(f"sent {signal.Signals(sig).name} to " + ", ".join(c.spec.name for c in running))
            elif while_waiting is not None:
                while_waiting()
            deadline = time.monotonic() + (grace if grace is not None else 5.0)
            while running and time.monotonic() < deadline:
                running = [c for c in running if c.proc.poll() is None]
                time.sleep(0.02)
            if not running:
                break
        for child in self.children.values():
            try:
                child.proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                pass

    # -------------------------------------------------------------- ROS side
    def make_node(self):
        import rclpy
        from cbharl_msgs.msg import LearningStats, TrialResult
        from cbharl_msgs.srv import RetrieveCase
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.signals import SignalHandlerOptions
        from std_srvs.srv import Trigger

        from cbharl_framework.ros import graph

        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        cli = ["--ros-args", *remap_args(self.ns)] if self.ns else None
        node = rclpy.create_node("launcher", namespace=self.ns or "/", cli_args=cli, use_global_arguments=False,
                                 start_parameter_services=False)  # fmt: skip
        self.result_sub = node.create_subscription(TrialResult, graph.TRIAL_RESULT, self.on_result, graph.TRIAL_RESULT_QOS)
        self.stats_subs = [
            node.create_subscription(
                LearningStats, f"{ROBOT_NAMES[r]}/{graph.LEARNING_STATS}", functools.partial(self.on_stats, r),
                graph.LEARNING_STATS_QOS,
            )
            for r in range(N_ATTACKERS)
        ]
        node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self.on_diagnostics, graph.DIAGNOSTICS_QOS)
        self.service = node.create_client(RetrieveCase, graph.RETRIEVE_CASE)
        self.pause = node.create_client(Trigger, "simulator/pause")
        self.resume = node.create_client(Trigger, "simulator/resume")
        # Resolved (remapped) names: the graph is asked about them, and the client of the service goes once it is up.
        self.retrieve_case_name = node.resolve_service_name(self.service.srv_name)
        self.pause_name = node.resolve_service_name(self.pause.srv_name)
        self.node = node

    def spin(self, seconds: float) -> None:
        import rclpy

        rclpy.spin_once(self.node, timeout_sec=seconds)
        self.check_other_graph()

    def await_discovery(self) -> None:
        """Let the nodes already in this domain be seen before one of this graph starts.

        At least DISCOVERY_WAIT, then until none has appeared for DISCOVERY_QUIET (at most
        DISCOVERY_WAIT_MAX): on a machine another graph keeps busy, their announcements
        come late and in bursts, and a second graph started among them would cross-talk.
        """
        start = changed = time.monotonic()
        seen = set(self.node.get_node_names_and_namespaces())
        while not self.interrupted:
            now = time.monotonic()
            if now - start >= DISCOVERY_WAIT_MAX or (now - start >= DISCOVERY_WAIT and now - changed >= DISCOVERY_QUIET):
                return
            self.spin(0.05)
            names = set(self.node.get_node_names_and_namespaces())
            if names - seen:
                seen |= names
                changed = time.monotonic()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not self.interrupted:
            self.spin(0.05)

    def call(self, client) -> bool:
        """Call a std_srvs/Trigger service and wait (up to REQUEST_TIMEOUT) for its answer; False if the run failed.

        No answer in time, or an answer ``success: false``, fails the run naming the service
        (it was taken for a success: a simulator stopped then stayed paused, and the run waited
        for ever). Not called if another graph is seen: a request goes to every server of the
        name, and another graph's simulator, paused by this launcher and then left, would stay paused.
        """
        from std_srvs.srv import Trigger

        self.check_other_graph(force=True)
        if self.failed:
            return False
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + REQUEST_TIMEOUT
        while not future.done() and time.monotonic() < deadline and not self.interrupted and not self.failed:
            self.spin(0.05)
        name = self.node.resolve_service_name(client.srv_name)
        if not future.done() and not self.interrupted and not self.failed:
            client.remove_pending_request(future)
            self.failed = f"{name} did not answer within {REQUEST_TIMEOUT:g} s: the simulator does not respond (stopped or hung?)"
        elif future.done() and future.result() is not None and not future.result().success and not self.failed:
            self.failed = f"{name} refused: {future.result().message}"
        return not self.failed and not self.interrupted

    def on_result(self, msg, info) -> None:
        if self.results_seen.note(info) and not self.failed:
            self.failed = f"another simulator publishes {self.result_sub.topic_name}: {ADVICE}"
        if self.first_trial_time is None and self.resumed:  # before it, results are another graph's
            self.first_trial_time = time.monotonic()
            if msg.trial > 0:
                self.say(f"missed the results of trials 0..{msg.trial - 1} (the simulator ran ahead of discovery)")
        if msg.trial + 1 >= self.sim_trials:
            self.sim_done = True  # the simulator played its max_trials
        cut_short = msg.outcome == Outcome.NONE  # a reset ended it (the simulator's ~/reset_trial)
        row = {"trial": msg.trial, "outcome": "reset" if cut_short else outcome_name(msg.outcome), "steps": msg.steps, "duration": round(msg.duration, 4),
               "wall_time": round(time.monotonic() - self.started, 4)}  # fmt: skip
        for r in range(N_ATTACKERS):
            row[f"return_{ROBOT_NAMES[r]}"] = msg.returns[r] if r < len(msg.returns) else ""
            row[f"decisions_{ROBOT_NAMES[r]}"] = msg.decisions[r] if r < len(msg.decisions) else ""
        self.rows.append(row)
        self.outcomes.append(int(msg.outcome))
        if self.stall is not None:
            self.stall.progressed(time.monotonic())
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(self.progress_text(), refresh=False)

    def on_diagnostics(self, msg) -> None:
        """A heartbeat of the simulator or a learner (their statuses on /diagnostics, every second), for the stall watch."""
        if self.stall is None:
            return
        now = time.monotonic()
        for status in msg.status:
            source, _, what = status.name.partition(": ")
            node = self.heartbeats.get(source)
            if node is None:
                continue
            self.stall.heard(node, now)
            values = {pair.key: pair.value for pair in status.values}
            try:
                if node == "simulator" and what == "commands":
                    waiting = {r: float(values.get(f"waiting_{ROBOT_NAMES[r]}", 0.0)) for r in range(N_ATTACKERS)}
                    self.stall.simulator_said(int(values["ticks"]), values.get("paused") == "True", waiting, now)
                elif what == "decisions":
                    self.stall.learner_said(ROBOT_NAMES.index(source.rsplit("/", 2)[-2]), int(values.get("retrieval_retries", 0)))
            except (KeyError, ValueError):
                pass  # another version's status: heard, nothing more

    def watch_for_stalls(self) -> None:
        """From the resume on: hear the simulator and the learners, and know when the graph progresses."""
        self.heartbeats = {"simulator": "simulator"} | {
            f"{learner_namespace(self.ns, r)}/learner": f"learner_{ROBOT_NAMES[r]}" for r in range(N_ATTACKERS)}  # fmt: skip
        self.stall = StallWatch(self.args.stall_time, time.monotonic(), list(self.heartbeats.values()))

    def give_startup_time(self, child: str) -> None:
        """The nodes of a (re)started ``child`` may start up unheard (loading their compiled kernels) before a stall counts."""
        if self.stall is not None:
            for node, host in self.host.items():
                if host == child and node in self.stall.heard_at:
                    self.stall.restarted(node, time.monotonic(), START_TIMEOUT)

    def check_stall(self) -> None:
        """A stalled graph: restart the node to blame (--respawn, while it has respawns left) or fail the run naming it."""
        if self.stall is None or self.sim_done or self.failed:
            return
        now = time.monotonic()
        stall = self.stall.verdict(now, "retrieval" if "retrieval" in self.host else None)
        if stall is None:
            return
        child = self.children[self.host[stall.node]]
        if self.args.respawn and child.respawns < self.args.max_respawns and child.proc.poll() is None:
            self.warnings.append(stall.report)
            self.say(f"{stall.report}; killing {child.spec.name} (pid {child.proc.pid}) to respawn it")
            os.killpg(child.proc.pid, signal.SIGKILL)  # check_children respawns it (a stopped process too)
            self.stall.killed(stall.node, now, START_TIMEOUT)
        else:
            self.failed = stall.report + ("; it has no respawns left" if self.args.respawn else "; stopping the run (--respawn would restart it)")

    def on_stats(self, r: int, msg, info) -> None:
        if self.stats_seen[r].note(info) and not self.failed:
            self.failed = f"another learner of {ROBOT_NAMES[r]} publishes {self.stats_subs[r].topic_name}: {ADVICE}"
        if int(msg.robot_id) == r:
            self.stats_trial[r] = int(msg.trial)
            self.stats[r].append(msg)

    def joined_rows(self) -> list[dict]:
        """The trial rows with each learner's statistics of that trial.

        A learner's statistics and the simulator's result come on separate topics, in
        either order; the k-th statistics of trial t go with the k-th result of trial t
        (a restarted simulator plays trial numbers again).
        """
        rows = [dict(row, notes=CUT_SHORT_NOTE.format(steps=row["steps"]) if row["outcome"] == "reset" else "") for row in self.rows]
        for index in self.sim_restarted_at:
            if index < len(rows):
                rows[index]["notes"] = "the simulator was respawned before this trial: its trial numbers start again at 0"
        for r in range(N_ATTACKERS):
            name = ROBOT_NAMES[r]
            by_key = {}
            seen: collections.Counter = collections.Counter()
            for msg in self.stats[r]:
                by_key[(msg.trial, seen[msg.trial])] = msg
                seen[msg.trial] += 1
            seen.clear()
            for index, row in enumerate(rows):
                msg = by_key.get((row["trial"], seen[row["trial"]]))
                seen[row["trial"]] += 1
                if msg is None:
                    row["notes"] = "; ".join(filter(None, [row["notes"], self.missing_stats_reason(r, index)]))
                    continue
                row[f"mean_abs_td_{name}"] = round(msg.mean_abs_td_error, 6)
                row[f"heuristic_decisions_{name}"] = msg.heuristic_decisions
                row[f"suggestions_followed_{name}"] = msg.suggestions_followed
                row[f"cases_found_{name}"] = msg.cases_found
                row[f"retrieval_timeouts_{name}"] = msg.retrieval_timeouts
                row[f"retrieval_retries_{name}"] = msg.retrieval_retries
                row[f"decision_latency_ms_{name}"] = round(1e3 * msg.mean_decision_latency, 4)
                row[f"retrieval_latency_ms_{name}"] = round(1e3 * msg.mean_retrieval_latency, 4)
        return rows

    def missing_stats_reason(self, robot: int, index: int) -> str:
        """Why row ``index`` has no statistics of ``robot``'s learner (written in the row's ``notes``)."""
        name = ROBOT_NAMES[robot]
        if any(index - 1 <= at <= index + 1 for at in self.respawned_at[robot]):
            return f"no statistics from {name}: its learner was restarted during this trial"
        if self.interrupted and index == len(self.rows) - 1:
            return f"no statistics from {name}: the run was interrupted"
        return f"no statistics from {name}: its learner's statistics of this trial never arrived"

    def progress_text(self) -> str:
        recent = self.outcomes[-WINDOW:]
        goal = 100.0 * sum(o == Outcome.GOAL for o in recent) / len(recent) if recent else 0.0
        counts = collections.Counter(self.outcomes)
        return f"goal {goal:4.1f}% (last {len(recent)}) | " + " ".join(f"{outcome_name(o)} {counts[o]}" for o in OUTCOMES)

    def wait_until(self, done, what: str, timeout: float, watch: list[str]) -> bool:
        deadline = time.monotonic() + timeout
        while not done():
            if self.interrupted:
                return False
            if self.failed:
                return False
            for name in dict.fromkeys(self.host[node] for node in watch):  # a container once
                code = self.children[name].proc.poll()
                if code is not None:
                    if self.refused(name, code):
                        return False
                    tail = self.log_tail(name)
                    self.failed = f"{name} exited with code {code} while starting" + (f"; its log ends with:\n{tail}" if tail else "")
                    return False
            if time.monotonic() > deadline:
                self.failed = f"timed out after {timeout:g} s waiting for {what}"
                return False
            self.spin(0.05)
        self.check_other_graph(force=True)  # what start-up does next may reach another graph's nodes
        return not self.failed

    # -------------------------------------------------------------- the run
    def run(self) -> int:
        try:
            (self.out / "logs").mkdir(parents=True, exist_ok=True)
            (self.out / "checkpoints").mkdir(parents=True, exist_ok=True)
        except OSError as err:
            print(f"cbharl-launch: --out {self.out}: cannot create it ({err.strerror or err})", file=sys.stderr)
            return 2
        for folder in (self.out, self.out / "logs", self.out / "checkpoints"):
            problem = ros_env.unwritable(folder)
            if problem:  # a run whose learning or results cannot be saved is not started
                print(f"cbharl-launch: --out: {problem}", file=sys.stderr)
                return 2
        ros_env.apply_defaults(os.environ)
        try:
            ros_env.check_environment(os.environ)  # the launcher's own rclpy; its nodes check theirs
            self.env = ros_env.workspace_environ()
        except (ros_env.EnvironmentProblem, ros_env.WorkspaceError) as err:
            print(f"cbharl-launch: {err}", file=sys.stderr)
            return 2
        self.env |= {"PYTHONUNBUFFERED": "1", "RCUTILS_COLORIZED_OUTPUT": "0", "ROS_LOG_DIR": str(self.out / "logs" / "ros")}
        for stale in [*(self.out / "checkpoints").glob("*.ckpt"), *(self.out / "logs").glob("*.log")]:
            stale.unlink()  # a new run: the learners start fresh
        signal.signal(signal.SIGINT, self.on_signal)
        signal.signal(signal.SIGTERM, self.on_signal)
        self.make_node()
        self.await_discovery()
        self.check_other_graph(force=True)
        load_plotting()
        self.commit = git_commit()
        self.wall_start = datetime.datetime.now(datetime.timezone.utc)
        code = 1
        try:
            if not self.failed:
                code = self.play()
        except OSError as err:  # a params file of a node that cannot be written (a full disk)
            self.failed = f"cannot write {err.filename or 'a file'} ({err.strerror or err})"
        finally:
            self.stop(while_waiting=self.draw_learning_curve)
            if self.bar is not None:
                self.bar.close()
                self.bar = None
            self.node.destroy_node()
            import rclpy

            rclpy.try_shutdown()
        if not self.bad_setup:
            self.check_final_checkpoints()
        unwritten = self.write_outputs()
        for warning in self.warnings:
            print(f"cbharl-launch: {warning}", file=sys.stderr)
        for line in unwritten:
            print(f"cbharl-launch: {line}", file=sys.stderr)
        if self.failed:
            print(f"cbharl-launch: {self.failed}", file=sys.stderr)
            return 2 if self.bad_setup else 1
        if unwritten:
            return 1
        if self.interrupted:
            print("cbharl-launch: interrupted; stopped the graph", file=sys.stderr)
            return 130
        return code

    def on_signal(self, signum, _frame) -> None:
        if self.interrupted:
            return
        self.interrupted = True

    def play(self) -> int:
        a = self.args
        specs = {spec.name: spec for spec in self.specs()}
        learners = [name for name in specs if name.startswith("learner_")]
        service = ["retrieval"] if "retrieval" in specs else []

        def simulator_up() -> bool:
            return self.result_sub.get_publisher_count() > 0

        def learners_up() -> bool:
            return all(sub.get_publisher_count() > 0 for sub in self.stats_subs)

        if not self.start_tools(specs):
            return 1

        if a.compose:
            # Every node at once, in one process; the simulator starts paused until every node is seen.
            self.start(NodeSpec(CONTAINER, CONTAINER_MODULE, "", {}), list(specs.values()))
            if not self.wait_until(simulator_up, "the simulator", START_TIMEOUT, ["simulator"]):
                return 1
            if service and not self.wait_until(self.service.service_is_ready, "the retrieval service", START_TIMEOUT, service):
                return 1
            if not self.wait_until(self.resume.service_is_ready, "the simulator", START_TIMEOUT, ["simulator"]):
                return 1
            if not self.wait_until(learners_up, "the learners", START_TIMEOUT, learners):
                return 1
        elif a.mode == "lockstep":
            # Nothing moves before the attackers answer: the simulator (and the service) first, then the learners.
            for name in ["simulator", *service]:
                self.start(specs[name])
            if not self.wait_until(simulator_up, "the simulator", START_TIMEOUT, ["simulator", *service]):
                return 1
            if service and not self.wait_until(self.service.service_is_ready, "the retrieval service", START_TIMEOUT, service):
                return 1
            # Paused until this node hears the learners: their first statistics must not go out before
            # the subscriptions match (transient local keeps them for a match that comes later).
            if not self.wait_until(self.pause.service_is_ready, "the simulator", START_TIMEOUT, ["simulator"]):
                return 1
            if not self.call(self.pause):
                return 1
            for name in learners:
                self.start(specs[name])
            if not self.wait_until(learners_up, "the learners", START_TIMEOUT, [*service, *learners]):
                return 1
        else:
            # Realtime ticks from the start: the learners (and the service) first, then the simulator.
            for name in [*service, *learners]:
                self.start(specs[name])
            if service and not self.wait_until(self.service.service_is_ready, "the retrieval service", START_TIMEOUT, service):
                return 1
            if not self.wait_until(learners_up, "the learners", START_TIMEOUT, [*service, *learners]):
                return 1
            # The simulator ticks as soon as it runs: pause it until its results reach this node for sure
            # (a subscription sees the publisher before the publisher sees the subscription).
            self.start(specs["simulator"])
            if not self.wait_until(self.pause.service_is_ready, "the simulator", START_TIMEOUT, ["simulator"]):
                return 1
            if not self.call(self.pause):
                return 1
            if not self.wait_until(simulator_up, "the simulator", START_TIMEOUT, ["simulator"]):
                return 1
        # Every node is seen (the simulator paused): its parameters for run.json, then play.
        self.spin_for(DISCOVERY_SETTLE)
        self.ask_parameters(list(specs.values()))
        self.resumed = True
        self.watch_for_stalls()
        if not self.call(self.resume):
            return 1
        # Done with waiting for the service: a client left here would get a copy of every answer.
        self.node.destroy_client(self.service)
        self.started = time.monotonic()
        if not a.no_progress:
            from tqdm import tqdm

            self.bar = tqdm(total=a.trials, unit="trial", desc=f"{a.algorithm} {a.mode}", dynamic_ncols=True,
                            mininterval=0.5, file=sys.stderr)  # fmt: skip
        last_result = None
        while not self.interrupted:
            self.spin(0.05)
            self.check_children()
            self.check_other_graph()
            self.check_stall()
            if self.failed:
                return 1
            if len(self.outcomes) >= a.trials or self.sim_done:
                last_result = last_result or time.monotonic()
                last = self.rows[-1]["trial"]
                if all(t == last for t in self.stats_trial):
                    break
                if time.monotonic() - last_result > STATS_TIMEOUT:
                    self.say(f"the learners' statistics of the last trial did not come within {STATS_TIMEOUT:g} s")
                    break
        self.ended = time.monotonic()
        return 0

    # -------------------------------------------------------------- outputs
    def draw_learning_curve(self) -> None:
        if self.outcomes:
            a = self.args
            title = f"{a.algorithm}, seed {a.seed}, session {a.session}, {a.mode}: {len(self.outcomes)} trials"
            self.curve = learning_curve_png(self.outcomes, title)

    def write_outputs(self) -> list[str]:
        """Write every output file that can be written; one line for each that could not (a full disk: run.json says which)."""
        a = self.args
        played = len(self.outcomes)
        wall = getattr(self, "ended", time.monotonic()) - self.started
        unwritten: list[str] = []

        def write(name: str, data: bytes) -> bool:
            try:
                atomic_write(self.out / name, data)
                return True
            except OSError as err:
                unwritten.append(f"cannot write {self.out / name} ({err.strerror or err})")
                return False

        files = {"checkpoints": sorted(f"checkpoints/{p.name}" for p in (self.out / "checkpoints").glob("*.ckpt"))}
        if write("trials.csv", trials_csv(self.joined_rows()).encode()):
            files["trials"] = "trials.csv"
        if self.curve is not None and write("learning_curve.png", self.curve):
            files["learning_curve"] = "learning_curve.png"
        counts = collections.Counter(outcome_name(o) for o in self.outcomes)
        learner1, case = f"learner_{ROBOT_NAMES[0]}", a.algorithm in algorithms.GRAPH_CASES
        run = {
            "command": [sys.executable, "-m", "cbharl_bringup.ros.launch", *sys.argv[1:]],
            "algorithm": a.algorithm,
            "mode": a.mode,
            "seed": a.seed,
            "session": a.session,
            "namespace": self.ns,
            "trials_requested": a.trials,
            "trials_played": played,
            "git_commit": self.commit,
            "started": self.wall_start.isoformat(timespec="seconds"),
            "wall_time_s": round(wall, 3),
            "trials_per_minute": round(60.0 * played / wall, 1) if wall > 0 else None,
            "interrupted": self.interrupted,
            "failed": self.failed,
            "warnings": self.warnings,
            "unwritten": list(unwritten),
            "outcomes": {outcome_name(o): counts[outcome_name(o)] for o in OUTCOMES},
            "launch": dataclasses.asdict(a),
            # What the nodes run with (they said so at start: defaults, the launcher's params files, the extra ones);
            # the learners': attacker1's (each node's own values are under nodes.<name>.parameters).
            "config": {
                "simulator": self.config_in_force("simulator", SimConfig),
                "simulator_settings": self.config_in_force("simulator", SimulatorSettings),
                "learner": self.config_in_force(learner1, LearnerConfig),
                "learner_settings": self.config_in_force(learner1, LearnerNodeSettings),
                "retrieval": self.config_in_force("retrieval", RetrievalConfig) if case else None,
                "retrieval_settings": self.config_in_force("retrieval", RetrievalNodeSettings) if case else None,
                "source": {name: "node" if name in self.in_force else "launcher (the node did not say)"
                           for name in (spec.name for spec in self.specs())},  # fmt: skip
                "extra_params_files": {"simulator": a.sim_params, "learner": a.learner_params, "retrieval": a.retrieval_params},
            },
            # Per node; "process": the child process that runs it (itself, or the container of --compose).
            "nodes": {
                node.name: {"process": name, "argv": child.argv, "pid": child.proc.pid, "exit_codes": child.all_exit_codes(),
                            "respawns": child.respawns,
                            "parameters": {k: v for values in self.in_force.get(node.name, {}).values() for k, v in values.items()}}
                | ({"resumes": child.resumes} if child.resumes else {})
                for name, child in self.children.items() for node in child.members
            },
            "files": files,
        }
        wrote_run = write("run.json", (json.dumps(run, indent=2, default=str) + "\n").encode())
        if not a.quiet and not self.bad_setup:
            rate = f", {run['trials_per_minute']} trials/min" if run["trials_per_minute"] else ""
            print(f"\n{a.algorithm}, seed {a.seed}, {a.mode}: {played} trials in {wall:.1f} s{rate}")
            if played:
                print(outcome_table(self.outcomes))
            written = [files.get("trials"), *files["checkpoints"], files.get("learning_curve"), "run.json" if wrote_run else None]
            print(f"wrote {self.out}/: " + ", ".join(name for name in written if name))
        return unwritten


def settings_classes(spec: NodeSpec) -> tuple[type, ...]:
    """The settings dataclasses node ``spec`` declares as its parameters."""
    return NODE_SETTINGS["learner" if spec.module.endswith("learner_node") else spec.name]


def resolved(args: LaunchSettings) -> LaunchSettings:
    """``args`` with each unset or empty option that has a rule replaced by the value it stands for (what run.json records)."""
    markers = args.markers_hz if args.markers_hz is not None else 0.0 if args.mode == "lockstep" else SimulatorSettings().markers_hz
    out = pathlib.Path(args.out or f"results/{args.algorithm}-seed{args.seed}").resolve()
    return dataclasses.replace(args, markers_hz=markers, out=str(out), checkpoint_every=checkpoint_every(args))


def checkpoint_every(args: LaunchSettings) -> int:
    """The learners' checkpoint period: ``--checkpoint-every``, else every trial with ``--respawn`` (else the learners' default)."""
    if args.checkpoint_every is not None:
        return args.checkpoint_every
    return RESPAWN_CHECKPOINT_EVERY if args.respawn else LearnerNodeSettings().checkpoint_every


class _Parser(argparse.ArgumentParser):
    """argparse that refuses a bad command line with one line (exit 2), not the usage and a message."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message} (see --help)\n")


def check_input_file(option: str, path: str) -> str:
    """``path`` if it is a regular file that can be read, else one line naming ``option`` and what is wrong."""
    try:
        read_input(path)
    except InputFileError as err:
        raise argparse.ArgumentTypeError(f"{option} {err}") from None
    return path


def parser() -> argparse.ArgumentParser:
    """The launcher's command line: one option per field of :class:`LaunchSettings`."""
    result = _Parser(prog="cbharl-launch", description=__doc__.splitlines()[0])
    foxglove = add_options(result, LaunchSettings)["foxglove"]
    foxglove.nargs, foxglove.const, foxglove.metavar = "?", FoxgloveSettings().port, "PORT"  # --foxglove alone: the default port
    return result


def parse_args(argv: list[str] | None) -> LaunchSettings:
    """The launcher's settings from a command line; a bad one stops it with one line (exit 2)."""
    parser_ = parser()
    given = vars(parser_.parse_args(argv))
    try:
        args = build(LaunchSettings, given)
    except SettingError as err:  # add_options checked every value: only a bug gets here
        parser_.error(str(err))
    if args.algorithm not in algorithms.GRAPH_CASES:
        for option, value in (("--case-file", args.case_file), ("--retrieval-params", args.retrieval_params)):
            if value:
                parser_.error(f"{option} is for the retrieval service, which only {' and '.join(algorithms.GRAPH_CASES)} use, "
                              f"not --algorithm {args.algorithm}")  # fmt: skip
    for option, path in [("--case-file", args.case_file)] if args.case_file else []:
        try:
            check_input_file(option, path)
        except argparse.ArgumentTypeError as err:
            parser_.error(str(err))
    nodes = params_nodes(args)
    for option, paths in (("--sim-params", args.sim_params), ("--learner-params", args.learner_params),
                          ("--retrieval-params", args.retrieval_params)):  # fmt: skip
        for path in paths:
            try:
                sections = params_file_sections(path)
            except ParamsFileError as err:
                parser_.error(f"{option} {err}")
            # rcl ignores a section for no node without a word (/attacker3/learner, a typo): refuse it.
            for key in sections:
                if not any(applies(key, node) for node in nodes[option]):
                    parser_.error(f"{option} {path}: section {key} applies to none of the nodes it is for "
                                  f"({', '.join(nodes[option])}); expected one of them, /** or a pattern matching one")  # fmt: skip
    if args.namespace:
        from rclpy.exceptions import InvalidNamespaceException
        from rclpy.validate_namespace import validate_namespace

        try:
            validate_namespace(graph_namespace(args.namespace) or "/")
        except InvalidNamespaceException as err:
            reason = re.sub(r": '[^']*'\s*\^?$", "", " ".join(str(err).split()).split(": ", 1)[-1])
            parser_.error(f"--namespace {args.namespace!r} is not a ROS namespace ({reason})")
    if args.compose and args.respawn:
        parser_.error("--compose runs every node in one process, so none can be respawned alone: drop --respawn or --compose")
    if args.quiet:
        args = dataclasses.replace(args, no_progress=True)
    return args


def main(argv: list[str] | None = None) -> int:
    try:
        return Launcher(parse_args(argv)).run()
    except KeyboardInterrupt:  # before the launcher's own handler is in place
        print("cbharl-launch: interrupted while starting", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
