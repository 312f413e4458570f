"""Look at a recording (cbharl-launch --record, the recorder node) with readers that share nothing with the writer.

    python tools/recording_info.py info FILE.mcap          # like `ros2 bag info`, read by rosbags
    python tools/recording_info.py plot FILE.mcap OUT.png [--trial N]   # one trial's paths, decoded by mcap-ros2-support

``info`` prints what ``ros2 bag info`` prints for an MCAP file (files, size, storage, ROS
distro, duration, start, end, messages, one line per topic), as the ``rosbags`` library
reads it: its own MCAP parser, which scans a file without summary (a killed recorder's);
the ROS distro from the ``rosbag2`` metadata record, by the ``mcap`` library.
``plot`` draws, from the ``/field_state`` messages of one trial (the first whole one by
default) decoded by ``mcap-ros2-support`` from the schemas in the file, the paths of the
robots and the ball on the field, and writes the PNG atomically.
"""

from __future__ import annotations

import argparse
import datetime
import io
import pathlib
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
for package in ("cbharl_sim",):
    sys.path.append(str(REPO / "src" / package))  # the source tree, unless the workspace provides the packages


def _time(ns: int) -> str:
    moment = datetime.datetime.fromtimestamp(ns / 1e9, datetime.timezone.utc)
    return f"{moment:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns / 1e9:.9f})"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    return ""


def ros_distro(path: pathlib.Path) -> str:
    """ROS_DISTRO of the file's ``rosbag2`` metadata record (rosbags reads it only from a bag folder's metadata.yaml)."""
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        found = [m.metadata.get("ROS_DISTRO") for m in make_reader(stream).iter_metadata() if m.name == "rosbag2"]
    return found[0] if found and found[0] else "unknown"


def info(path: pathlib.Path) -> str:
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        topics = sorted(reader.connections, key=lambda c: c.topic)
        width = max(len(c.topic) for c in topics) if topics else 0
        type_width = max(len(c.msgtype) for c in topics) if topics else 0
        lines = [
            f"Files:             {path.name}",
            f"Bag size:          {_size(path.stat().st_size)}",
            "Storage id:        mcap",
            f"ROS Distro:        {ros_distro(path)}",
            f"Duration:          {reader.duration / 1e9:.9f}s",
            f"Start:             {_time(reader.start_time)}",
            f"End:               {_time(reader.end_time)}",
            f"Messages:          {reader.message_count}",
        ]
        for k, c in enumerate(topics):
            head = "Topic information: " if k == 0 else " " * 19
            lines.append(f"{head}Topic: {c.topic:{width}s} | Type: {c.msgtype:{type_width}s} | Count: {c.msgcount} | "
                         f"Serialization Format: {c.ext.serialization_format}")  # fmt: skip
    return "\n".join(lines)


def plot(path: pathlib.Path, out: pathlib.Path, trial: int | None) -> str:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from mcap_ros2.reader import read_ros2_messages

    from cbharl_sim.field_drawing import BALL_COLOUR, TEAM_COLOURS, field_line_points
    from cbharl_framework.files import atomic_write
    from cbharl_sim.vocabulary import ROBOT_NAMES

    by_trial: dict[int, list] = {}
    for message in read_ros2_messages(str(path), topics=["/field_state"]):
        by_trial.setdefault(message.ros_msg.trial, []).append(message.ros_msg)
    whole = [t for t, states in sorted(by_trial.items()) if states[-1].done and states[0].step == 0]
    if not whole:
        raise SystemExit(f"recording_info: {path}: no whole trial on /field_state")
    chosen = trial if trial is not None else whole[0]
    if chosen not in by_trial:
        raise SystemExit(f"recording_info: {path}: no trial {chosen} on /field_state (trials {min(by_trial)}..{max(by_trial)})")
    states = by_trial[chosen]
    figure = Figure(figsize=(8, 5.6), dpi=100)
    axes = figure.add_subplot()
    points = field_line_points()
    for start, end in zip(points[::2], points[1::2]):
        axes.plot([start[0], end[0]], [start[1], end[1]], color="0.6", linewidth=0.8)
    for r, name in enumerate(ROBOT_NAMES):
        xs, ys = [s.robots[r].position.x for s in states], [s.robots[r].position.y for s in states]
        colour = TEAM_COLOURS[0 if r < 2 else 1][:3]
        axes.plot(xs, ys, "-", color=colour, alpha=0.4 + 0.3 * (r % 2), label=name)
        axes.plot(xs[-1:], ys[-1:], "o", color=colour)
    axes.plot([s.ball.x for s in states], [s.ball.y for s in states], "--", color=BALL_COLOUR[:3], label="ball")
    axes.plot([states[-1].ball.x], [states[-1].ball.y], "o", color=BALL_COLOUR[:3])
    axes.set_aspect("equal")
    axes.set_xlabel("x [m] (frame field)")
    axes.set_ylabel("y [m]")
    outcome = {1: "goal", 2: "close", 3: "block", 4: "out", 5: "timeout"}.get(states[-1].outcome, "?")
    axes.set_title(f"{path.name}: trial {chosen} from /field_state ({len(states)} states, {states[-1].step} ticks, {outcome})")
    axes.legend(loc="upper left", fontsize=8, ncol=5, frameon=False)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    atomic_write(out, buffer.getvalue())
    return f"wrote {out}: trial {chosen}, {len(states)} states"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("info", help="ros2 bag info, by rosbags").add_argument("file", type=pathlib.Path)
    drawing = commands.add_parser("plot", help="one trial's paths, by mcap-ros2-support")
    drawing.add_argument("file", type=pathlib.Path)
    drawing.add_argument("out", type=pathlib.Path)
    drawing.add_argument("--trial", type=int, default=None)
    args = parser.parse_args(argv)
    if not args.file.is_file():
        parser.exit(2, f"recording_info: {args.file}: no such file\n")
    print(info(args.file) if args.command == "info" else plot(args.file, args.out, args.trial))
    return 0


if __name__ == "__main__":
    sys.exit(main())
