"""The field as shapes: lines, goals, the opponents' home regions, robots with their labels, the ball.

One drawing for every viewer: :mod:`cbharl_sim.ros.markers` turns it into a
visualization_msgs/MarkerArray (RViz), :mod:`cbharl_sim.live_view` into a Foxglove
SceneUpdate. Positions in frame ``field`` [m]. Pure Python: no rclpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cbharl_sim.config import FIELD
from cbharl_sim.vocabulary import ROBOT_NAMES

FRAME_ID = "field"  # the frame of every position of the graph's messages
Colour = tuple[float, float, float, float]  # r, g, b, a in 0..1
WHITE: Colour = (1.0, 1.0, 1.0, 1.0)
TEAM_COLOURS: tuple[Colour, Colour] = ((0.9, 0.1, 0.1, 1.0), (0.1, 0.3, 0.9, 1.0))
GOAL_COLOURS: tuple[Colour, Colour] = ((1.0, 0.85, 0.0, 1.0), (0.2, 0.6, 1.0, 1.0))  # attacked, own
REGION_COLOUR: Colour = (0.1, 0.3, 0.9, 0.2)
BALL_COLOUR: Colour = (1.0, 0.5, 0.0, 1.0)
LINE_WIDTH = 0.025  # [m]
LABEL_HEIGHT = 0.12  # [m]


@dataclasses.dataclass(frozen=True)
class Shape:
    """One element of the drawing. ``kind``: lines (``points``: segment end pairs), cube, cylinder, sphere, text."""

    group: str  # field_lines, goals, home_regions, robots, labels, ball
    index: int
    kind: str
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    size: tuple[float, float, float] = (0.0, 0.0, 0.0)  # a line's width is size[0]; a text's height size[2]
    colour: Colour = WHITE
    yaw: float = 0.0  # [rad] about z
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""


def _rectangle(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float, float]]:
    """The four sides of an axis-aligned rectangle as point pairs."""
    corners = [(x0, y0, 0.0), (x1, y0, 0.0), (x1, y1, 0.0), (x0, y1, 0.0)]
    return [point for k in range(4) for point in (corners[k], corners[(k + 1) % 4])]


def field_line_points() -> list[tuple[float, float, float]]:
    """Segments (pairs of points) of the playing area, centre line, centre circle and penalty areas."""
    f = FIELD
    pts = _rectangle(-f.half_length, -f.half_width, f.half_length, f.half_width)
    pts += [(0.0, -f.half_width, 0.0), (0.0, f.half_width, 0.0)]
    angles = np.linspace(0.0, 2 * np.pi, 25)
    r = f.centre_circle_radius
    for a0, a1 in zip(angles[:-1], angles[1:]):
        pts += [(float(r * np.cos(a0)), float(r * np.sin(a0)), 0.0), (float(r * np.cos(a1)), float(r * np.sin(a1)), 0.0)]
    for side in (1.0, -1.0):
        x_line, x_box = side * f.half_length, side * (f.half_length - f.penalty_depth)
        pts += _rectangle(min(x_line, x_box), -f.penalty_half_width, max(x_line, x_box), f.penalty_half_width)
    return pts


def field_shapes(s, field: int, regions: np.ndarray, labels: list[str] | None = None) -> list[Shape]:
    """The drawing of field ``field`` of ``s`` (FieldArrays or an Observation); ``regions`` as from
    ``SoccerBatch.home_regions``; ``labels``: each robot's label (default: its name)."""
    f = FIELD
    shapes = [Shape("field_lines", 0, "lines", size=(LINE_WIDTH, 0.0, 0.0), points=tuple(field_line_points()))]
    d = float(s.attack_direction[field])
    for k, side in enumerate((d, -d)):
        shapes.append(Shape("goals", k, "cube", (side * (f.half_length + f.goal_depth / 2), 0.0, 0.05),
                            (f.goal_depth, 2 * f.goal_half_width, 0.1), GOAL_COLOURS[k]))  # fmt: skip
    for k, (lo, hi) in enumerate(regions):
        shapes.append(Shape("home_regions", k, "cube", (float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2, 0.005),
                            (float(hi[0] - lo[0]), float(hi[1] - lo[1]), 0.01), REGION_COLOUR))  # fmt: skip
    for r, name in enumerate(ROBOT_NAMES):
        x, y = (float(v) for v in s.pos[field, r])
        shapes.append(Shape("robots", r, "cylinder", (x, y, 0.1), (2 * f.robot_radius, 2 * f.robot_radius, 0.2),
                            TEAM_COLOURS[0 if r < 2 else 1], yaw=float(s.heading[field, r])))  # fmt: skip
        shapes.append(Shape("labels", r, "text", (x, y, 0.35), (0.0, 0.0, LABEL_HEIGHT), WHITE,
                            text=labels[r] if labels else name))  # fmt: skip
    shapes.append(Shape("ball", 0, "sphere", (float(s.ball[field, 0]), float(s.ball[field, 1]), f.ball_radius),
                        (2 * f.ball_radius,) * 3, BALL_COLOUR))  # fmt: skip
    return shapes
