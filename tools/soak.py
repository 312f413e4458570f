"""Soak of the graph (``make soak``; CI does not run it): memory and tick timing over minutes, and 20 learner kills.

    tools/wsrun .venv/bin/python tools/soak.py [--minutes 10] [--kills 20] [--out results/soak]

1. **Realtime**: the whole CB-HAQL graph (simulator, retrieval service, two learners)
   through the launcher in realtime at 20 Hz for ``--minutes``, then Ctrl-C. Every
   ``SAMPLE_PERIOD`` the resident memory (VmRSS) of each node and of the launcher is
   read from /proc; the simulator's tick timing comes from its /diagnostics (the
   interval between consecutive ticks; late: more than 2 periods). Limits (issue):
   the RSS of every node grows by less than 10% after the first minute (its largest
   sample after the first minute against its sample at one minute), and no more
   than 0.1% of the ticks are late.
2. **Kills**: Q-learning in lockstep with ``--respawn`` and a checkpoint every trial;
   a learner (the two in turn) is SIGKILLed ``--kills`` times, each time once the
   previous one was back and two more trials were played. After each kill the
   killed learner's checkpoint on disk must load; at the end (Ctrl-C) every
   checkpoint must load and no temporary file may be left. Limit: 0 that do not.

It runs in its own ROS domain (``ROS_DOMAIN_ID``, random unless set), prints the
figures and writes them to ``<out>/soak.json``; exit code 1 if a limit is not met.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import secrets
import signal
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from launched import LaunchedGraph  # noqa: E402  (the tests' harness of a launcher run)

SAMPLE_PERIOD = 5.0  # [s]
WARM_UP = 60.0  # [s] RSS growth is counted from here
RSS_GROWTH_LIMIT = 0.10
LATE_TICK_LIMIT = 0.001
TRIALS_BETWEEN_KILLS = 2
STOP_TIMEOUT = 30.0  # [s] for the launcher to end after Ctrl-C
KILL_PHASE_TIMEOUT = 60.0  # [s] per kill: the respawn and two trials
NODES = ("simulator", "retrieval", "learner_attacker1", "learner_attacker2")


def rss_bytes(pid: int) -> int | None:
    try:
        for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def running(pid: int) -> bool:
    try:
        return pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


class Listener:
    """A ROS node of this tool: the simulator's tick timing (/diagnostics) and the trial results."""

    def __init__(self, name: str) -> None:
        import rclpy
        from cbharl_msgs.msg import TrialResult
        from diagnostic_msgs.msg import DiagnosticArray

        from cbharl_framework.ros import graph

        self._rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.results: list = []
        self.timing: list[tuple[float, dict]] = []  # (time, the simulator's "tick timing" values)
        self.node.create_subscription(TrialResult, graph.TRIAL_RESULT, self.results.append, graph.TRIAL_RESULT_QOS)
        self.node.create_subscription(DiagnosticArray, graph.DIAGNOSTICS, self._on_diagnostics, graph.DIAGNOSTICS_QOS)

    def _on_diagnostics(self, array) -> None:
        for status in array.status:
            if status.name.endswith("tick timing"):
                self.timing.append((time.monotonic(), {kv.key: kv.value for kv in status.values}))

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self._rclpy.spin_once(self.node, timeout_sec=min(0.1, max(0.0, deadline - time.monotonic())))

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.try_shutdown()


def realtime_soak(out: pathlib.Path, minutes: float, rate_hz: float) -> dict:
    listener = Listener("soak_realtime")
    launcher = LaunchedGraph(out, "--mode", "realtime", "--algorithm", "cbhaql", "--trials", "10000000", "--rate-hz", str(rate_hz),
                        "--checkpoint-every", "10", "--seed", "1")  # fmt: skip
    samples: dict[str, list[tuple[float, int]]] = {}
    try:
        started = time.monotonic()
        while time.monotonic() - started < 60.0 * minutes:
            listener.spin_for(SAMPLE_PERIOD)
            if launcher.proc.poll() is not None:
                raise RuntimeError(f"the launcher ended early (code {launcher.proc.returncode}):\n" + "".join(launcher.lines[-20:]))
            now = time.monotonic() - started
            nodes = {name: pids[-1] for name, pids in launcher.pids().items()} | {"launcher": launcher.proc.pid}
            for name, pid in nodes.items():
                rss = rss_bytes(pid)
                if rss is not None:
                    samples.setdefault(name, []).append((now, rss))
        code = launcher.interrupt(STOP_TIMEOUT)
        respawned = [name for name, pids in launcher.pids().items() if len(pids) > 1]
        left = [pid for pids in launcher.pids().values() for pid in pids if running(pid)]
    finally:
        launcher.end()
        listener.close()
    memory = {}
    for name, series in samples.items():
        at_warm_up = next((rss for t, rss in series if t >= WARM_UP), None)
        later = [rss for t, rss in series if t > WARM_UP]
        if at_warm_up is None or not later:
            continue
        memory[name] = {"rss_mb_at_1_min": round(at_warm_up / 2**20, 1), "rss_mb_max_after": round(max(later) / 2**20, 1),
                        "rss_mb_end": round(series[-1][1] / 2**20, 1), "growth": round(max(later) / at_warm_up - 1.0, 4)}  # fmt: skip
    if not listener.timing:
        raise RuntimeError("no tick timing came from the simulator's /diagnostics")
    last = listener.timing[-1][1]
    intervals, late = int(last["tick_intervals"]), int(last["late_ticks"])
    return {
        "minutes": minutes, "rate_hz": rate_hz, "trials": len(listener.results), "exit_code": code,
        "respawned": respawned, "processes_left": left, "memory": memory,
        "ticks": intervals, "late_ticks": late, "late_fraction": late / intervals if intervals else None,
        "longest_tick_interval_s": float(last["longest_tick_interval"]), "period_s": float(last["period"]),
        "ok": bool(code == 130 and not respawned and not left and intervals and late / intervals <= LATE_TICK_LIMIT
                   and set(NODES) <= set(memory)
                   and all(m["growth"] < RSS_GROWTH_LIMIT for name, m in memory.items() if name in NODES)),
    }  # fmt: skip


def kill_soak(out: pathlib.Path, kills: int) -> dict:
    from cbharl_agents import checkpoint
    from cbharl_agents.learner import LearnerConfig

    seed = 1

    def load(robot: int):
        path = out / "checkpoints" / f"attacker{robot + 1}.ckpt"
        return checkpoint.load(path, algorithm="q", seed=seed, session=0, robot=robot, config=LearnerConfig())

    listener = Listener("soak_kills")
    launcher = LaunchedGraph(out, "--mode", "lockstep", "--algorithm", "q", "--trials", "10000000", "--respawn",
                        "--max-respawns", str((kills + 1) // 2), "--checkpoint-every", "1", "--seed", str(seed))  # fmt: skip
    records, refused = [], []
    try:
        for k in range(kills):
            robot = k % 2
            name = f"learner_attacker{robot + 1}"
            wanted = (records[-1]["results"] if records else 0) + TRIALS_BETWEEN_KILLS
            deadline = time.monotonic() + KILL_PHASE_TIMEOUT
            while not (len(listener.results) >= wanted and len(launcher.pids().get(name, [])) == 1 + k // 2):
                if time.monotonic() > deadline or launcher.proc.poll() is not None:
                    raise RuntimeError(f"kill {k + 1}: the graph did not go on:\n" + "".join(launcher.lines[-20:]))
                listener.spin_for(0.02)
            pid = launcher.pids()[name][-1]
            os.kill(pid, signal.SIGKILL)
            while running(pid):
                time.sleep(0.005)
            try:
                on_disk = load(robot).trials
            except checkpoint.CheckpointError as err:
                on_disk = None
                refused.append(str(err))
            records.append({"robot": robot, "pid": pid, "results": len(listener.results), "checkpoint_trials": on_disk})
        listener.spin_for(2.0)
        code = launcher.interrupt(STOP_TIMEOUT)
    finally:
        launcher.end()
        listener.close()
    final = []
    for robot in (0, 1):
        try:
            final.append(load(robot).trials)
        except checkpoint.CheckpointError as err:
            refused.append(str(err))
    leftovers = [p.name for p in (out / "checkpoints").iterdir() if p.suffix != ".ckpt"]
    return {"kills": len(records), "trials": len(listener.results), "exit_code": code, "refused": refused,
            "leftover_files": leftovers, "final_checkpoint_trials": final, "records": records,
            "ok": bool(code == 130 and len(records) == kills and not refused and not leftovers)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="realtime soak length (default 10)")
    parser.add_argument("--rate-hz", type=float, default=20.0, help="realtime tick rate (default 20 = real speed)")
    parser.add_argument("--kills", type=int, default=20, help="learner kills of the second part (default 20; 0: skip)")
    parser.add_argument("--out", default="results/soak", help="output folder (default results/soak)")
    args = parser.parse_args(argv)
    if args.minutes < 2 * WARM_UP / 60.0:
        parser.error(f"--minutes must be at least {2 * WARM_UP / 60.0:g} (the first minute is the warm-up)")
    from cbharl_framework import ros_env
    from cbharl_framework.files import atomic_write_text

    ros_env.apply_defaults(os.environ)
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + secrets.randbelow(101)))  # apart from other runs on this machine
    out = pathlib.Path(args.out).resolve()
    print(f"soak: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, {args.minutes:g} min realtime, then {args.kills} kills; {out}",
          flush=True)  # fmt: skip
    report = {"realtime": realtime_soak(out / "realtime", args.minutes, args.rate_hz)}
    rt = report["realtime"]
    print(f"realtime: {rt['trials']} trials, exit code {rt['exit_code']}, respawned {rt['respawned'] or 'none'}, "
          f"processes left {rt['processes_left'] or 'none'}")  # fmt: skip
    for name, m in rt["memory"].items():
        print(f"  {name:18s} RSS {m['rss_mb_at_1_min']:7.1f} MB at 1 min, max after {m['rss_mb_max_after']:7.1f} MB, "
              f"end {m['rss_mb_end']:7.1f} MB: {100 * m['growth']:+5.1f}% (limit +{100 * RSS_GROWTH_LIMIT:g}% for nodes)")  # fmt: skip
    print(f"  ticks {rt['ticks']}, late (> 2 periods of {1e3 * rt['period_s']:g} ms) {rt['late_ticks']} = "
          f"{100 * (rt['late_fraction'] or 0):.3f}% (limit {100 * LATE_TICK_LIMIT:g}%), longest interval "
          f"{1e3 * rt['longest_tick_interval_s']:.1f} ms")  # fmt: skip
    if args.kills:
        report["kills"] = kill_soak(out / "kills", args.kills)
        kk = report["kills"]
        print(f"kills: {kk['kills']} learner SIGKILLs over {kk['trials']} trials, exit code {kk['exit_code']}; checkpoints "
              f"refused {len(kk['refused'])}, files left half-written {len(kk['leftover_files'])}; final checkpoints after "
              f"{kk['final_checkpoint_trials']} trials")  # fmt: skip
    ok = all(part["ok"] for part in report.values())
    report["ok"] = ok
    atomic_write_text(out / "soak.json", json.dumps(report, indent=2) + "\n")
    print("soak: " + ("every limit met" if ok else "A LIMIT WAS NOT MET") + f"; wrote {out / 'soak.json'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
