"""The live field for Foxglove: its settings and the 3D scene of one field state.

Pure Python: no rclpy (:mod:`cbharl_sim.ros.foxglove_node` is the node).
"""

from __future__ import annotations

import dataclasses

from cbharl_sim.settings import setting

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
