"""The nodes cbharl-launch starts, declared once (:data:`NODES`), and the names of a graph.

``--namespace NS`` runs the whole graph under ``/NS``: every node's namespace is prefixed, and
the graph's absolute names (``/field_state``, ``/trial_result``, ``/retrieve_case``, ``/clock``,
...: every absolute name of :mod:`cbharl_framework.ros.graph`) are remapped under it
(``-r /field_state:=/NS/field_state``), so two graphs can run in one ROS domain without seeing each other.
"""

from __future__ import annotations

import pathlib

from cbharl_agents import algorithms
from cbharl_agents.agent import LearnerNodeSettings
from cbharl_agents.learner import LearnerConfig
from cbharl_bringup.supervision import NodeKind, NodeSpec
from cbharl_cbr.retrieval import RetrievalConfig, RetrievalNodeSettings
from cbharl_framework.ros import container, graph
from cbharl_sim.config import SimConfig, SimulatorSettings
from cbharl_sim.live_view import FoxgloveSettings
from cbharl_sim.recording import RecorderSettings
from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES

#: Every node a run may start, by ROS name, in the order the launcher lists them.
NODES = {kind.node: kind for kind in (
    NodeKind(graph.SIMULATOR_NODE, "cbharl_sim.ros.simulator_node", (SimulatorSettings, SimConfig), heartbeat=True),
    NodeKind(graph.RETRIEVAL_NODE, "cbharl_cbr.ros.retrieval_node", (RetrievalNodeSettings, RetrievalConfig), cases=True),
    NodeKind(graph.LEARNER_NODE, "cbharl_agents.ros.learner_node", (LearnerNodeSettings, LearnerConfig), learner=True,
             per_robot=True, heartbeat=True),
    NodeKind(graph.RECORDER_NODE, "cbharl_sim.ros.recorder_node", (RecorderSettings,), tool=True),
    NodeKind(graph.FOXGLOVE_NODE, "cbharl_sim.ros.foxglove_node", (FoxgloveSettings,), tool=True),
)}  # fmt: skip
#: --compose: not a node but the one process that runs every node (as ROS 2 composition).
CONTAINER = NodeKind(container.PROGRAM, container.__name__)
LAUNCHER_NODE = "launcher"  # the launcher's own node (its graph monitor)


def graph_namespace(namespace: str) -> str:
    """``"field2"`` or ``"/field2/"`` -> ``"/field2"``; ``""`` -> ``""``."""
    parts = [part for part in namespace.split("/") if part]
    return "/" + "/".join(parts) if parts else ""


def robot_namespace(ns: str, robot: int) -> str:
    """The namespace of robot ``robot``'s nodes in the graph namespace ``ns``."""
    return f"{ns}/{ROBOT_NAMES[robot]}"


def spec_name(kind: NodeKind, robot: int | None = None) -> str:
    """A node's name in the launcher's messages, files and run.json: ``simulator``, ``learner_attacker1``, ..."""
    return kind.node if robot is None else f"{kind.node}_{ROBOT_NAMES[robot]}"


def runs(kind: NodeKind, algorithm: str) -> bool:
    """Whether a graph of ``algorithm`` has node ``kind`` (tools aside: they run when asked for)."""
    return not kind.tool and (not kind.cases or algorithm in algorithms.GRAPH_CASES)


def node_names(namespace: str, algorithm: str) -> list[str]:
    """The fully qualified names of the nodes of a graph (the launcher's own included)."""
    ns = graph_namespace(namespace)
    names = [f"{ns}/{LAUNCHER_NODE}"]
    for kind in NODES.values():
        if runs(kind, algorithm):
            names += [f"{robot_namespace(ns, r)}/{kind.node}" for r in range(N_ATTACKERS)] if kind.per_robot else [f"{ns}/{kind.node}"]
    return names


def absolute_names() -> list[str]:
    """Every absolute topic and service name of the graph module (the shared names to remap)."""
    return sorted({v for k, v in vars(graph).items() if k.isupper() and isinstance(v, str) and v.startswith("/")})


def remap_args(namespace: str) -> list[str]:
    """``-r /name:=/<ns>/name`` for every shared absolute name; nothing without a namespace."""
    ns = graph_namespace(namespace)
    args: list[str] = []
    if ns:
        for name in absolute_names():
            args += ["-r", f"{name}:={ns}{name}"]
    return args


def params_nodes(namespace: str) -> dict[str, list[str]]:
    """Each extra params-file option -> the nodes (fully qualified) it is passed to."""
    ns = graph_namespace(namespace)
    return {"--sim-params": [f"{ns}/{graph.SIMULATOR_NODE}"], "--retrieval-params": [f"{ns}/{graph.RETRIEVAL_NODE}"],
            "--learner-params": [f"{robot_namespace(ns, r)}/{graph.LEARNER_NODE}" for r in range(N_ATTACKERS)]}  # fmt: skip


def node_specs(args) -> list[NodeSpec]:
    """The node processes of a run of ``args`` (resolved :class:`~cbharl_bringup.settings.LaunchSettings`): the tools
    asked for first, then the simulator, the retrieval service (if the algorithm uses cases) and a learner per attacker."""
    a, ns = args, graph_namespace(args.namespace)
    tools = {graph.RECORDER_NODE: {"path": str(pathlib.Path(a.record).absolute())} if a.record else None,
             graph.FOXGLOVE_NODE: {"port": a.foxglove, "host": a.foxglove_host} if a.foxglove is not None else None}
    specs = [NodeSpec(spec_name(NODES[name]), NODES[name], ns, {"executor": a.executor} | params)
             for name, params in tools.items() if params is not None]  # fmt: skip
    sim = {"executor": a.executor, "mode": a.mode, "seed": a.seed, "session": a.session, "max_trials": a.trials,
           "rate_hz": float(a.rate_hz), "markers_hz": float(a.markers_hz)}  # fmt: skip
    if a.compose:
        sim["start_paused"] = True  # every node starts at once: the simulator waits for the resume
    simulator = NODES[graph.SIMULATOR_NODE]
    specs.append(NodeSpec(spec_name(simulator), simulator, ns, sim, list(a.sim_params)))
    retrieval = NODES[graph.RETRIEVAL_NODE]
    if runs(retrieval, a.algorithm):
        params = {"executor": a.executor} | ({"case_file": a.case_file} if a.case_file else {})
        specs.append(NodeSpec(spec_name(retrieval), retrieval, ns, params, list(a.retrieval_params)))
    learner = NODES[graph.LEARNER_NODE]
    for r in range(N_ATTACKERS):
        params = {
            "executor": a.executor, "algorithm": a.algorithm, "seed": a.seed, "session": a.session, "mode": a.mode,
            "checkpoint_dir": str(pathlib.Path(a.out) / "checkpoints"), "checkpoint_every": a.checkpoint_every, "resume": False,
        }  # fmt: skip
        specs.append(NodeSpec(spec_name(learner, r), learner, robot_namespace(ns, r), params, list(a.learner_params), robot=r))
    return specs


def heartbeat_sources(specs: list[NodeSpec]) -> dict[str, str]:
    """The source of each node's status on /diagnostics (the part of the status's name before ``: ``) -> the node."""
    return {(f"{spec.namespace}/{spec.kind.node}" if spec.kind.per_robot else spec.kind.node): spec.name
            for spec in specs if spec.kind.heartbeat}  # fmt: skip
