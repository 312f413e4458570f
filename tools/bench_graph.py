"""Benchmark of the lockstep graph with CB-HAQL: decisions per second, beside a bare rclpy round trip.

    tools/wsrun .venv/bin/python tools/bench_graph.py [--trials N] [--seed S] [--round-trips R]
        [--executors single,events,composed:single,composed:events] [--idle-seconds 10]

1. A bare rclpy round trip, measured in this run: std_msgs/Float64 ping-pong between
   this process and an echo process (``python tools/bench_graph.py pong``), reliable,
   sequential: the ceiling of anything that waits on one message round trip per step.
2. The whole graph through the launcher (simulator, retrieval service, two learners,
   lockstep, CB-HAQL, N trials). A decision is one command published; the rate is
   counted from the first trial's result to the last (the start-up excluded).
3. Where the time goes, per *decision tick* (a tick at which one or both robots
   decide; the graph waits for all of them): the lockstep graph plays exactly the
   in-process trajectory, so the same trials replayed in-process give the number of
   decision ticks and the pure compute of each part. Printed: the wall time of a
   decision tick in the graph; the learners' mean state -> command time (their
   LearningStats) and within it the wait for the team's case suggestion; the rest (command ->
   next deciding state: the simulator's ticks, publishing and the transport); and,
   beside each, the compute the same work takes in-process.
4. 2 and 3 for each graph of ``--executors``: a process per node with each executor (the
   nodes' ``executor`` setting), and ``composed:EXECUTOR``, every node in one process
   (the launcher's ``--compose``); and each node's idle CPU there: the four nodes
   started on their own, or in one container (simulator in lockstep, paused through
   ``/simulator/pause``; retrieval; two CB-HAQL learners), then utime + stime of each
   process from ``/proc/<pid>/stat`` over ``--idle-seconds``, in % of one core.

Targets (issue): >= 1,000 decisions/s and >= 25% of the bare round-trip rate.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_RATE = 1000.0
TARGET_SHARE = 0.25
PING, PONG = "/bench_ping", "/bench_pong"


# ------------------------------------------------------------------ the bare round trip
def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


def child(argv: list[str], **kwargs) -> subprocess.Popen:
    """A benchmark child process in its own session."""
    return subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, **kwargs)  # fmt: skip


def stop(proc: subprocess.Popen) -> None:
    """SIGINT, then SIGKILL after 5 s: no benchmark child outlives its benchmark."""
    for sig in (signal.SIGINT, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            continue
    if proc.stdout:
        proc.stdout.close()


def bare_round_trips(node, n: int) -> np.ndarray:
    """``n`` sequential std_msgs/Float64 round trips to an echo process [s each]; ``node`` is an rclpy node."""
    import rclpy
    from std_msgs.msg import Float64

    received: list[float] = []
    pub = node.create_publisher(Float64, PING, _qos())
    sub = node.create_subscription(Float64, PONG, lambda m: received.append(time.perf_counter()), _qos())
    echo = child([sys.executable, os.path.abspath(__file__), "pong"])
    try:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 or sub.get_publisher_count() == 0:
            if time.monotonic() > deadline or echo.poll() is not None:
                raise RuntimeError("the echo process did not come up")
            rclpy.spin_once(node, timeout_sec=0.05)
        warm = 200
        times = []
        for i in range(n + warm):
            before = len(received)
            start = time.perf_counter()
            pub.publish(Float64(data=float(i)))
            while len(received) == before:
                rclpy.spin_once(node, timeout_sec=1.0)
                if time.perf_counter() - start > 5.0:
                    raise RuntimeError("a round trip took more than 5 s")
            if i >= warm:
                times.append(received[-1] - start)
        return np.array(times)
    finally:
        stop(echo)
        node.destroy_publisher(pub)
        node.destroy_subscription(sub)


def pong() -> None:
    """The echo process."""
    import rclpy
    from std_msgs.msg import Float64

    from cbharl_framework.ros.run import run_node

    def make_node():
        node = rclpy.create_node("bench_pong")
        pub = node.create_publisher(Float64, PONG, _qos())
        node.create_subscription(Float64, PING, pub.publish, _qos())
        return node

    run_node("bench_pong", make_node)


def summary(seconds: np.ndarray) -> str:
    us = seconds * 1e6
    return f"{len(us) / seconds.sum():7.0f}/s  p50 {np.median(us):5.0f} us  p99 {np.percentile(us, 99):5.0f} us"


# ------------------------------------------------------------------ the in-process replay
def replay(seed: int, trials: int) -> dict:
    """The same trials in-process: decision ticks, ticks, and the compute of each part."""
    from cbharl_agents import teams
    from cbharl_cbr.casebase import load_case_base
    from cbharl_cbr.retrieval import RetrievalConfig, Retriever
    from cbharl_sim.config import SimConfig
    from cbharl_sim.ros.convert import field_state_msg, observation_from_msg, time_msg
    from cbharl_sim.soccer import SoccerBatch

    team = teams.make_team("cbhaql", seed, [0], retriever=Retriever(load_case_base(), RetrievalConfig()))
    batch = SoccerBatch(SimConfig(), seed, [0])
    counts = {"decision_ticks": 0, "decisions": 0, "ticks": 0, "act": 0.0, "step": 0.0}
    act, step = team.act, batch.step_until_decision
    states = []

    def timed_act(obs, deciding):
        start = time.perf_counter()
        out = act(obs, deciding)
        counts["act"] += time.perf_counter() - start
        counts["decision_ticks"] += 1
        counts["decisions"] += int(deciding.sum())
        if len(states) < 500:
            states.append(field_state_msg(batch.s, 0, 0.05, time_msg(0.0)))
        return out

    def timed_step(actions=None, max_ticks=1):
        start = time.perf_counter()
        ticks = step(actions, max_ticks)
        counts["step"] += time.perf_counter() - start
        counts["ticks"] += ticks
        return ticks

    team.act, batch.step_until_decision = timed_act, timed_step
    teams.play(batch, team, trials)
    # Message work per decision tick: building the state (simulator), reading it back (learner, service).
    start = time.perf_counter()
    for msg in states:
        field_state_msg(batch.s, 0, 0.05, time_msg(0.0))
    counts["build_msg"] = (time.perf_counter() - start) / len(states)
    start = time.perf_counter()
    for msg in states:
        observation_from_msg(msg)
    counts["read_msg"] = (time.perf_counter() - start) / len(states)
    return counts


# ------------------------------------------------------------------ idle CPU
IDLE_NODES = (
    ("simulator", "cbharl_sim.ros.simulator_node", [], "simulator: lockstep"),
    ("retrieval", "cbharl_cbr.ros.retrieval_node", [], "retrieval: "),
    ("learner_attacker1", "cbharl_agents.ros.learner_node", ["-r", "__ns:=/attacker1"], "learner attacker1:"),
    ("learner_attacker2", "cbharl_agents.ros.learner_node", ["-r", "__ns:=/attacker2"], "learner attacker2:"),
)


def cpu_seconds(pid: int) -> float:
    """utime + stime of process ``pid`` [s] (/proc/<pid>/stat, fields 14 and 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle_cpu(executor: str, seconds: float, folder: Path, compose: bool = False) -> dict[str, float]:
    """Each node's CPU while the graph is up and idle (simulator paused), in % of one core, with ``executor``;
    with ``compose``, the one container process's."""
    import rclpy
    from std_srvs.srv import Trigger

    procs, logs, argvs = {}, {}, {}
    try:
        for name, module, ros_args, _ in IDLE_NODES:
            params = ["-p", f"executor:={executor}"] + ([] if name == "retrieval" else ["-p", "mode:=lockstep"])
            params += ["-p", "algorithm:=cbhaql"] if "learner" in name else []
            argvs[name] = [module, "--ros-args", *ros_args, *params]
        if compose:
            argvs = {"container": ["cbharl_framework.ros.container"] + [w for argv in argvs.values() for w in ("--node", *argv)]}
        for name, argv in argvs.items():
            logs[name] = folder / f"idle-{executor}-{name}.log"
            with logs[name].open("w") as log:
                procs[name] = subprocess.Popen([sys.executable, "-m", *argv], stdin=subprocess.DEVNULL, stdout=log,
                                               stderr=subprocess.STDOUT, start_new_session=True)  # fmt: skip
        deadline = time.monotonic() + 120
        for node_name, _, _, ready in IDLE_NODES:
            name = "container" if compose else node_name
            while ready not in logs[name].read_text():
                if time.monotonic() > deadline or procs[name].poll() is not None:
                    raise RuntimeError(f"{name} did not start:\n{logs[name].read_text()}")
                time.sleep(0.2)
        rclpy.init()
        node = rclpy.create_node("bench_graph_idle")
        client = node.create_client(Trigger, "/simulator/pause")
        if not client.wait_for_service(timeout_sec=30):
            raise RuntimeError("no /simulator/pause")
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=30)
        node.destroy_node()
        rclpy.try_shutdown()
        time.sleep(2.0)  # settle: the learners' and the simulator's start-up work is done
        for name, proc in procs.items():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with code {proc.returncode}:\n{logs[name].read_text()}")
        before = {name: cpu_seconds(p.pid) for name, p in procs.items()}
        start = time.monotonic()
        time.sleep(seconds)
        wall = time.monotonic() - start
        if any(proc.poll() is not None for proc in procs.values()):
            raise RuntimeError("a node exited while its idle CPU was measured: " + ", ".join(
                f"{name} (code {proc.returncode})" for name, proc in procs.items() if proc.poll() is not None))
        return {name: 100.0 * (cpu_seconds(p.pid) - before[name]) / wall for name, p in procs.items()}
    finally:
        for proc in procs.values():
            stop(proc)


# ------------------------------------------------------------------ the graph
def run_graph(seed: int, trials: int, out: Path, executor: str = "single", compose: bool = False) -> tuple[list[dict], float]:
    argv = [sys.executable, "-m", "cbharl_bringup.ros.launch", "--algorithm", "cbhaql", "--mode", "lockstep", "--trials",
            str(trials), "--seed", str(seed), "--out", str(out), "--quiet", "--executor", executor]  # fmt: skip
    argv += ["--compose"] if compose else []
    proc = child(argv, text=True)
    try:
        output, _ = proc.communicate(timeout=60 + 2.0 * trials)
    except subprocess.TimeoutExpired:
        stop(proc)
        raise RuntimeError("the graph did not finish in time") from None
    if proc.returncode != 0:
        raise RuntimeError(f"the launcher failed:\n{output}")
    rows = list(csv.DictReader((out / "trials.csv").open()))
    wall = json.loads((out / "run.json").read_text())["wall_time_s"]
    return rows, wall


def main() -> int:
    if sys.argv[1:] == ["pong"]:
        pong()
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--round-trips", type=int, default=3000)
    parser.add_argument("--executors", default="single,events,composed:single,composed:events",
                        help="the graphs to measure, comma-separated: the nodes' executor, composed:EXECUTOR for the "
                             "launcher's --compose (every node in one process)")  # fmt: skip
    parser.add_argument("--idle-seconds", type=float, default=10.0, help="idle CPU measured over this long (0: not measured)")
    args = parser.parse_args()
    executors = [e.strip() for e in args.executors.split(",") if e.strip()]

    from cbharl_framework import ros_env

    ros_env.apply_defaults(os.environ)
    import rclpy

    rclpy.init()
    node = rclpy.create_node("bench_graph")
    bare = bare_round_trips(node, args.round_trips)
    node.destroy_node()
    rclpy.try_shutdown()

    counts = replay(args.seed, args.trials)
    bare_rate = len(bare) / bare.sum()
    print(f"lockstep graph, CB-HAQL, seed {args.seed}, {args.trials} trials, executors {', '.join(executors)} "
          f"(load average at start {os.getloadavg()[0]:.2f}):")
    print(f"  bare rclpy round trip  {summary(bare)}   (std_msgs ping-pong, two processes, same run)")
    for setup in executors:
        compose, executor = setup.startswith("composed:"), setup.removeprefix("composed:")
        with tempfile.TemporaryDirectory(prefix="bench_graph_") as tmp:
            rows, _ = run_graph(args.seed, args.trials, Path(tmp) / "run", executor, compose)
            load = os.getloadavg()[0]
            idle = idle_cpu(executor, args.idle_seconds, Path(tmp), compose) if args.idle_seconds > 0 else {}
        print()
        report(setup, rows, counts, bare, bare_rate, load, idle, args.idle_seconds)
    return 0


def report(executor: str, rows: list[dict], counts: dict, bare: np.ndarray, bare_rate: float, load: float,
           idle: dict[str, float], idle_seconds: float) -> None:
    """The figures of one executor's graph run."""
    t0, t1 = float(rows[0]["wall_time"]), float(rows[-1]["wall_time"])
    steady = rows[1:]
    decisions = sum(int(r["decisions_attacker1"]) + int(r["decisions_attacker2"]) for r in steady)
    rate = decisions / (t1 - t0)
    first = replay_first_trial_share(rows, counts)
    decision_ticks = counts["decision_ticks"] * first
    tick_wall = (t1 - t0) / decision_ticks

    def mean(key: str) -> float:
        values = [float(r[f"{key}_{name}"]) for r in steady for name in ("attacker1", "attacker2") if r.get(f"{key}_{name}")]
        return float(np.mean(values)) / 1e3 if values else float("nan")

    learner, service = mean("decision_latency_ms"), mean("retrieval_latency_ms")
    per_tick = counts["decisions"] / counts["decision_ticks"]
    ticks_per_dt = counts["ticks"] / counts["decision_ticks"]
    where = "every node in one process (--compose), executor " + executor.removeprefix("composed:") if executor.startswith("composed:") \
        else f"a process per node, executor {executor}"
    print(f"{where} (load average after the graph run {load:.2f}):")
    print(f"  decisions/s            {rate:7.0f}   ({decisions} commands in {t1 - t0:.1f} s, after the first trial)")
    print(f"  decisions / round trips  {rate / bare_rate:5.1%}   (targets: >= {TARGET_RATE:,.0f} decisions/s, "
          f">= {TARGET_SHARE:.0%} of the round-trip rate: {'met' if rate >= TARGET_RATE and rate >= TARGET_SHARE * bare_rate else 'not met'})")  # fmt: skip
    if idle:
        print(f"  idle CPU, % of a core  " + ", ".join(f"{name} {pct:.1f}" for name, pct in idle.items())
              + f"   (graph up, simulator paused, over {idle_seconds:g} s)")
    print(f"  where the time goes, per decision tick ({per_tick:.2f} decisions, {ticks_per_dt:.1f} simulator ticks each):")
    rows_out = [
        ("wall time of a decision tick in the graph", tick_wall, counts["act"] / counts["decision_ticks"]
         + counts["step"] / counts["decision_ticks"], "in-process: both robots decide + the ticks"),
        ("  learner: state in -> command out", learner, counts["act"] / counts["decisions"], "in-process: one robot's decision"),
        ("    of which waiting for the case suggestion", service, None, ""),
        ("  the rest: command -> next deciding state", tick_wall - learner, counts["step"] / counts["decision_ticks"]
         + counts["build_msg"], "in-process: the ticks + building the FieldState"),
        ("  reading a FieldState back (per node)", None, counts["read_msg"], "observation_from_msg"),
        ("  a bare round trip, for scale", float(np.median(bare)), None, "p50"),
    ]  # fmt: skip
    for label, graph_s, core_s, note in rows_out:
        g = f"{graph_s * 1e6:8.0f} us" if graph_s is not None else " " * 11
        c = f"{core_s * 1e6:7.0f} us  ({note})" if core_s is not None else (f"           ({note})" if note else "")
        print(f"    {label:44s} {g}   {c}")


def replay_first_trial_share(rows: list[dict], counts: dict) -> float:
    """The share of the replay's decisions that the measured interval (trials 2..N) holds."""
    total = sum(int(r["decisions_attacker1"]) + int(r["decisions_attacker2"]) for r in rows)
    steady = total - int(rows[0]["decisions_attacker1"]) - int(rows[0]["decisions_attacker2"])
    return steady / total if total else 1.0


if __name__ == "__main__":
    sys.exit(main())
