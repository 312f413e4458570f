"""Test helper process: prints every TrialResult on the given topics, one JSON line each.

A recorder the test can SIGKILL at the end instead of destroying its subscriptions: in a
domain where node processes were SIGKILLed, destroying a ROS entity can deadlock inside
Fast DDS 2.14 (eProsima/Fast-DDS#6502), which would hang the test's own process.

Usage: python tests/helpers/trial_results.py TOPIC... (in the domain of ROS_DOMAIN_ID)
"""

from __future__ import annotations

import json
import os
import sys

from cbharl_framework import ros_env

ros_env.apply_defaults(os.environ)

import rclpy  # noqa: E402
from cbharl_msgs.msg import TrialResult  # noqa: E402
from rclpy.executors import ExternalShutdownException  # noqa: E402

from cbharl_framework.ros import graph  # noqa: E402


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("trial_results_recorder")
    for topic in sys.argv[1:]:
        node.create_subscription(
            TrialResult, topic, lambda msg, topic=topic: print(json.dumps({"topic": topic, "trial": msg.trial}), flush=True),
            graph.TRIAL_RESULT_QOS,
        )  # fmt: skip
    print("ready", flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == "__main__":
    main()
