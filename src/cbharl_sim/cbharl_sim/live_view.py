"""The live field for Foxglove: its settings and the 3D scene of one field state (foxglove.SceneUpdate).

Pure Python: no rclpy (:mod:`cbharl_sim.ros.foxglove_node` is the node).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from cbharl_sim.field_drawing import FRAME_ID, LABEL_HEIGHT, WHITE, Shape, field_shapes
from cbharl_framework.settings import setting
from cbharl_sim.vocabulary import ACTION_NONE, ROBOT_NAMES, Action

LOOPBACK = "127.0.0.1"


@dataclasses.dataclass(frozen=True)
class FoxgloveSettings:
    """How the Foxglove bridge node serves the graph (ROS parameters of node ``foxglove_bridge``)."""

    host: str = setting(LOOPBACK, "Address the Foxglove WebSocket server binds to (127.0.0.1: this machine only; another "
                                  "address lets anyone who reaches it see every topic, with no authentication)",
                        read_only=True)  # fmt: skip
    port: int = setting(8765, "Port of the Foxglove WebSocket server (0: any free port, said in the log)", low=0, high=65535,
                        read_only=True)  # fmt: skip
    scene_hz: float = setting(20.0, "The 3D scene and the texts at most this often, from the latest state [Hz] (wall clock)",
                              low=0.1, high=60.0, read_only=True)  # fmt: skip
    discovery_period: float = setting(
        0.5, "Look for new topics to serve this often (the graph's own are taken at start) [s]", low=0.05, high=60.0,
        read_only=True,
    )


SCENE_TOPIC = "/field_scene"  # foxglove.SceneUpdate: the field, its robots and ball, the status text
STATUS_POSITION = (0.0, 0.0, 1.2)  # [m] where the status text floats: above the centre spot


def action_label(action: int) -> str:
    """``kick_to_goal``, or ``none`` for ACTION_NONE (no action: waiting for a command, or an opponent)."""
    return Action(action).name.lower() if action != ACTION_NONE else "none"


def case_text(robot_ids, found, actions) -> str:
    """The team's case suggestion of one state (CaseSuggestion's entries) as text: ``attacker1: pass`` per robot with a case."""
    entries = [f"{ROBOT_NAMES[r]}: {action_label(a)}" for r, hit, a in zip(robot_ids, found, actions) if hit]
    return ", ".join(entries) if entries else "no case"


def _colour(rgba):
    from foxglove.messages import Color

    return Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])


def _pose(position, yaw: float = 0.0):
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(position=Vector3(x=position[0], y=position[1], z=position[2]),
                orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)))  # fmt: skip


def _primitive(shape: Shape):
    """(the SceneEntity argument, the primitive) of one shape."""
    from foxglove.messages import (CubePrimitive, CylinderPrimitive, LinePrimitive, LinePrimitiveLineType, Point3,
                                   SpherePrimitive, TextPrimitive, Vector3)  # fmt: skip

    size = Vector3(x=shape.size[0], y=shape.size[1], z=shape.size[2])
    if shape.kind == "lines":
        return "lines", LinePrimitive(type=LinePrimitiveLineType.LineList, pose=_pose(shape.position), thickness=shape.size[0],
                                      points=[Point3(x=p[0], y=p[1], z=p[2]) for p in shape.points], color=_colour(shape.colour))
    if shape.kind == "text":
        return "texts", TextPrimitive(pose=_pose(shape.position), billboard=True, font_size=shape.size[2],
                                      color=_colour(shape.colour), text=shape.text)  # fmt: skip
    kinds = {"cube": ("cubes", CubePrimitive), "cylinder": ("cylinders", CylinderPrimitive), "sphere": ("spheres", SpherePrimitive)}
    argument, cls = kinds[shape.kind]
    return argument, cls(pose=_pose(shape.position, shape.yaw), size=size, color=_colour(shape.colour))


def scene_update(obs, regions: np.ndarray, labels: list[str], status: str, stamp_ns: int):
    """The foxglove.SceneUpdate of one state (an Observation, B = 1): one entity per group of
    :func:`~cbharl_sim.field_drawing.field_shapes` (id: the group) and one ``status`` text; each entity's
    metadata holds the state's ``trial`` and ``step``, so a client can match it with the state."""
    from foxglove.messages import KeyValuePair, SceneEntity, SceneUpdate, Timestamp

    timestamp = Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)
    metadata = [KeyValuePair(key="trial", value=str(int(obs.trial[0]))), KeyValuePair(key="step", value=str(int(obs.step[0])))]
    shapes = field_shapes(obs, 0, regions, labels)
    shapes.append(Shape("status", 0, "text", STATUS_POSITION, (0.0, 0.0, 2 * LABEL_HEIGHT), WHITE, text=status))
    groups: dict[str, dict[str, list]] = {}
    for shape in shapes:
        argument, primitive = _primitive(shape)
        groups.setdefault(shape.group, {}).setdefault(argument, []).append(primitive)
    entities = [SceneEntity(timestamp=timestamp, frame_id=FRAME_ID, id=group, metadata=metadata, **primitives)
                for group, primitives in groups.items()]  # fmt: skip
    return SceneUpdate(entities=entities)
