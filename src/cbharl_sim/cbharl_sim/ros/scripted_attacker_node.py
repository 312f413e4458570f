"""A scripted attacker (go to the ball, dribble, kick: :mod:`cbharl_sim.scripted`) as a node.

Run one per attacker, in the robot's namespace
(``--ros-args -r __ns:=/attacker1``): it subscribes ``/field_state`` and, when its
robot must decide, publishes the scripted action on its relative ``command``
topic, answering the (trial, step) of that state.
"""

from __future__ import annotations

from cbharl_msgs.msg import FieldState, RobotCommand
from rclpy.node import Node

from cbharl_framework.ros import graph
from cbharl_sim.ros.convert import MalformedState, observation_from_msg
from cbharl_framework.ros.run import Component, run_nodes
from cbharl_sim.scripted import scripted_actions
from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES


def robot_index(namespace: str) -> int:
    """The attacker a node drives, from the last part of its namespace (``/x/attacker2`` -> 1)."""
    name = namespace.rstrip("/").rsplit("/", 1)[-1]
    if name not in ROBOT_NAMES[:N_ATTACKERS]:
        raise ValueError(
            f"namespace {namespace!r} must end in an attacker's name ({', '.join(ROBOT_NAMES[:N_ATTACKERS])}); "
            "start the node with --ros-args -r __ns:=/attacker1"
        )
    return ROBOT_NAMES.index(name)


class ScriptedAttackerNode(Node):
    def __init__(self, **options) -> None:
        super().__init__("scripted_attacker", **options)  # options: rclpy's, e.g. cli_args in a container
        self._robot = robot_index(self.get_namespace())
        self._answered: tuple[int, int] | None = None  # (trial, decision step) already answered
        self._command_pub = self.create_publisher(RobotCommand, graph.COMMAND, graph.COMMAND_QOS)
        self.create_subscription(FieldState, graph.FIELD_STATE, self._on_state, graph.FIELD_STATE_QOS)

    def _on_state(self, msg: FieldState) -> None:
        try:
            obs = observation_from_msg(msg)
        except MalformedState as err:
            self.get_logger().warn(f"ignoring a malformed field state: {err}", throttle_duration_sec=1.0)
            return
        r = self._robot
        decision = (msg.trial, int(obs.decision_step[0, r]))
        if not obs.must_decide[0, r] or obs.done[0] or decision == self._answered:
            return
        action = scripted_actions(obs.ball, obs.holder, obs.attack_direction)[0, r]
        self._command_pub.publish(RobotCommand(robot_id=r, action=int(action), trial=msg.trial, step=msg.step))
        self._answered = decision


#: How a program runs this node (alone: :func:`main`; with others: ``cbharl_framework.ros.container``).
COMPONENT = Component("scripted_attacker", ScriptedAttackerNode, bad_start_errors=(), refusal_errors=(ValueError,))


def main(args: list[str] | None = None) -> None:
    run_nodes(COMPONENT.program, [COMPONENT], args)


if __name__ == "__main__":
    main()
