"""Test helper process: takes one FieldState from the graph and asks RetrieveCase about it.

Prints one JSON line with what it received and what the service answered;
exits 1 with a message if either does not come within --timeout seconds.

Usage: python tests/helpers/field_client.py [--timeout S]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from cbharl_framework import ros_env

ros_env.apply_defaults(os.environ)

import rclpy  # noqa: E402
from cbharl_msgs.msg import FieldState  # noqa: E402
from cbharl_msgs.srv import RetrieveCase  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402

from cbharl_framework.ros import graph  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--timeout", type=float, default=15.0)
    args = parser.parse_args()
    deadline = time.monotonic() + args.timeout
    rclpy.init()
    node = rclpy.create_node("test_field_client")
    try:
        states: list[FieldState] = []
        node.create_subscription(FieldState, graph.FIELD_STATE, states.append, graph.FIELD_STATE_QOS)
        while not states and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not states:
            print(f"no FieldState on {graph.FIELD_STATE} within {args.timeout:g} s", file=sys.stderr)
            return 1
        client = node.create_client(RetrieveCase, graph.RETRIEVE_CASE)
        if not client.wait_for_service(timeout_sec=max(0.0, deadline - time.monotonic())):
            print(f"service {graph.RETRIEVE_CASE} not available", file=sys.stderr)
            return 1
        future = client.call_async(RetrieveCase.Request(state=states[0], robot_id=1))
        rclpy.spin_until_future_complete(node, future, timeout_sec=max(0.0, deadline - time.monotonic()))
        if not future.done():
            print(f"no answer from {graph.RETRIEVE_CASE}", file=sys.stderr)
            return 1
        answer = future.result()
        print(json.dumps({
            "trial": states[0].trial,
            "ball_x": states[0].ball.x,
            "robots": [robot.name for robot in states[0].robots],
            "found": answer.found,
            "case_id": answer.case_id,
            "similarity": answer.similarity,
            "action": answer.action,
        }))
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
