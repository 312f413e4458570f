"""Draw the ROS graph that ``cbharl-launch`` starts, from the code's own names, into README.md.

The picture is a Mermaid flowchart (GitHub renders it) between the markers
``<!-- graph:begin -->`` and ``<!-- graph:end -->``, made from
:func:`cbharl_sim.ros.graph.wiring` (which ``tests/test_graph_wiring.py`` checks
against a running graph): nodes as rounded boxes, topics as boxes, services as
hexagons; an arrow from a publisher to its topic and from the topic to each
subscriber, a dotted arrow from each caller to its service and from the service
to the node that serves it.

``--check`` writes nothing and exits 1 with one line if README.md is stale; the
build (``make setup``) runs it. Usage: python tools/gen_graph_diagram.py [--check]
"""

from __future__ import annotations

import argparse
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.append(str(REPO / "src" / "cbharl_sim"))  # the source tree, unless the workspace provides the package

from cbharl_sim.files import atomic_write_text  # noqa: E402
from cbharl_sim.ros import graph  # noqa: E402

README = REPO / "README.md"
BEGIN, END = "<!-- graph:begin -->", "<!-- graph:end -->"


def _id(name: str) -> str:
    return "n" + "".join(c if c.isalnum() else "_" for c in name)


def diagram(edges: list[tuple[str, str, str]]) -> str:
    """The Mermaid block for ``edges`` (``(node, how, name)``), markers included."""
    nodes = sorted({node for node, _, _ in edges})
    services = sorted({name for _, how, name in edges if how in (graph.SERVES, graph.CALLS)})
    topics = sorted({name for _, how, name in edges if how in (graph.PUBLISHES, graph.SUBSCRIBES)})
    lines = [BEGIN, "```mermaid", "flowchart LR"]
    lines += [f'  {_id(n)}(["{n}"])' for n in nodes]
    lines += [f'  {_id(t)}["{t}"]' for t in topics]
    lines += [f'  {_id(s)}{{{{"{s}"}}}}' for s in services]
    for node, how, name in edges:
        if how == graph.PUBLISHES:
            lines.append(f"  {_id(node)} --> {_id(name)}")
        elif how == graph.SUBSCRIBES:
            lines.append(f"  {_id(name)} --> {_id(node)}")
        elif how == graph.CALLS:
            lines.append(f"  {_id(node)} -.-> {_id(name)}")
        else:
            lines.append(f"  {_id(name)} -.- {_id(node)}")
    lines += ["```", END]
    return "\n".join(lines)


def rendered(text: str) -> str:
    """README's ``text`` with the block between the markers drawn anew."""
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"README.md: no {BEGIN} ... {END} block for the graph's picture")
    return text[:start] + diagram(graph.wiring()) + text[end + len(END) :]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report a stale README, write nothing")
    args = parser.parse_args(argv)
    text = README.read_text()
    try:
        new = rendered(text)
    except ValueError as err:
        print(f"gen_graph_diagram: {err}", file=sys.stderr)
        return 1
    if new == text:
        return 0
    if args.check:
        print("stale graph picture in README.md (run python tools/gen_graph_diagram.py)", file=sys.stderr)
        return 1
    atomic_write_text(README, new)
    print("wrote README.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
