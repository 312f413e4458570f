"""Pictures of the field, like the paper's Figure 1 (PuppySim 2's view).

One field's state at one tick is a :class:`FieldSnapshot`, taken from a
:class:`~cbharl_sim.soccer.SoccerBatch` field (:func:`snapshot`) or built from a
``cbharl_msgs/FieldState`` message saved as YAML (:func:`snapshot_from_message`,
:func:`load_state`). :func:`record_trial` plays one seeded trial and keeps every
tick; :func:`save_png` and :func:`save_gif` draw snapshots to files, atomically.

Drawn: the carpet, the white lines of the playing area (centre line, centre
circle, both penalty areas), the attacked goal (yellow) and our own (sky blue),
the opponents' home regions (translucent boxes), the robots (discs of
``FIELD.robot_radius`` with a heading tick; attackers red, opponents navy), the
ball (orange, drawn :data:`BALL_DRAW_SCALE` times its size so that it stays
visible), optionally the ball's path, and a title with trial, step, time,
outcome and each attacker's action.

Pure: matplotlib through its Agg canvas (no pyplot, no GUI backend), numpy,
PIL, PyYAML; no rclpy. The command line is :func:`main` (``cbharl-picture``).
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import sys
from typing import Any, BinaryIO, Callable, Mapping, Sequence

import numpy as np
from matplotlib import patheffects
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Rectangle
from PIL import Image

from cbharl_framework.files import atomic_write
from cbharl_framework.inputs import InputFileError, read_yaml
from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.scripted import scripted_actions
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import ACTION_NONE, N_ATTACKERS, N_ROBOTS, ROBOT_NAMES, Action, Outcome

#: The ball is drawn this many times its real radius (4.2 cm is a few pixels).
BALL_DRAW_SCALE = 1.6

CARPET_COLOUR = "#2f8f3a"
LINE_COLOUR = "white"
ATTACKED_GOAL_COLOUR = "#f4d11c"  # yellow, as in the 2005 league
OWN_GOAL_COLOUR = "#48aef0"  # sky blue
ATTACKER_COLOUR = "#d62728"
OPPONENT_COLOUR = "#1d3a9e"
REGION_COLOUR = "#9fb8ff"
BALL_COLOUR = "#ff8c00"

_FIGURE_WIDTH = 7.2  # inches; the height follows from the carpet's proportions
_LINE_WIDTH = 1.8  # points
_HEADING_TICK = 1.45  # heading tick length, in robot radii from the centre


@dataclasses.dataclass(frozen=True)
class FieldSnapshot:
    """One field's state at one tick, in frame ``field`` (what a picture needs)."""

    ball: np.ndarray  # (2,) ball centre [m]
    pos: np.ndarray  # (4, 2) robot centres [m], in Robot order
    heading: np.ndarray  # (4,) [rad]
    holder: int  # robot holding the ball, -1 if free
    action: tuple[int, ...]  # each attacker's current action, ACTION_NONE while it decides
    attack_direction: int  # +1: the attackers attack the goal at +x
    trial: int
    step: int
    outcome: Outcome
    dt: float  # length of one tick [s]
    home_regions: np.ndarray  # (2 [defender, goalie], 2 [min, max], 2 [x, y]) [m]

    @property
    def time(self) -> float:
        """Simulated time since the trial started [s]."""
        return self.step * self.dt


def snapshot(batch: SoccerBatch, field: int = 0) -> FieldSnapshot:
    """The state of field ``field`` of ``batch`` (copies: later steps leave it unchanged)."""
    s = batch.s
    direction = int(s.attack_direction[field])
    return FieldSnapshot(
        ball=s.ball[field].copy(),
        pos=s.pos[field].copy(),
        heading=s.heading[field].copy(),
        holder=int(s.holder[field]),
        action=tuple(int(a) for a in s.action[field]),
        attack_direction=direction,
        trial=int(s.trial[field]),
        step=int(s.step[field]),
        outcome=Outcome(int(s.outcome[field])),
        dt=batch.config.dt,
        home_regions=batch.home_regions(direction),
    )


class StateError(ValueError):
    """A field state (message data or YAML file) that cannot be drawn; the message says why."""


def _item(data: Any, key: str, where: str) -> Any:
    if not isinstance(data, Mapping):
        raise StateError(f"{where or 'the state'} must be a mapping, got {type(data).__name__}")
    if key not in data:
        raise StateError(f"missing key '{where + '.' if where else ''}{key}'")
    return data[key]


def _number(data: Any, key: str, where: str = "") -> float:
    value = _item(data, key, where)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StateError(f"'{where + '.' if where else ''}{key}' must be a number, got {value!r}")
    return float(value)


def _integer(data: Any, key: str, where: str = "") -> int:
    value = _item(data, key, where)
    if isinstance(value, bool) or not isinstance(value, int):
        raise StateError(f"'{where + '.' if where else ''}{key}' must be an integer, got {value!r}")
    return value


def _choice(value: int, allowed: Sequence[int], name: str) -> int:
    if value not in allowed:
        raise StateError(f"'{name}' is {value}, expected one of {', '.join(map(str, allowed))}")
    return value


def snapshot_from_message(data: Mapping[str, Any], config: SimConfig | None = None) -> FieldSnapshot:
    """A snapshot from a ``cbharl_msgs/FieldState`` as plain data (its YAML, loaded).

    Keys the picture does not use (``header``, ``ball_velocity``, ``done``, ...)
    may be absent. The message does not carry the opponents' home regions: they
    are those of ``config`` (default: the default :class:`SimConfig`).
    """
    robots = _item(data, "robots", "")
    if not isinstance(robots, list) or len(robots) != N_ROBOTS:
        raise StateError(f"'robots' must be a list of {N_ROBOTS} robots ({', '.join(ROBOT_NAMES)})")
    pos, heading, action = [], [], []
    for index, (robot, expected) in enumerate(zip(robots, ROBOT_NAMES)):
        where = f"robots[{index}]"
        name = _item(robot, "name", where)
        if name != expected:
            raise StateError(f"'{where}.name' is {name!r}, expected {expected!r} (robots are in index order)")
        position = _item(robot, "position", where)
        pos.append((_number(position, "x", where + ".position"), _number(position, "y", where + ".position")))
        heading.append(_number(robot, "heading", where))
        action.append(_choice(_integer(robot, "action", where), [*map(int, Action), ACTION_NONE], where + ".action"))
    ball = _item(data, "ball", "")
    direction = _choice(_integer(data, "attack_direction"), (1, -1), "attack_direction")
    batch = SoccerBatch(config or SimConfig(), 0, [0])  # only for its home_regions geometry
    return FieldSnapshot(
        ball=np.array([_number(ball, "x", "ball"), _number(ball, "y", "ball")]),
        pos=np.array(pos),
        heading=np.array(heading),
        holder=_choice(_integer(data, "ball_holder"), range(-1, N_ROBOTS), "ball_holder"),
        action=tuple(action[:N_ATTACKERS]),
        attack_direction=direction,
        trial=_integer(data, "trial"),
        step=_integer(data, "step"),
        outcome=Outcome(_choice(_integer(data, "outcome"), list(map(int, Outcome)), "outcome")),
        dt=_number(data, "dt"),
        home_regions=batch.home_regions(direction),
    )


def load_state(path: str, config: SimConfig | None = None) -> FieldSnapshot:
    """The field state saved as YAML in ``path`` (e.g. ``cbharl-inspect echo /field_state -n 1``).

    A file of several messages (``echo -n N``) gives its first. Raises
    :class:`StateError` naming the file and what is wrong with it.
    """
    try:
        data = read_yaml(path, first_document=True)
    except InputFileError as error:
        raise StateError(str(error)) from None
    if data is None:
        raise StateError(f"{path}: empty, expected a FieldState message as YAML")
    try:
        return snapshot_from_message(data, config)
    except StateError as error:
        raise StateError(f"{path}: not a FieldState message: {error}") from None


Policy = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def record_trial(
    config: SimConfig,
    run_seed: int,
    session: int = 0,
    policy: Policy = scripted_actions,
    attack_direction: int = 1,
) -> list[FieldSnapshot]:
    """Play one trial on a field of its own and return its state at every tick, start included.

    ``policy(ball (1, 2), holder (1,), attack_direction (1,)) -> (1, 2)`` action ids,
    like :func:`~cbharl_sim.scripted.scripted_actions`; robots that must decide get theirs.
    """
    batch = SoccerBatch(config, run_seed, [session], attack_direction)
    batch.reset()
    s = batch.s
    snapshots = [snapshot(batch)]
    while not s.done[0]:
        wanted = np.asarray(policy(s.ball, s.holder, s.attack_direction))
        batch.step(np.where(s.must_decide, wanted, -1))
        snapshots.append(snapshot(batch))
    return snapshots


class FieldPainter:
    """One figure of the field. :meth:`draw` moves the robots, ball and texts to a
    snapshot; the lines and goals are drawn once, so animation frames reuse them."""

    def __init__(self, dpi: float = 100) -> None:
        f = FIELD
        aspect = f.carpet_half_width / f.carpet_half_length
        axes_height = _FIGURE_WIDTH * aspect
        title_room, legend_room = 0.65, 0.3  # inches above and below the carpet
        height = axes_height + title_room + legend_room
        self.figure = Figure(figsize=(_FIGURE_WIDTH, height), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.figure)
        ax = self.figure.add_axes((0.0, legend_room / height, 1.0, axes_height / height))
        self.axes = ax
        ax.set_xlim(-f.carpet_half_length, f.carpet_half_length)
        ax.set_ylim(-f.carpet_half_width, f.carpet_half_width)
        ax.set_aspect("equal")
        ax.set_axis_off()
        self._draw_field()
        self._regions = [
            ax.add_patch(Rectangle((0, 0), 0, 0, facecolor=REGION_COLOUR, alpha=0.22, edgecolor=REGION_COLOUR,
                                   linestyle="--", linewidth=1.0, zorder=2))
            for _ in range(2)
        ]
        self._goals = {
            side: ax.add_patch(
                Rectangle((f.half_length if side > 0 else -f.half_length - f.goal_depth, -f.goal_half_width),
                          f.goal_depth, 2 * f.goal_half_width, edgecolor=LINE_COLOUR, linewidth=_LINE_WIDTH, zorder=3)
            )
            for side in (1, -1)
        }
        (self._ball_path,) = ax.plot([], [], color=BALL_COLOUR, linewidth=1.2, alpha=0.9, zorder=4)
        outline = [patheffects.withStroke(linewidth=2.2, foreground="black")]
        self._robots, self._ticks, self._labels = [], [], []
        for index, name in enumerate(ROBOT_NAMES):
            colour = ATTACKER_COLOUR if index < N_ATTACKERS else OPPONENT_COLOUR
            self._robots.append(ax.add_patch(Circle((0, 0), f.robot_radius, facecolor=colour, edgecolor="black",
                                                    linewidth=0.8, zorder=5)))
            tick = Line2D([], [], color="white", linewidth=2.0, solid_capstyle="round", zorder=6)
            self._ticks.append(ax.add_line(tick))
            self._labels.append(ax.text(0, 0, name, color="white", fontsize=8, ha="center", va="bottom",
                                        path_effects=outline, zorder=8))
        self._ball = ax.add_patch(Circle((0, 0), f.ball_radius * BALL_DRAW_SCALE, facecolor=BALL_COLOUR,
                                         edgecolor="black", linewidth=0.6, zorder=7))
        self._title = self.figure.text(0.5, 1 - 0.08 / height, "", ha="center", va="top", fontsize=10,
                                       linespacing=1.5)
        self.figure.text(
            0.5, 0.5 * legend_room / height,
            f"yellow: goal attacked   sky blue: own goal   boxes: opponents' home regions   "
            f"ball drawn {BALL_DRAW_SCALE:g}x its size",
            ha="center", va="center", fontsize=7.5, color="#333333",
        )

    def _draw_field(self) -> None:
        f, ax = FIELD, self.axes
        ax.add_patch(Rectangle((-f.carpet_half_length, -f.carpet_half_width), 2 * f.carpet_half_length,
                               2 * f.carpet_half_width, facecolor=CARPET_COLOUR, edgecolor="none", zorder=0))
        lines = dict(fill=False, edgecolor=LINE_COLOUR, linewidth=_LINE_WIDTH, zorder=1)
        ax.add_patch(Rectangle((-f.half_length, -f.half_width), 2 * f.half_length, 2 * f.half_width, **lines))
        ax.add_line(Line2D([0, 0], [-f.half_width, f.half_width], color=LINE_COLOUR, linewidth=_LINE_WIDTH, zorder=1))
        ax.add_patch(Circle((0, 0), f.centre_circle_radius, **lines))
        for side in (1, -1):
            x = f.half_length - f.penalty_depth if side > 0 else -f.half_length
            ax.add_patch(Rectangle((x, -f.penalty_half_width), f.penalty_depth, 2 * f.penalty_half_width, **lines))

    def draw(self, state: FieldSnapshot, ball_path: np.ndarray | None = None) -> None:
        """Show ``state``; ``ball_path`` ``(N, 2)`` is drawn as a line (none if ``None``)."""
        for patch, (lo, hi) in zip(self._regions, state.home_regions):
            patch.set_bounds(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1])
        for side, goal in self._goals.items():
            goal.set_facecolor(ATTACKED_GOAL_COLOUR if side == state.attack_direction else OWN_GOAL_COLOUR)
        path = np.empty((0, 2)) if ball_path is None else np.asarray(ball_path)
        self._ball_path.set_data(path[:, 0], path[:, 1])
        r = FIELD.robot_radius
        robots = zip(self._robots, self._ticks, self._labels, state.pos, state.heading)
        for robot, tick, label, centre, heading in robots:
            robot.center = centre
            tip = centre + _HEADING_TICK * r * np.array([np.cos(heading), np.sin(heading)])
            tick.set_data([centre[0], tip[0]], [centre[1], tip[1]])
            label.set_position((centre[0], centre[1] + r + 0.03))
        self._ball.center = state.ball
        outcome = "running" if state.outcome == Outcome.NONE else state.outcome.name
        # The core clears the actions when a trial ends: ACTION_NONE means "deciding" only while it runs.
        idle = "(deciding)" if state.outcome == Outcome.NONE else "-"
        doing = "   ".join(
            f"{name}: {Action(a).name if a != ACTION_NONE else idle}" for name, a in zip(ROBOT_NAMES, state.action)
        )
        self._title.set_text(
            f"trial {state.trial}   step {state.step}   t = {state.time:.2f} s   outcome: {outcome}\n{doing}"
        )

    def png(self, stream: BinaryIO) -> None:
        self.figure.savefig(stream, format="png")

    def image(self) -> Image.Image:
        """The figure as drawn now, as an RGB image."""
        self.canvas.draw()
        return Image.fromarray(np.asarray(self.canvas.buffer_rgba())[..., :3])


def _write_atomically(path: str, write: Callable[[BinaryIO], None]) -> None:
    """Render through ``write`` into memory, then write ``path`` atomically (never seen half-written)."""
    buffer = io.BytesIO()
    write(buffer)
    atomic_write(path, buffer.getvalue())


def save_png(path: str, state: FieldSnapshot, ball_path: np.ndarray | None = None, dpi: float = 100) -> None:
    """Draw ``state`` (and the ball's path, if given) to the PNG file ``path``."""
    painter = FieldPainter(dpi)
    painter.draw(state, ball_path)
    _write_atomically(path, painter.png)


def save_gif(
    path: str,
    snapshots: Sequence[FieldSnapshot],
    every: int = 2,
    fps: float | None = None,
    dpi: float = 72,
) -> None:
    """Animate every ``every``-th snapshot (and the last) with the ball's path so far, to the GIF ``path``.

    ``fps`` defaults to real time (``1 / (every * dt)``). GIF frame times are in
    hundredths of a second, so the rate is rounded to that.
    """
    if not snapshots:
        raise ValueError("save_gif needs at least one snapshot")
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    shown = list(range(0, len(snapshots), every))
    if shown[-1] != len(snapshots) - 1:
        shown.append(len(snapshots) - 1)  # the final state, with its outcome
    rate = fps if fps is not None else 1.0 / (every * snapshots[0].dt)
    if rate <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    ball = np.array([state.ball for state in snapshots])
    painter = FieldPainter(dpi)
    frames = []
    for index in shown:
        painter.draw(snapshots[index], ball[: index + 1])
        frames.append(painter.image())
    # One palette for all frames (the first has every colour but the path's, which is the ball's):
    # no flicker between frames and smaller files than a palette per frame.
    palette = frames[0].quantize(colors=96, method=Image.Quantize.MEDIANCUT)
    frames = [frame.quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames]
    duration = max(10, round(100 / rate) * 10)  # [ms], in the GIF's 10 ms steps
    durations = [duration] * (len(frames) - 1) + [max(duration, 2000)]  # hold the final state

    def write(stream: BinaryIO) -> None:
        frames[0].save(stream, format="GIF", save_all=True, append_images=frames[1:], duration=durations,
                       loop=0, optimize=False)

    _write_atomically(path, write)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="cbharl-picture",
        description="Draw the soccer field like the paper's Figure 1: the start of a seeded trial "
        "(default), its final state with the ball's path (--trial), its animation (--gif), "
        "or a saved FieldState (--state).",
    )
    parser.add_argument("--seed", type=int, default=1, help="run seed of the trial (session 0; default 1)")
    parser.add_argument("--trial", action="store_true",
                        help="play the whole trial with the scripted policy; draw its final state and the ball's path")
    parser.add_argument("--gif", metavar="PATH", help="write the animated GIF of the whole seeded trial")
    parser.add_argument("--every", type=int, default=2, metavar="N", help="GIF: draw every N-th tick (default 2)")
    parser.add_argument("--fps", type=float, help="GIF: frames per second (default: real time)")
    parser.add_argument("--state", metavar="FILE.yaml",
                        help="draw a FieldState saved as YAML "
                        "(e.g. 'cbharl-inspect echo /field_state -n 1 > FILE.yaml')")
    parser.add_argument("--out", metavar="PATH",
                        help="PNG to write (default field.png; with --gif, a PNG only if --out is given)")
    parser.add_argument("--attack-direction", type=int, choices=(1, -1), default=1,
                        help="+1: attack the goal at +x (default); -1: the mirrored half")
    args = parser.parse_args(argv)
    if args.state and (args.trial or args.gif):
        parser.error("--state draws a saved state: it does not go with --trial or --gif")
    if args.every < 1:
        parser.error("--every must be >= 1")
    if args.fps is not None and args.fps <= 0:
        parser.error("--fps must be > 0")
    out = args.out or (None if args.gif else "field.png")
    config = SimConfig()
    try:
        if args.state:
            save_png(out, load_state(args.state, config))
            return 0
        snapshots = (
            record_trial(config, args.seed, attack_direction=args.attack_direction)
            if args.trial or args.gif
            else [snapshot(_started(config, args.seed, args.attack_direction))]
        )
        if args.gif:
            save_gif(args.gif, snapshots, every=args.every, fps=args.fps)
        if out:
            path = np.array([state.ball for state in snapshots]) if args.trial else None
            save_png(out, snapshots[-1], path)
    except StateError as error:
        print(f"cbharl-picture: {error}", file=sys.stderr)
        return 1
    except OSError as error:
        print(f"cbharl-picture: {error.filename}: cannot write: {error.strerror}", file=sys.stderr)
        return 1
    return 0


def _started(config: SimConfig, run_seed: int, attack_direction: int) -> SoccerBatch:
    """A one-field batch at the start of its first trial."""
    batch = SoccerBatch(config, run_seed, [0], attack_direction)
    batch.reset()
    return batch


if __name__ == "__main__":
    sys.exit(main())
