"""Several of the project's nodes in one process, on one executor: a container (ROS 2 composition).

    python -m cbharl_framework.ros.container --node MODULE [--ros-args ...] [--node MODULE [--ros-args ...]] ...

Each ``MODULE`` is a node module of the project that declares its ``COMPONENT``
(:class:`cbharl_framework.ros.run.Component`: ``cbharl_sim.ros.simulator_node``,
``cbharl_cbr.ros.retrieval_node``, ``cbharl_agents.ros.learner_node``,
``cbharl_sim.ros.scripted_attacker_node``); the arguments after it, up to the next
``--node``, are that node's own ``--ros-args`` (namespace, remappings, ``-p``,
params files: rclpy's ``cli_args`` of that node), so each node is configured as if
it ran alone, and keeps its name, topics, services and parameters: the ROS CLI,
``cbharl-inspect`` and the launcher see the same graph. Messages between the nodes
still go through the middleware (Fast DDS hands them over inside the process), but
none waits for another process to be scheduled: on a 2-core machine the lockstep
graph runs about three times faster with the ``events`` executor (docs/speed.md,
"The graph"). What is given up: a node that fails stops the others, so none can be
respawned alone; and every node must use the same executor (its ``executor``
setting). ``cbharl-launch --compose`` starts the graph this way.

A mistake on the command line stops it with one line, exit code 2; each node's
refusals are its own (a learner's bad checkpoint: ``learner: ...``, exit 1).
"""

from __future__ import annotations

import importlib
import sys

from cbharl_framework.ros.run import Component, run_nodes

PROGRAM = "container"
NODE_OPTION = "--node"
USAGE = f"usage: python -m cbharl_framework.ros.container {NODE_OPTION} MODULE [--ros-args ...] [{NODE_OPTION} MODULE ...]"


def parse(argv: list[str]) -> list[tuple[str, list[str]]]:
    """``(module, its arguments)`` per ``--node``; ``ValueError`` (one line) for a command line of another shape."""
    if not argv or argv[0] != NODE_OPTION:
        raise ValueError(f"expected {NODE_OPTION} MODULE first, got {' '.join(argv[:3]) or 'nothing'}; {USAGE}")
    groups: list[tuple[str, list[str]]] = []
    for word in argv:
        if word == NODE_OPTION:
            groups.append(("", []))
        elif not groups[-1][0]:
            groups[-1] = (word, [])
        else:
            groups[-1][1].append(word)
    for module, node_args in groups:
        if not module or module.startswith("-"):
            raise ValueError(f"{NODE_OPTION} needs a node module after it; {USAGE}")
        if node_args and node_args[0] != "--ros-args":
            raise ValueError(f"{module}: its arguments must be --ros-args ..., got {node_args[0]!r}; {USAGE}")
    return groups


def component_of(module: str) -> Component:
    """The ``COMPONENT`` of node module ``module``; ``ValueError`` (one line) if there is none."""
    try:
        found = getattr(importlib.import_module(module), "COMPONENT", None)
    except ImportError as err:
        raise ValueError(f"{NODE_OPTION} {module}: cannot import it ({err})") from None
    if not isinstance(found, Component):
        raise ValueError(f"{NODE_OPTION} {module}: not a node module of this project (it declares no COMPONENT)")
    return found


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    try:
        groups = parse(argv)
        components = [component_of(module) for module, _ in groups]
    except ValueError as err:
        print(f"{PROGRAM}: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    # The process's own ROS arguments are none: each node reads its own (rclpy would read sys.argv for all).
    run_nodes(PROGRAM, components, args=[PROGRAM], node_args=[node_args for _, node_args in groups])


if __name__ == "__main__":
    main()
