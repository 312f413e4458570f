"""Write the constant blocks of the cbharl_msgs interfaces from cbharl_sim.vocabulary.

The Python enums are the single source; the .msg files carry a generated copy
between two marker lines. ``--check`` exits 1 (naming the file) if a copy is stale.

Usage: python tools/gen_msg_constants.py [--check]
"""

from __future__ import annotations

import argparse
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
sys.path.append(str(REPO / "src" / "cbharl_framework"))
sys.path.append(str(REPO / "src" / "cbharl_sim"))  # the source tree, unless the workspace provides it

from cbharl_sim.vocabulary import ACTION_NONE, Action, Outcome, Robot, Team  # noqa: E402

BEGIN = "# --- generated from cbharl_sim/vocabulary.py by tools/gen_msg_constants.py; do not edit ---"
END = "# --- end generated ---"
MSG_DIR = REPO / "src" / "cbharl_msgs" / "msg"


def _block(prefix: str, enum_cls, extra: dict[str, int] | None = None) -> list[str]:
    lines = [f"uint8 {prefix}_{member.name}={int(member)}" for member in enum_cls]
    lines += [f"uint8 {name}={value}" for name, value in (extra or {}).items()]
    return lines


def constant_blocks() -> dict[str, list[str]]:
    """File name -> generated constant lines."""
    return {
        "RobotState.msg": _block("TEAM", Team),
        "FieldState.msg": _block("OUTCOME", Outcome),
        "RobotCommand.msg": _block("ROBOT", Robot) + _block("ACTION", Action, {"ACTION_NONE": ACTION_NONE}),
    }


def render(text: str, lines: list[str], path: pathlib.Path) -> str:
    try:
        head, rest = text.split(BEGIN + "\n", 1)
        _, tail = rest.split(END + "\n", 1)
    except ValueError:
        raise SystemExit(f"{path}: the marker lines '{BEGIN}' and '{END}' are missing") from None
    return head + BEGIN + "\n" + "\n".join(lines) + "\n" + END + "\n" + tail


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report stale files, write nothing")
    args = parser.parse_args(argv)
    stale = []
    for name, lines in constant_blocks().items():
        path = MSG_DIR / name
        text = path.read_text()
        new = render(text, lines, path)
        if new != text:
            stale.append(path)
            if not args.check:
                path.write_text(new)
    if args.check and stale:
        print("stale generated constants in: " + ", ".join(map(str, stale)), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
