"""The Foxglove bridge node: the live field, and every topic of the graph, in the Foxglove app.

    ros2 run cbharl_sim foxglove_bridge [--ros-args -p port:=8765]
    cbharl-launch --foxglove [PORT] ...

Then open Foxglove, "Open connection", Foxglove WebSocket, ``ws://127.0.0.1:8765``.

It serves, through foxglove-sdk's WebSocket server (protocol ``foxglove.websocket.v1``):

* ``/field_scene`` (foxglove.SceneUpdate, for the 3D panel, frame ``field``): the field's
  lines, both goals, the opponents' home regions (of the default SimConfig), the robots, each
  attacker labelled with its last action, the ball, and a status text: trial, step and the
  team's active case (its last case suggestion). It is made from the latest
  ``/field_state`` at most ``scene_hz`` times a second, and only while a client subscribes;
* every topic of the graph (:class:`cbharl_sim.ros.topics.GraphTap`) as its CDR bytes with
  its ros2msg schema, as Foxglove's own ROS bridge serves them: Foxglove decodes them, so
  its Raw Messages, Plot and State panels show them.

It advertises every topic it finds, and subscribes a ROS topic only while a client subscribes
to it (or to the scene, which takes ``/field_state`` and ``/case_suggestion``), checked every
``FOLLOW_PERIOD``: with no client it costs the graph nothing per message.

Security: the server binds to 127.0.0.1 (this machine only) unless ``host`` says otherwise;
it has no authentication, so on another address anyone who reaches the port sees every
topic. Parameters: :class:`cbharl_sim.live_view.FoxgloveSettings`. A port it cannot bind
stops it at start with one line, exit 2.
"""

from __future__ import annotations

import foxglove
from cbharl_msgs.msg import CaseSuggestion, FieldState
from foxglove.channels import SceneUpdateChannel
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from cbharl_sim.config import SimConfig
from cbharl_sim.live_view import SCENE_TOPIC, FoxgloveSettings, action_label, case_text, scene_update
from cbharl_sim.recording import SCHEMA_ENCODING, message_definition
from cbharl_framework.ros import graph
from cbharl_sim.ros.convert import MalformedState, observation_from_msg
from cbharl_framework.ros.params import ParameterBinding
from cbharl_framework.ros.run import Component, run_nodes
from cbharl_sim.ros.topics import GraphTap
from cbharl_framework.settings import SettingError
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import ACTION_NONE, N_ATTACKERS, ROBOT_NAMES

PROGRAM = "foxglove_bridge"
FOLLOW_PERIOD = 0.2  # [s] how often the ROS subscriptions follow the clients' subscriptions


class FoxgloveBridgeNode(Node):
    def __init__(self, **options) -> None:
        super().__init__(graph.FOXGLOVE_NODE, **options)  # options: rclpy's, e.g. cli_args in a container
        settings = ParameterBinding(self, FoxgloveSettings).value
        self._foxglove = foxglove.Context()  # this node's channels and server only (several in one process stay apart)
        try:
            self.server = foxglove.start_server(name="cbharl", host=settings.host, port=settings.port, context=self._foxglove)
        except RuntimeError as err:
            raise SettingError(f"cannot serve on {settings.host}:{settings.port} ({err})") from None
        self._scene = SceneUpdateChannel(SCENE_TOPIC, context=self._foxglove)
        self._channels: dict[str, foxglove.Channel] = {}  # topics without a definition installed are not served
        self._state_topic = self.resolve_topic_name(graph.FIELD_STATE)
        self._case_topic = self.resolve_topic_name(graph.CASE_SUGGESTION)
        self._state: bytes | None = None  # the latest /field_state, still serialized
        self._shown: bytes | None = None  # the one the scene shows
        self._case: bytes | None = None
        self._last_actions = [ACTION_NONE] * N_ATTACKERS
        self._regions = SoccerBatch(SimConfig(), 0, [0]).home_regions
        self.tap = GraphTap(self, self._on_message, settings.discovery_period, on_topic=self._advertise, lazy=True)
        self.create_timer(1.0 / settings.scene_hz, self._publish_scene)
        self.create_timer(FOLLOW_PERIOD, self._follow_clients)
        self.get_logger().info(f"serving the graph to Foxglove on ws://{settings.host}:{self.server.port}")

    def _on_message(self, topic: str, data: bytes, log_time: int) -> None:
        if topic == self._state_topic:
            self._state = data
        elif topic == self._case_topic:
            self._case = data
        channel = self._channels.get(topic)
        if channel is not None and channel.has_sinks():
            channel.log(data, log_time=log_time)

    def _advertise(self, topic: str, type_name: str) -> None:
        """A channel for a topic the tap found: its CDR bytes with the type's full ros2msg definition."""
        try:
            schema = foxglove.Schema(name=type_name, encoding=SCHEMA_ENCODING, data=message_definition(type_name).encode())
        except LookupError as err:
            self.get_logger().warn(f"not serving {topic}: {err}")
            return
        self._channels[topic] = foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=self._foxglove)

    def _follow_clients(self) -> None:
        """Take each ROS topic while a client watches it, or the scene made from it."""
        scene = self._scene.has_sinks()
        for topic in self.tap.types:
            channel = self._channels.get(topic)
            for_scene = scene and topic in (self._state_topic, self._case_topic)
            self.tap.take(topic, for_scene or (channel is not None and channel.has_sinks()))

    def _labels(self, msg: FieldState) -> list[str]:
        """Each robot's name, an attacker's with its last action (the current one, or the one before a decision)."""
        labels = []
        for r, robot in enumerate(msg.robots):
            if r < N_ATTACKERS:
                if robot.action != ACTION_NONE:
                    self._last_actions[r] = robot.action
                labels.append(f"{ROBOT_NAMES[r]}: {action_label(self._last_actions[r])}")
            else:
                labels.append(ROBOT_NAMES[r])
        return labels

    def _publish_scene(self) -> None:
        if self._state is None or self._state is self._shown or not self._scene.has_sinks():
            return
        self._shown = self._state
        msg = deserialize_message(self._state, FieldState)
        try:
            obs = observation_from_msg(msg)
        except MalformedState as err:
            self.get_logger().warn(f"not showing a malformed field state: {err}", throttle_duration_sec=5.0)
            return
        case = deserialize_message(self._case, CaseSuggestion) if self._case is not None else None
        active = case_text(case.robot_id, case.found, case.action) if case is not None and case.trial == msg.trial else "no case"
        status = f"trial {msg.trial}, step {msg.step} | case: {active}"
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._scene.log(scene_update(obs, self._regions(msg.attack_direction), self._labels(msg), status, stamp_ns))


def stop_server(node: FoxgloveBridgeNode) -> None:
    node.server.stop()


#: How a program runs this node (alone: :func:`main`; with others: ``cbharl_framework.ros.container``).
COMPONENT = Component(PROGRAM, FoxgloveBridgeNode, before_destroy=stop_server)


def main(args: list[str] | None = None) -> None:
    run_nodes(COMPONENT.program, [COMPONENT], args)


if __name__ == "__main__":
    main()
