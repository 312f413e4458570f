"""``make run`` until the learners exist: the simulator and two scripted attackers.

Starts the simulator node (lockstep) and one scripted attacker node per robot as
separate processes, prints each trial's outcome as it arrives on
``/trial_result``, and writes the GIF of the first trial it saw from the start, drawn
from the states the graph published. Stops the processes with Ctrl-C's signal when done.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import time

import rclpy
from cbharl_msgs.msg import FieldState, TrialResult

from cbharl_sim import ros_env
from cbharl_sim.render import save_gif, snapshot_from_message
from cbharl_sim.ros import graph
from cbharl_sim.ros.inspect import message_to_data
from cbharl_sim.vocabulary import ROBOT_NAMES, Outcome


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5, help="trials to play (default 5)")
    parser.add_argument("--seed", type=int, default=1, help="run seed of the simulator (default 1)")
    parser.add_argument("--out", default="results/demo", help="folder for the GIF (default results/demo)")
    args = parser.parse_args(argv)
    ros_env.apply_defaults(os.environ)
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    rclpy.init()
    node = rclpy.create_node("demo")
    recorded: list = []  # the states of the first trial seen from its start
    results: list[TrialResult] = []

    def on_state(msg: FieldState) -> None:
        # Kept raw: converting here would be slower than the lockstep simulator publishes.
        if not recorded and msg.step == 0 or recorded and msg.trial == recorded[0].trial:
            recorded.append(msg)

    def on_result(msg: TrialResult) -> None:
        results.append(msg)
        print(f"trial {msg.trial}: {Outcome(msg.outcome).name.lower():8s} after {msg.duration:5.1f} s of play, "
              f"{sum(msg.decisions)} decisions", flush=True)  # fmt: skip

    node.create_subscription(FieldState, graph.FIELD_STATE, on_state, graph.FIELD_STATE_QOS)
    node.create_subscription(TrialResult, graph.TRIAL_RESULT, on_result, graph.TRIAL_RESULT_QOS)

    def start(module: str, *ros_args: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", module, "--ros-args", *ros_args], start_new_session=True)

    procs = [
        start("cbharl_sim.ros.simulator_node", "-p", "mode:=lockstep", "-p", f"seed:={args.seed}",
              "-p", f"max_trials:={args.trials}", "-p", "publish_every_tick:=true")
    ]  # fmt: skip
    try:
        # In lockstep nothing moves until the attackers answer: start them once we hear the simulator.
        deadline = time.monotonic() + 60
        while node.count_publishers(graph.TRIAL_RESULT) == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        procs += [start("cbharl_sim.ros.scripted_attacker_node", "-r", f"__ns:=/{name}") for name in ROBOT_NAMES[:2]]
        deadline = time.monotonic() + 60 + 10 * args.trials
        while len(results) < args.trials:
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                print("demo: the graph stopped before the trials were played", file=sys.stderr)
                return 1
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in procs:
            proc.wait(timeout=10)
        node.destroy_node()
        rclpy.try_shutdown()
    gif = out / f"trial{recorded[0].trial}.gif"
    save_gif(str(gif), [snapshot_from_message(message_to_data(msg)) for msg in recorded], every=2)
    print(f"wrote {gif} ({len(recorded)} states of trial {recorded[0].trial})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
