"""Benchmark of what a bounded spin costs: rclpy's executor per callback, ``spin_once()`` against
``spin_once(timeout_sec=run.SPIN_TIMEOUT)`` (how every node spins, ``cbharl_framework.ros.run.spin``).

    tools/wsrun .venv/bin/python tools/bench_spin.py [--callbacks N] [--rounds R] [--executors single,events]

One node with a timer of period 0 (always ready: the executor's own cost per callback, no
transport), spun N callbacks each way, alternately, R rounds; prints the microseconds per
callback of each and their ratio, measured in the same run. A timeout makes rclpy's Python
executor create a timer at each wait: the price of a node that notices a context shut down in
rcl alone (rclpy's signal thread does that on SIGTERM, and wakes nothing).
"""

from __future__ import annotations

import argparse
import time

import rclpy
from rclpy.node import Node

from cbharl_framework.ros.run import SPIN_TIMEOUT, make_executor


def per_callback_us(executor, count: list[int], timeout: float | None, callbacks: int) -> float:
    """Microseconds of ``executor.spin_once(timeout)`` per callback, over ``callbacks`` callbacks."""
    count[0] = 0
    start = time.perf_counter()
    while count[0] < callbacks:
        executor.spin_once(timeout_sec=timeout)
    return (time.perf_counter() - start) / callbacks * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--callbacks", type=int, default=20_000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--executors", default="single,events")
    args = parser.parse_args()
    rclpy.init()
    try:
        for kind in args.executors.split(","):
            node = Node(f"bench_spin_{kind}")
            executor = make_executor(kind, node.context)
            executor.add_node(node)
            count = [0]
            node.create_timer(0.0, lambda: count.__setitem__(0, count[0] + 1))
            for _ in range(args.rounds):
                unbounded = per_callback_us(executor, count, None, args.callbacks)
                bounded = per_callback_us(executor, count, SPIN_TIMEOUT, args.callbacks)
                print(f"{kind:6s}  spin_once() {unbounded:6.1f} us/callback   spin_once({SPIN_TIMEOUT:g}) {bounded:6.1f} us/callback"
                      f"   ratio {bounded / unbounded:.2f}", flush=True)  # fmt: skip
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
