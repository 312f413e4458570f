"""The graph cbharl-launch starts is wired as ``graph.wiring()`` says (README's picture is drawn from it)."""

from __future__ import annotations

import sys

import pytest
from rosprobe import Probe

from cbharl_framework.ros import graph

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

DEADLINE = 180.0  # [s] for the launched nodes to start and be discovered (a loaded two-core machine: start-up alone can take a minute)
#: Every node has these; the picture leaves them out.
EVERYWHERE_TOPICS = {"/rosout", "/parameter_events"}
PARAMETER_SERVICES = {"describe_parameters", "get_parameter_types", "get_parameters", "get_type_description",
                      "list_parameters", "set_parameters", "set_parameters_atomically"}  # fmt: skip


def observed(probe: Probe, nodes: list[str]) -> set[tuple[str, str, str]]:
    """``(node, how, name)`` of ``nodes`` as the graph shows them now, without what every node has."""
    queries = (
        (graph.PUBLISHES, probe.node.get_publisher_names_and_types_by_node),
        (graph.SUBSCRIBES, probe.node.get_subscriber_names_and_types_by_node),
        (graph.SERVES, probe.node.get_service_names_and_types_by_node),
        (graph.CALLS, probe.node.get_client_names_and_types_by_node),
    )
    seen = set()
    for full in nodes:
        namespace, _, name = full.rpartition("/")
        for how, query in queries:
            try:
                found = query(name, namespace or "/")
            except Exception:  # the node is not discovered yet  # noqa: BLE001
                continue
            seen |= {(full, how, topic) for topic, _ in found
                     if topic not in EVERYWHERE_TOPICS and topic.rsplit("/", 1)[-1] not in PARAMETER_SERVICES}  # fmt: skip
    return seen


@pytest.mark.parametrize("algorithm", ["cbhaql", "q"])
def test_the_launched_graph_has_exactly_the_declared_publishers_subscribers_services_and_clients(spawn, tmp_path, algorithm):
    expected = set(graph.wiring(cases=algorithm == "cbhaql"))
    nodes = sorted({node for node, _, _ in expected})
    spawn(sys.executable, "-m", "cbharl_bringup.ros.launch", "--no-progress", "--algorithm", algorithm, "--trials", "100000",
          "--out", str(tmp_path / "run"))  # fmt: skip
    probe = Probe(f"wiring_probe_{algorithm}")
    try:
        now: set = set()

        def matches() -> bool:
            nonlocal now
            now = observed(probe, nodes)
            return now == expected

        try:
            probe.spin_until(matches, DEADLINE, "the launched graph to match graph.wiring()")
        except AssertionError as err:
            raise AssertionError(f"{err}\nmissing: {sorted(expected - now)}\nunexpected: {sorted(now - expected)}") from None
    finally:
        probe.close()
