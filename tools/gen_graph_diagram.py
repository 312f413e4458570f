"""Draw the ROS graph that ``cbharl-launch`` starts, from the code's own names, into README.md.

The picture is a Mermaid flowchart (GitHub renders it) between the markers
``<!-- graph:begin -->`` and ``<!-- graph:end -->``, made from
:func:`cbharl_framework.ros.graph.wiring` (which ``tests/test_graph_wiring.py`` checks
against a running graph): nodes as rounded boxes, topics as boxes, services as
hexagons; arrows from the publishers to a topic and on to its subscribers, dotted
arrows from the callers to a service and on to the node that serves it.

``--check`` writes nothing and exits 1 with one line if README.md is stale; the
build (``make setup``) runs it. Usage: python tools/gen_graph_diagram.py [--check]
"""

from __future__ import annotations

import argparse
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.append(str(REPO / "src" / "cbharl_framework"))
sys.path.append(str(REPO / "src" / "cbharl_sim"))  # the source tree, unless the workspace provides the package

from cbharl_framework.files import atomic_write_text  # noqa: E402
from cbharl_framework.ros import graph  # noqa: E402

README = REPO / "README.md"
BEGIN, END = "<!-- graph:begin -->", "<!-- graph:end -->"


def _id(name: str) -> str:
    return "n" + "".join(c if c.isalnum() else "_" for c in name)


def diagram(edges: list[tuple[str, str, str]]) -> str:
    """The Mermaid block for ``edges`` (``(node, how, name)``), markers included: a line per topic and service."""
    nodes = sorted({node for node, _, _ in edges})
    lines = [BEGIN, "```mermaid", "flowchart LR"]
    lines += [f'  {_id(n)}(["{n}"])' for n in nodes]
    for kind, into, out_of, shape, arrow in (
        ("topic", graph.PUBLISHES, graph.SUBSCRIBES, '["{}"]', "-->"),
        ("service", graph.CALLS, graph.SERVES, '{{{{"{}"}}}}', "-.->"),
    ):
        names = sorted({name for _, how, name in edges if how in (into, out_of)})
        for name in names:
            sources = " & ".join(_id(n) for n, how, x in edges if x == name and how == into)
            targets = " & ".join(_id(n) for n, how, x in edges if x == name and how == out_of)
            box = _id(name) + shape.format(name)
            line = f"{sources} {arrow} {box}" if sources else box
            lines.append(f"  {line} {arrow} {targets}" if targets else f"  {line}")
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
