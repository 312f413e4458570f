"""The settings every node of the project declares (ROS parameters, applied by ``cbharl_framework.ros.run``)."""

from __future__ import annotations

import dataclasses

from cbharl_framework.settings import setting

#: The executors a node can spin with (:class:`NodeSettings`), applied by ``cbharl_framework.ros.run.run_node``.
EXECUTORS = ("single", "events")


@dataclasses.dataclass(frozen=True)
class NodeSettings:
    """Settings of every node of the project (ROS parameters of each node, declared and applied by ``run_node``)."""

    executor: str = setting(
        "single",
        "The rclpy executor that spins the node: single: SingleThreadedExecutor; events: rclpy.experimental.EventsExecutor "
        "(C++ event queue), spun in timed spin_once calls",
        choices=EXECUTORS,
        read_only=True,
    )
