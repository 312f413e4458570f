"""The field as a visualization_msgs/MarkerArray (frame ``field``), for RViz.

Markers: the shapes of :func:`cbharl_sim.field_drawing.field_shapes`, namespace by group:
the lines (``field_lines``), both goals (``goals``), the opponents' home regions
(``home_regions``), one cylinder and one label per robot (``robots``, ``labels``) and the
ball (``ball``).
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from cbharl_sim.field_drawing import Shape, field_shapes
from cbharl_sim.ros.convert import FRAME_ID
from cbharl_sim.soccer import FieldArrays

MARKER_TYPES = {"lines": Marker.LINE_LIST, "cube": Marker.CUBE, "cylinder": Marker.CYLINDER, "sphere": Marker.SPHERE,
                "text": Marker.TEXT_VIEW_FACING}  # fmt: skip


def _point(xyz) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def marker(shape: Shape, stamp: Time) -> Marker:
    m = Marker()
    m.header.frame_id = FRAME_ID
    m.header.stamp = stamp
    m.ns, m.id, m.type, m.action = shape.group, shape.index, MARKER_TYPES[shape.kind], Marker.ADD
    m.pose.position = _point(shape.position)
    m.pose.orientation.z = float(np.sin(shape.yaw / 2))
    m.pose.orientation.w = float(np.cos(shape.yaw / 2))
    if shape.kind == "lines":
        m.scale.x = shape.size[0]
        m.points = [_point(p) for p in shape.points]
    elif shape.kind == "text":
        m.scale.z = shape.size[2]
        m.text = shape.text
    else:
        m.scale.x, m.scale.y, m.scale.z = shape.size
    m.color = ColorRGBA(r=shape.colour[0], g=shape.colour[1], b=shape.colour[2], a=shape.colour[3])
    return m


def marker_array(s: FieldArrays, field: int, regions: np.ndarray, stamp: Time) -> MarkerArray:
    """All markers of field ``field``; ``regions`` as from ``SoccerBatch.home_regions``."""
    return MarkerArray(markers=[marker(shape, stamp) for shape in field_shapes(s, field, regions)])
