"""A test-side ROS node that records topics and answers for robots (shared by graph tests)."""

from __future__ import annotations

import sys
import time
from typing import Callable

import rclpy
from rclpy.node import Node


def simulator_argv(*params: str, namespace: str | None = None) -> list[str]:
    """The command line of a simulator node process with ``name:=value`` parameters."""
    argv = [sys.executable, "-m", "cbharl_sim.ros.simulator_node", "--ros-args"]
    for param in params:
        argv += ["-p", param]
    if namespace:
        argv += ["-r", f"__ns:={namespace}"]
    return argv


class Probe:
    """One rclpy node in the test process; ``spin_until`` drives it."""

    def __init__(self, name: str = "test_probe") -> None:
        rclpy.init()
        self.node: Node = rclpy.create_node(name)

    def record(self, msg_type, topic: str, qos) -> list:
        """Subscribe ``topic``; the returned list fills with (arrival time, message)."""
        received: list = []
        self.node.create_subscription(msg_type, topic, lambda m: received.append((time.monotonic(), m)), qos)
        return received

    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"service {name} did not appear within {timeout:g} s")
        future = client.call_async(request)
        self.spin_until(future.done, timeout, f"the answer of {name}")
        return future.result()

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.try_shutdown()
