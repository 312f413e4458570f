"""Benchmark of the experiment engine: the whole experiment's wall time and its simulation rate.

    python tools/bench_experiment.py [--preset paper|small] [--workers N] [--keep DIR] [--profile]

Runs :func:`cbharl_agents.experiment.run_experiment` (default: the paper
preset, everything the experiment does, files written to a temporary directory
unless ``--keep``), then prints:

* the wall time (whole run, and the sessions alone) and the CPU seconds of each job;
* ticks and decisions per trial, per algorithm and phase, and for the baselines;
* env-steps per second: field ticks of the whole run / the sessions' wall time, and per CPU second;
* a bare numpy batch Q-update loop of the same batch size (the widest batch,
  ``sessions`` fields) and table shape (``N_STATES x N_ACTIONS`` per field),
  measured in the same run: ``q[b, s, a] += alpha * (r + gamma * max q[b, s'] - q[b, s, a])``
  for every field, one numpy call per step; updates/s of that loop, and the
  experiment's env-steps/s as a fraction of it.

``--profile`` instead runs one in-process job of every algorithm under cProfile
(``--sessions``, ``--trials``: default 25 x 100) and prints where the time goes,
grouped: rules kernel (the compiled loop), resets, random-draw refills, case
tracker and retrieval, learners in Python, the engine's own Python.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import pathlib
import pstats
import sys
import tempfile
import time

REPO = pathlib.Path(__file__).resolve().parents[1]
for package in ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents"):  # fall back to the source tree
    sys.path.append(str(REPO / "src" / package))

import numpy as np  # noqa: E402

from cbharl_agents import encoder  # noqa: E402
from cbharl_agents import experiment as ex  # noqa: E402
from cbharl_sim.vocabulary import N_ACTIONS  # noqa: E402


def bare_q_loop(batch: int, seconds: float = 2.0, seed: int = 0) -> float:
    """Updates per second of a bare numpy batch Q-update loop (``batch`` tables of N_STATES x N_ACTIONS)."""
    rng = np.random.default_rng(seed)
    q = rng.random((batch, encoder.N_STATES, N_ACTIONS))
    rows = np.arange(batch)
    k = 4096
    s, s2 = rng.integers(0, encoder.N_STATES, (2, k, batch))
    a = rng.integers(0, N_ACTIONS, (k, batch))
    r = rng.choice([-100.0, 0.0, 100.0], (k, batch))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for i in range(k):
            q[rows, s[i], a[i]] += 0.9 * (r[i] + 0.9 * q[rows, s2[i]].max(axis=1) - q[rows, s[i], a[i]])
        steps += k
    return steps * batch / (time.perf_counter() - start)


#: Where play_phases spends its time: entry points that do not call each other, by cumulative time.
ENTRY_POINTS = (
    ("rules kernel + compiled decisions (engine._run)", "engine.py", "_run"),
    ("resets (SoccerBatch.reset: start poses)", "soccer.py", "reset"),
    ("field-noise draws (SoccerBatch._refill)", "soccer.py", "_refill"),
    ("exploration draws (QTables._refill)", "learner.py", "_refill"),
    ("case tracker + retrieval (TeamCaseTracker.suggest)", "tracker.py", "suggest"),
    ("terminal updates (LearningTeam.end_trial)", "teams.py", "end_trial"),
)


def profile(sessions: int, trials: int) -> None:
    config = ex.ExperimentConfig(sessions=sessions, trials=trials, evaluation_trials=max(1, trials // 10))
    groups = (("q", "haql"), ("cbhaql",))  # one case base per batch: the wrong one's job costs what cbhaql's does
    for algorithms in groups:  # load the compiled code
        ex.run_learning(dataclasses.replace(config, sessions=2, trials=2, evaluation_trials=1), [0, 1], algorithms)
    for algorithms in groups:
        pr = cProfile.Profile()
        start = time.perf_counter()
        pr.enable()
        ex.run_learning(config, range(sessions), algorithms)
        pr.disable()
        wall = time.perf_counter() - start
        stats = pstats.Stats(pr).stats
        cumulative = {}
        for (file, _, name), (_, _, _, cumtime, _) in stats.items():
            for label, suffix, function in ENTRY_POINTS:
                if file.endswith(suffix) and name == function:
                    cumulative[label] = cumulative.get(label, 0.0) + cumtime
        total = next(cum for (file, _, name), (_, _, _, cum, _) in stats.items() if name == "play_phases")
        cumulative["the engine's own Python (play_phases, the rest)"] = total - sum(cumulative.values())
        trials_played = sessions * len(algorithms) * (trials + len(ex.READINGS) * config.evaluation_trials)
        print(f"\n{'+'.join(algorithms)}: {sessions} sessions x {trials + len(ex.READINGS) * config.evaluation_trials} trials "
              f"({trials_played} trials), {wall:.1f} s under cProfile (which inflates Python-heavy parts)")  # fmt: skip
        for label, t in sorted(cumulative.items(), key=lambda kv: -kv[1]):
            print(f"  {label:<52} {t:7.2f} s  {100 * t / total:5.1f}%")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(ex.PRESETS), default="paper")
    parser.add_argument("--workers", type=int, default=0, help="0: one per CPU")
    parser.add_argument("--keep", help="write the experiment's files under this directory instead of a temporary one")
    parser.add_argument("--profile", action="store_true", help="profile one job per algorithm group instead")
    parser.add_argument("--sessions", type=int, default=25, help="--profile: sessions")
    parser.add_argument("--trials", type=int, default=100, help="--profile: training trials")
    args = parser.parse_args(argv)
    if args.profile:
        profile(args.sessions, args.trials)
        return 0
    config = dataclasses.replace(ex.PRESETS[args.preset], workers=args.workers)
    with tempfile.TemporaryDirectory() as tmp:
        result = ex.run_experiment(config, name=f"bench-{args.preset}", results_dir=args.keep or tmp, progress=False)
    raw = result["raw"]
    print(f"experiment {args.preset!r}: {config.sessions} sessions x {config.trials} trials, {result['workers']} workers")
    print(f"wall time: {result['wall_seconds']:.1f} s in all: sessions {raw['seconds']:.1f} s (worker start-up "
          f"included), then statistics, figures and files {result['wall_seconds'] - raw['seconds']:.1f} s")  # fmt: skip
    cpu = 0.0
    for job in raw["jobs"]:
        cpu += job["cpu_seconds"]
        print(f"  job {'+'.join(job['algorithms']):<16} {job['sessions']:>3} sessions: {job['seconds']:6.1f} s wall, "
              f"{job['cpu_seconds']:6.1f} s CPU (worker {job['pid']})")  # fmt: skip
    print(f"  CPU seconds of all jobs: {cpu:.1f}")
    print(f"\n{'':<22}{'trials':>8}{'ticks/trial':>13}{'decisions/trial':>17}")
    ticks = 0
    rows = [(f"{a} {phase}", rec) for a, phases in raw["learning"].items() for phase, rec in phases.items()]
    rows += [(b, rec) for b, rec in raw["baselines"].items()]
    for label, rec in rows:
        played = rec["ticks"] >= 0
        ticks += int(rec["ticks"][played].sum())
        print(f"  {label:<20}{int(played.sum()):>8}{rec['ticks'][played].mean():>13.0f}{rec['decisions'][played].mean():>17.1f}")
    rate = ticks / raw["seconds"]
    bare = bare_q_loop(config.sessions)
    print(f"\nfield ticks: {ticks:,}; env-steps/s: {rate:,.0f} (wall), {ticks / cpu:,.0f} per CPU second")
    print(f"bare numpy batch Q-update loop, {config.sessions} tables of {encoder.N_STATES} x {N_ACTIONS}: "
          f"{bare:,.0f} updates/s (one core)")  # fmt: skip
    print(f"env-steps/s as a fraction of it: {rate / bare:.2f} (wall, {result['workers']} workers), "
          f"{ticks / cpu / bare:.2f} per CPU second")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
