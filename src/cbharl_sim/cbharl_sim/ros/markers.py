"""The field as a visualization_msgs/MarkerArray (frame ``field``), for RViz.

Markers: the lines (``field_lines``), both goals (``goals``), the opponents'
home regions (``home_regions``), one cylinder and one label per robot
(``robots``, ``labels``) and the ball (``ball``).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from cbharl_sim.config import FIELD
from cbharl_sim.ros.convert import FRAME_ID
from cbharl_sim.soccer import FieldArrays
from cbharl_sim.vocabulary import ROBOT_NAMES

WHITE = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
TEAM_COLOURS = (ColorRGBA(r=0.9, g=0.1, b=0.1, a=1.0), ColorRGBA(r=0.1, g=0.3, b=0.9, a=1.0))
GOAL_COLOURS = (ColorRGBA(r=1.0, g=0.85, b=0.0, a=1.0), ColorRGBA(r=0.2, g=0.6, b=1.0, a=1.0))  # attacked, own
REGION_COLOUR = ColorRGBA(r=0.1, g=0.3, b=0.9, a=0.2)
BALL_COLOUR = ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0)


def _p(x: float, y: float, z: float = 0.0) -> Point:
    return Point(x=float(x), y=float(y), z=float(z))


def _rectangle(x0: float, y0: float, x1: float, y1: float) -> list[Point]:
    """The four sides of an axis-aligned rectangle as LINE_LIST point pairs."""
    corners = [_p(x0, y0), _p(x1, y0), _p(x1, y1), _p(x0, y1)]
    return [point for k in range(4) for point in (corners[k], corners[(k + 1) % 4])]


def field_line_points() -> list[Point]:
    """Segments (pairs of points) of the playing area, centre line, centre circle and penalty areas."""
    f = FIELD
    pts = _rectangle(-f.half_length, -f.half_width, f.half_length, f.half_width)
    pts += [_p(0.0, -f.half_width), _p(0.0, f.half_width)]
    angles = np.linspace(0.0, 2 * np.pi, 25)
    for a0, a1 in zip(angles[:-1], angles[1:]):
        r = f.centre_circle_radius
        pts += [_p(r * np.cos(a0), r * np.sin(a0)), _p(r * np.cos(a1), r * np.sin(a1))]
    for side in (1.0, -1.0):
        x_line, x_box = side * f.half_length, side * (f.half_length - f.penalty_depth)
        pts += _rectangle(min(x_line, x_box), -f.penalty_half_width, max(x_line, x_box), f.penalty_half_width)
    return pts


def marker_array(s: FieldArrays, field: int, regions: np.ndarray, stamp: Time) -> MarkerArray:
    """All markers of field ``field``; ``regions`` as from ``SoccerBatch.home_regions``."""
    f = FIELD
    markers = []

    def marker(ns: str, ident: int, kind: int) -> Marker:
        m = Marker()
        m.header.frame_id = FRAME_ID
        m.header.stamp = stamp
        m.ns, m.id, m.type, m.action = ns, ident, kind, Marker.ADD
        m.pose.orientation.w = 1.0
        markers.append(m)
        return m

    lines = marker("field_lines", 0, Marker.LINE_LIST)
    lines.scale.x = 0.025
    lines.color = WHITE
    lines.points = field_line_points()
    d = float(s.attack_direction[field])
    for k, side in enumerate((d, -d)):
        goal = marker("goals", k, Marker.CUBE)
        goal.pose.position = _p(side * (f.half_length + f.goal_depth / 2), 0.0, 0.05)
        goal.scale.x, goal.scale.y, goal.scale.z = f.goal_depth, 2 * f.goal_half_width, 0.1
        goal.color = GOAL_COLOURS[k]
    for k, (lo, hi) in enumerate(regions):
        box = marker("home_regions", k, Marker.CUBE)
        box.pose.position = _p((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.005)
        box.scale.x, box.scale.y, box.scale.z = hi[0] - lo[0], hi[1] - lo[1], 0.01
        box.color = REGION_COLOUR
    for r, name in enumerate(ROBOT_NAMES):
        x, y = s.pos[field, r]
        body = marker("robots", r, Marker.CYLINDER)
        body.pose.position = _p(x, y, 0.1)
        body.pose.orientation.z = float(np.sin(s.heading[field, r] / 2))
        body.pose.orientation.w = float(np.cos(s.heading[field, r] / 2))
        body.scale.x = body.scale.y = 2 * f.robot_radius
        body.scale.z = 0.2
        body.color = TEAM_COLOURS[0 if r < 2 else 1]
        label = marker("labels", r, Marker.TEXT_VIEW_FACING)
        label.pose.position = _p(x, y, 0.35)
        label.scale.z = 0.12
        label.color = WHITE
        label.text = name
    ball = marker("ball", 0, Marker.SPHERE)
    ball.pose.position = _p(s.ball[field, 0], s.ball[field, 1], f.ball_radius)
    ball.scale.x = ball.scale.y = ball.scale.z = 2 * f.ball_radius
    ball.color = BALL_COLOUR
    return MarkerArray(markers=markers)
