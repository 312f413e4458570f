"""Benchmark of realtime mode: the tick period of the whole graph, as a subscriber receives it.

    tools/wsrun .venv/bin/python tools/bench_realtime.py [--rates 20,200] [--seconds 60]
        [--executor single] [--compose] [--receiver single|events] [--algorithm cbhaql]

For each rate, the launcher starts the whole graph in realtime mode (simulator,
retrieval service, two learners; with ``--compose`` all in one process), and this process records the arrival time of
every ``/field_state`` (one per tick in realtime) for ``--seconds``, after a
3 s settling time. Printed per rate: the interval between states, p50 / p99 /
max, its jitter (|interval - period|) p50 / p99 / max, and the simulator's own
own timing from ``/diagnostics``: its tick timer's interval p50 / p99 / max
and jitter p99 over its last ``TIMING_WINDOW`` seconds, and its late ticks since
it started. The arrival times add the transport and this process's executor to
the simulator's own timing; ``--receiver`` picks this process's executor.

Target (issue 14): p99 jitter <= 2 ms at 20 Hz.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from process_groups import stop_groups  # noqa: E402  (the tests' stopper of a process group)

TARGET_JITTER_P99 = 0.002  # [s] at 20 Hz
SETTLE = 3.0  # [s] after the first state: start-up and the first trial's reset are not timed


def measure(rate: float, seconds: float, executor: str, algorithm: str, extra: tuple[str, ...] = (),
            receiver: str = "single") -> dict:  # fmt: skip
    import rclpy

    from cbharl_framework.ros.run import make_executor
    from diagnostic_msgs.msg import DiagnosticArray

    from cbharl_msgs.msg import FieldState
    from cbharl_framework.ros import graph

    arrivals: list[float] = []
    timing: dict[str, str] = {}

    def on_state(_msg) -> None:
        arrivals.append(time.monotonic())

    def on_diagnostics(msg) -> None:
        for status in msg.status:
            if status.name.endswith("tick timing"):
                timing.update({kv.key: kv.value for kv in status.values})

    with tempfile.TemporaryDirectory() as out:
        argv = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--mode", "realtime", "--rate-hz", str(rate),
                "--trials", "10000000", "--algorithm", algorithm, *extra, "--executor", executor, "--quiet", "--no-progress",
                "--out", out]  # fmt: skip
        launcher = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                    start_new_session=True)  # fmt: skip
        node = rclpy.create_node("bench_realtime")
        spinner = make_executor(receiver)  # this process's executor: part of what the arrival times measure
        spinner.add_node(node)
        try:
            node.create_subscription(FieldState, graph.FIELD_STATE, on_state, graph.FIELD_STATE_QOS)
            node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, on_diagnostics, graph.DIAGNOSTICS_QOS)
            deadline = time.monotonic() + 120.0
            while not arrivals:
                if time.monotonic() > deadline or launcher.poll() is not None:
                    raise SystemExit(f"bench_realtime: no /field_state within 120 s at {rate:g} Hz (launcher: {launcher.poll()})")
                spinner.spin_once(timeout_sec=0.1)
            settle_end = time.monotonic() + SETTLE
            while time.monotonic() < settle_end:
                spinner.spin_once(timeout_sec=0.1)
            first = len(arrivals)
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                spinner.spin_once(timeout_sec=0.1)
            timed = np.asarray(arrivals[first:])
            timing_at_end = dict(timing)
        finally:
            spinner.shutdown()
            node.destroy_node()
            stop_groups([launcher], signal.SIGINT, 60.0)
    intervals = np.diff(timed)
    return {"rate": rate, "intervals": intervals, "jitter": np.abs(intervals - 1.0 / rate), "timing": timing_at_end}


def ms(values: np.ndarray) -> str:
    p50, p99 = np.percentile(values, [50, 99])
    return f"p50 {1e3 * p50:6.2f}  p99 {1e3 * p99:6.2f}  max {1e3 * values.max():7.2f} ms"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", default="20,200", help="tick rates [Hz], comma-separated")
    parser.add_argument("--seconds", type=float, default=60.0, help="time each rate for this long [s]")
    parser.add_argument("--executor", choices=("single", "events"), default="single", help="the nodes' executor")
    parser.add_argument("--compose", action="store_true", help="every node in one process (the launcher's --compose)")
    parser.add_argument("--receiver", choices=("single", "events"), default="single",
                        help="the executor of this process, the subscriber whose arrival times are measured")  # fmt: skip
    parser.add_argument("--algorithm", default="cbhaql", help="the learners' algorithm")
    args = parser.parse_args()
    import rclpy

    from cbharl_sim.ros.simulator_node import TIMING_WINDOW
    from cbharl_framework.ros_env import apply_defaults

    apply_defaults(os.environ)  # LOCALHOST discovery unless the user set it (the launcher's children inherit it)
    rclpy.init()
    try:
        load = os.getloadavg()[0]
        print(f"realtime graph ({args.algorithm}, executor {args.executor}{', every node in one process' if args.compose else ''}), "
              f"received on the {args.receiver} executor, {args.seconds:g} s per rate, "
              f"load average {load:.1f} at the start")  # fmt: skip
        for rate in (float(r) for r in args.rates.split(",")):
            result = measure(rate, args.seconds, args.executor, args.algorithm, ("--compose",) if args.compose else (),
                             args.receiver)  # fmt: skip
            intervals, timing = result["intervals"], result["timing"]
            print(f"\n{rate:g} Hz (period {1e3 / rate:.2f} ms): {len(intervals) + 1} states received in {intervals.sum():.1f} s")
            print(f"  interval  {ms(intervals)}")
            print(f"  jitter    {ms(result['jitter'])}")
            keys = ("interval_p50", "interval_p99", "interval_max", "jitter_p99")
            own = {key: 1e3 * float(timing.get(f"recent_{key}", "nan")) for key in keys}
            print(f"  the simulator's own tick timer, its last {TIMING_WINDOW:g} s: interval p50 {own['interval_p50']:6.2f}  "
                  f"p99 {own['interval_p99']:6.2f}  max {own['interval_max']:7.2f} ms; jitter p99 {own['jitter_p99']:.2f} ms; "
                  f"{timing.get('late_ticks')} of {timing.get('tick_intervals')} ticks since start later than 2 periods")  # fmt: skip
            if rate == 20.0:
                for where, p99 in (("received", 1e3 * float(np.percentile(result["jitter"], 99))), ("simulator", own["jitter_p99"])):
                    verdict = "met" if p99 <= 1e3 * TARGET_JITTER_P99 else "NOT met"
                    print(f"  target p99 jitter <= {1e3 * TARGET_JITTER_P99:g} ms at 20 Hz ({where}): {verdict} ({p99:.2f} ms)")
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
