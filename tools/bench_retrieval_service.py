"""Benchmark of the retrieval service: round trip of /retrieve_case from another process.

    tools/wsrun .venv/bin/python tools/bench_retrieval_service.py [--calls N]

Starts the retrieval node (the real case file) as its own process, asks it N times
(sequentially, one call in flight, as a learner does) with states of real trials
(scripted play, seed 2009, both attackers asking in turn), and prints the round
trip p50/p99 beside: the same calls to a RetrieveCase server that answers at once without work
(``tests/helpers/field_server.py``: rclpy's service cost for these messages), a bare
rclpy round trip (std_msgs/Float64 ping-pong between two processes), all measured in
the same run, and the service's own work on the same states in-process
(observation_from_msg + the tracker).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_graph import bare_round_trips, child, stop, summary  # noqa: E402

from cbharl_framework import ros_env  # noqa: E402

ros_env.apply_defaults(os.environ)

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from cbharl_msgs.srv import RetrieveCase  # noqa: E402

from cbharl_cbr.casebase import load_case_base  # noqa: E402
from cbharl_cbr.retrieval import RetrievalConfig, Retriever  # noqa: E402
from cbharl_cbr.tracker import TeamCaseTracker  # noqa: E402
from cbharl_sim.config import SimConfig  # noqa: E402
from cbharl_framework.ros import graph  # noqa: E402
from cbharl_sim.ros.convert import field_state_msg, observation_from_msg, time_msg  # noqa: E402
from cbharl_sim.scripted import scripted_actions  # noqa: E402
from cbharl_sim.soccer import SoccerBatch  # noqa: E402

SEED = 2009
ECHO_SERVER = Path(__file__).resolve().parents[1] / "tests" / "helpers" / "field_server.py"


def decision_states(n: int) -> list:
    """FieldState messages of the first ``n`` decisions of scripted trials (seed 2009)."""
    batch = SoccerBatch(SimConfig(), SEED, [0])
    batch.reset()
    s = batch.s
    states = []
    while len(states) < n:
        if s.done[0]:
            batch.reset()
            continue
        if s.must_decide[0].any():
            states.append(field_state_msg(s, 0, batch.config.dt, time_msg(s.step[0] * batch.config.dt)))
        batch.step(np.where(s.must_decide, scripted_actions(s.ball, s.holder, s.attack_direction), -1))
    return states


def in_process(states: list) -> np.ndarray:
    tracker = TeamCaseTracker(Retriever(load_case_base(), RetrievalConfig()), 1)
    times = []
    for i, msg in enumerate(states):
        start = time.perf_counter()
        obs = observation_from_msg(msg)
        mask = np.zeros((1, 2), dtype=bool)
        mask[0, i % 2] = True
        tracker.suggest(obs, mask)
        tracker.active_case(0)
        times.append(time.perf_counter() - start)
    return np.array(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=3000)
    args = parser.parse_args()
    states = decision_states(args.calls)
    rclpy.init()
    node = rclpy.create_node("bench_retrieval_client")
    service, found = measure(node, [sys.executable, "-m", "cbharl_cbr.ros.retrieval_node"], states)
    # The same calls to a server that answers at once (tests/helpers/field_server.py): rclpy's service cost alone.
    echo, _ = measure(node, [sys.executable, str(ECHO_SERVER), "--lifetime", "120"], states)
    bare = bare_round_trips(node, args.calls)
    node.destroy_node()
    rclpy.try_shutdown()
    work = in_process(states)
    print(f"retrieval service round trip ({args.calls} calls, {found} answered from a case; load average {os.getloadavg()[0]:.2f}):")
    print(f"  /retrieve_case            {summary(service)}")
    print(f"  an echo RetrieveCase      {summary(echo)}   (same requests, answered without work)")
    print(f"  bare rclpy round trip     {summary(bare)}   (std_msgs/Float64 ping-pong, two processes)")
    print(f"  the service's work alone  {summary(work)}   (observation_from_msg + tracker, in-process)")
    return 0


def measure(node, argv: list[str], states: list) -> tuple[np.ndarray, int]:
    """Sequential calls of RetrieveCase with ``states`` to the server process ``argv``: seconds each, answers found."""
    server = child(argv)
    try:
        client = node.create_client(RetrieveCase, graph.RETRIEVE_CASE)
        if not client.wait_for_service(timeout_sec=30):
            print("the service did not come up:\n" + server.stdout.read1().decode(errors="replace"), file=sys.stderr)
            raise SystemExit(1)

        def call(msg, robot: int):
            future = client.call_async(RetrieveCase.Request(state=msg, robot_id=robot))
            deadline = time.perf_counter() + 5.0
            while not future.done() and time.perf_counter() < deadline:
                rclpy.spin_once(node, timeout_sec=0.5)
            return future

        for msg in states[:50]:  # warm-up (matching, first retrievals)
            call(msg, 0)
        times, found = [], 0
        for i, msg in enumerate(states):
            start = time.perf_counter()
            future = call(msg, i % 2)
            times.append(time.perf_counter() - start)
            if future.result() is None:
                alive = "running" if server.poll() is None else f"exited with code {server.returncode}"
                print(f"call {i} got no answer within 5 s (the service is {alive})", file=sys.stderr)
                if server.poll() is not None:
                    print(server.stdout.read().decode(errors="replace")[-3000:], file=sys.stderr)
                raise SystemExit(1)
            found += future.result().found
        node.destroy_client(client)
        return np.array(times), found
    finally:
        stop(server)


if __name__ == "__main__":
    sys.exit(main())
