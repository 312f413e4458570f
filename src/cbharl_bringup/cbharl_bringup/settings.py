"""cbharl-launch: the whole graph (simulator, retrieval service, two learners) as separate processes, or in one.

Its command line: every option is a field of :class:`LaunchSettings` (``--help`` lists them with
their ranges); one that sets a node's setting takes that setting's default and range. A bad
command line stops it with one line (exit 2). The launcher itself: :mod:`cbharl_bringup.ros.launch`.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import re

from cbharl_agents import algorithms
from cbharl_agents.agent import LearnerNodeSettings
from cbharl_cbr.retrieval import RetrievalNodeSettings
from cbharl_framework.inputs import InputFileError, read_input
from cbharl_framework.node_settings import NodeSettings
from cbharl_framework.params_files import ParamsFileError, applies, params_file_sections
from cbharl_framework.settings import SettingError, add_options, build, describe, setting, setting_of
from cbharl_sim.config import SimulatorSettings
from cbharl_sim.live_view import FoxgloveSettings

RESPAWN_CHECKPOINT_EVERY = 1  # trials: --respawn's --checkpoint-every unless given, so that a respawned learner loses nothing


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
        "The attackers' algorithm (" + "; ".join(f"{a}: {algorithms.BY_NAME[a].description}" for a in algorithms.GRAPH)
        + "); the retrieval service runs for " + ", ".join(algorithms.GRAPH_CASES)))  # fmt: skip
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
    # 5: room for the faults a restart cures (a killed or hung process); a node that dies more often has one it does not.
    max_respawns: int = setting(5, "With --respawn: start each node again at most this many times", low=0, high=1_000_000)
    checkpoint_every: int | None = setting_of(LearnerNodeSettings, "checkpoint_every", default=None, description=(
        "Learners save a checkpoint every this many trials, 0: only at the end (unset: "
        f"{LearnerNodeSettings().checkpoint_every}, or {RESPAWN_CHECKPOINT_EVERY} with --respawn)"))  # fmt: skip
    case_file: str = setting_of(RetrievalNodeSettings, "case_file", description=(
        "Case file of the retrieval service (empty: the installed one)"))  # fmt: skip
    sim_params: tuple[str, ...] = setting((), "Extra params file for the simulator, after the launcher's (repeatable)")
    learner_params: tuple[str, ...] = setting((), "Extra params file for the learners, after the launcher's (repeatable)")
    retrieval_params: tuple[str, ...] = setting((), "Extra params file for the retrieval service, after the launcher's (repeatable)")
    # 10 s: 10 heartbeats (/diagnostics, every second) of a node missed, on a busy machine too.
    stall_time: float = setting(10.0, (
        "Seconds without progress (no tick, no trial ended) while not paused after which the graph is stalled: the "
        "launcher names the node that went quiet and, with --respawn, restarts it, else stops the run (exit 1)"),
        low=2.0, high=3600.0)  # fmt: skip
    # 60 s: generous for a node's start (rclpy, its compiled kernels) with every other node starting on a loaded two-core machine.
    start_timeout: float = setting(60.0, (
        "Seconds a node may take to start (to be seen on the graph, its service to answer), and a respawned one to be "
        "heard again before the stall watch counts it quiet; past it the run fails naming the node"), low=1.0, high=3600.0)
    no_progress: bool = setting(False, "No live progress line")
    quiet: bool = setting(False, "No progress line, no messages but errors, no table")
    record: str = setting("", "Record every topic of the graph to this new MCAP file, in ros2 bag's layout (the recorder "
                              "node, cbharl_sim.ros.recorder_node); empty: no recording")
    foxglove: int | None = setting_of(FoxgloveSettings, "port", default=None, description=(
        f"Serve the live field to Foxglove (WebSocket) on this port (--foxglove alone: {FoxgloveSettings().port}; 0: any free "
        "port); unset: no live view"))  # fmt: skip
    foxglove_host: str = setting_of(FoxgloveSettings, "host")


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
    # The graph's names come with its QoS profiles (rclpy): imported when a command line is parsed, so that
    # LaunchSettings itself (the settings docs' generator reads it) needs no ROS.
    from cbharl_bringup.ros.nodes import graph_namespace, params_nodes

    nodes = params_nodes(args.namespace)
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
