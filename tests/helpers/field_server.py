"""Test helper process: publishes a FieldState at 20 Hz and serves RetrieveCase.

Prints 'ready' once both exist. Exits by itself after --lifetime seconds, a
backstop in case a test dies before killing it.

Usage: python tests/helpers/field_server.py [--lifetime S]
"""

from __future__ import annotations

import argparse
import os
import time

from cbharl_framework import ros_env

ros_env.apply_defaults(os.environ)

import rclpy  # noqa: E402
from cbharl_msgs.msg import FieldState, RobotState  # noqa: E402
from cbharl_msgs.srv import RetrieveCase  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402

from cbharl_framework.ros import graph  # noqa: E402
from cbharl_sim.vocabulary import ROBOT_NAMES, Action  # noqa: E402

TRIAL = 7
BALL_X = 1.25


def retrieve(request: RetrieveCase.Request, response: RetrieveCase.Response) -> RetrieveCase.Response:
    # Echo parts of the request so the client can tell its own state came through.
    response.found = True
    response.case_id = f"trial{request.state.trial}_robot{request.robot_id}"
    response.similarity = request.state.ball.x
    response.has_action = True
    response.action = int(Action.KICK_TO_GOAL)
    return response


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--lifetime", type=float, default=30.0)
    args = parser.parse_args()
    rclpy.init()
    node = rclpy.create_node("test_field_server")
    try:
        state = FieldState(trial=TRIAL)
        state.ball.x = BALL_X
        state.robots = [RobotState(name=name) for name in ROBOT_NAMES]
        publisher = node.create_publisher(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)

        def tick() -> None:
            state.step += 1
            publisher.publish(state)

        node.create_timer(0.05, tick)
        node.create_service(RetrieveCase, graph.RETRIEVE_CASE, retrieve)
        print("ready", flush=True)
        end = time.monotonic() + args.lifetime
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
