"""Send the simulator fuzzed robot commands, every one of them wrong by construction.

    tools/wsrun .venv/bin/python tools/fuzz_commands.py [--count 10000] [--seed 0] [--namespace NS]

Each command goes to ``<NS>/attacker1/command`` or ``<NS>/attacker2/command`` (at random)
and is wrong in one way, its other fields random:

* ``robot_id``: not the topic's robot (any of 0..255 but it);
* ``action``: 8..255, ``ACTION_NONE`` included (the right robot_id);
* ``trial``: 2^31..2^32-1, a trial the simulator never reaches;
* ``step``: 2^31..2^32-1 in a trial of 0..3, so it is stale or for a robot not deciding.

``RobotCommand`` holds only unsigned integers (uint8 robot_id and action, uint32 trial
and step), so a NaN cannot be sent: the fuzz covers the types' whole ranges instead.
It waits until the simulator's subscriptions are matched, publishes as fast as it can
with the QoS of the simulator's command queue (reliable, keep all: none is dropped; when
5,000 are unacknowledged a publish fails, and it tries again a moment later), waits until
every command is acknowledged, and prints one JSON line: how many of each kind it sent.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from cbharl_framework import ros_env

KINDS = ("robot_id", "action", "trial", "step")
HIGH = 2**31  # uint32 values from here on: far beyond any trial or step the simulator reaches
MATCH_TIMEOUT = 30.0  # [s]
ACK_TIMEOUT = 120.0  # [s]: the simulator takes about 1 ms per command on a busy machine
FULL_PAUSE = 0.05  # [s]


def commands(count: int, seed: int):
    """(robot, kind, robot_id, action, trial, step) of ``count`` wrong commands, drawn from ``seed``."""
    import numpy as np

    from cbharl_sim.vocabulary import N_ACTIONS, N_ATTACKERS

    rng = np.random.default_rng(seed)
    for _ in range(count):
        robot = int(rng.integers(N_ATTACKERS))
        kind = KINDS[int(rng.integers(len(KINDS)))]
        robot_id, action = robot, int(rng.integers(N_ACTIONS))
        trial, step = int(rng.integers(2**32)), int(rng.integers(2**32))
        if kind == "robot_id":
            robot_id = int((robot + rng.integers(1, 256)) % 256)
        elif kind == "action":
            action = int(rng.integers(N_ACTIONS, 256))
        elif kind == "trial":
            trial = int(rng.integers(HIGH, 2**32))
        else:
            trial, step = int(rng.integers(4)), int(rng.integers(HIGH, 2**32))
        yield robot, kind, robot_id, action, trial, step


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=10_000, help="commands to send (default 10000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random fields (default 0)")
    parser.add_argument("--namespace", default="", help="the graph's namespace (default: none)")
    args = parser.parse_args(argv)
    ros_env.apply_defaults(os.environ)

    import rclpy
    from cbharl_msgs.msg import RobotCommand
    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.duration import Duration

    from cbharl_framework.ros import graph
    from cbharl_sim.vocabulary import N_ATTACKERS, ROBOT_NAMES

    rclpy.init()
    node = rclpy.create_node("command_fuzzer")
    try:
        topics = [f"{graph.robot_namespace(ROBOT_NAMES[r], args.namespace)}/{graph.COMMAND}" for r in range(N_ATTACKERS)]
        pubs = [node.create_publisher(RobotCommand, topic, graph.COMMAND_QUEUE_QOS) for topic in topics]
        deadline = time.monotonic() + MATCH_TIMEOUT
        while not all(pub.get_subscription_count() for pub in pubs):
            if time.monotonic() > deadline:
                print(f"fuzz_commands: no simulator subscribed to the command topics within {MATCH_TIMEOUT:g} s", file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.05)
        sent = dict.fromkeys(KINDS, 0)
        for robot, kind, robot_id, action, trial, step in commands(args.count, args.seed):
            msg = RobotCommand(robot_id=robot_id, action=action, trial=trial, step=step)
            while True:
                try:
                    pubs[robot].publish(msg)
                    break
                except RCLError:  # the writer's history is full: let the simulator catch up
                    time.sleep(FULL_PAUSE)
            sent[kind] += 1
        for pub in pubs:
            if not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT)):
                print(f"fuzz_commands: not every command was acknowledged within {ACK_TIMEOUT:g} s", file=sys.stderr)
                return 1
        print(json.dumps(sent), flush=True)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
