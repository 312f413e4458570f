"""Probe 12b: a node whose context is shut down (SIGINT, SIGTERM) while one of its callbacks runs exits cleanly.

rclpy raises then (a publish on the invalid context: RCLError; a take on a destroyed subscription:
RuntimeError); a learner stopped so printed a traceback and exited 1 (its statistics of the trial lost).
"""

from __future__ import annotations

import subprocess
import sys

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]

NODE = """
from std_msgs.msg import Empty
from rclpy.node import Node
from cbharl_sim.ros.run import run_node

class Stopped(Node):
    def __init__(self):
        super().__init__("probe12b_stopped")
        self.pub = self.create_publisher(Empty, "probe12b", 1)
        self.create_timer(0.05, self.tick)

    def tick(self):
        self.context.try_shutdown()  # what rclpy's SIGINT/SIGTERM handler does, here inside a callback
        self.pub.publish(Empty())

run_node("probe12b", Stopped, before_destroy=lambda node: print("before_destroy ran"))
"""


def test_a_context_shut_down_inside_a_callback_is_a_clean_stop():
    result = subprocess.run([sys.executable, "-c", NODE], capture_output=True, text=True, timeout=90)
    assert "Traceback" not in result.stderr and result.returncode == 0, (result.returncode, result.stderr[-2000:])
    assert "before_destroy ran" in result.stdout
