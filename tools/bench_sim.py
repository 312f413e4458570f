"""Benchmark of the soccer rules core: ticks per second, ticks and decisions per trial.

    python tools/bench_sim.py [--seconds S]

For B = 1 and B = 100 fields, under a random policy (uniform over the 8 actions,
seeded numpy Generator) and the scripted policy, steps the batch (finished fields
are reset at once) and prints one table: batch steps/s and field ticks/s (time
spent in SoccerBatch.step and reset only, not in the policy); and over the trials
that started within the first S seconds of stepping, each played to its end,
their number, mean ticks and mean decisions (commands given to the two
attackers) per trial, and the shares of goals and outs. (Counting the trials that
*ended* within a time window instead would favour short trials.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# Falls back to the source tree when cbharl_sim is not importable (no PYTHONPATH, no workspace).
sys.path.append(str(Path(__file__).resolve().parents[1] / "src" / "cbharl_framework"))
sys.path.append(str(Path(__file__).resolve().parents[1] / "src" / "cbharl_sim"))

import numpy as np  # noqa: E402

from cbharl_sim.config import SimConfig  # noqa: E402
from cbharl_sim.scripted import scripted_actions  # noqa: E402
from cbharl_sim.soccer import SoccerBatch  # noqa: E402
from cbharl_sim.vocabulary import N_ACTIONS, Outcome  # noqa: E402

RUN_SEED = 2009
POLICY_SEED = 7


def bench(n_fields: int, policy: str, seconds: float) -> dict:
    batch = SoccerBatch(SimConfig(), RUN_SEED, range(n_fields))
    s = batch.s
    rng = np.random.default_rng(POLICY_SEED)
    ticks, decisions, outcomes = [], [], []
    stepping = 0.0
    steps = 0
    start = time.perf_counter()
    batch.reset()
    stepping += time.perf_counter() - start
    counted = np.ones(n_fields, dtype=bool)  # the field's current trial started within the window
    while stepping < seconds or counted.any():
        if policy == "random":
            wanted = rng.integers(0, N_ACTIONS, (n_fields, 2))
        else:
            wanted = scripted_actions(s.ball, s.holder, s.attack_direction)
        commands = np.where(s.must_decide, wanted, -1)
        start = time.perf_counter()
        batch.step(commands)
        stepping += time.perf_counter() - start
        steps += 1
        done = np.flatnonzero(s.done)
        if len(done):
            # A finished field stays frozen until reset: its counters are the whole trial's.
            kept = done[counted[done]]
            ticks.extend(s.step[kept].tolist())
            decisions.extend(s.decisions[kept].sum(axis=1).tolist())
            outcomes.extend(s.outcome[kept].tolist())
            counted[done] = stepping < seconds
            start = time.perf_counter()
            batch.reset(done)
            stepping += time.perf_counter() - start
    return {
        "policy": policy,
        "fields": n_fields,
        "steps_per_s": steps / stepping,
        "field_ticks_per_s": steps * n_fields / stepping,
        "trials": len(ticks),
        "ticks": np.array(ticks, dtype=float),
        "decisions": np.array(decisions, dtype=float),
        "goals": np.mean(np.array(outcomes) == Outcome.GOAL) if outcomes else float("nan"),
        "outs": np.mean(np.array(outcomes) == Outcome.OUT) if outcomes else float("nan"),
    }


def mean_and_error(values: np.ndarray) -> str:
    if len(values) < 2:
        return "n/a"
    return f"{values.mean():6.1f} ± {values.std(ddof=1) / np.sqrt(len(values)):4.1f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.5, help="stepping time in which counted trials start, per row (default 1.5)")
    args = parser.parse_args(argv)
    warm_up = SoccerBatch(SimConfig(), RUN_SEED, [0])  # a JIT-compiled core compiles on its first step: not timed
    warm_up.reset()
    warm_up.step()
    rows = [bench(n, policy, args.seconds) for policy in ("random", "scripted") for n in (1, 100)]
    header = (
        f"{'policy':<9} {'B':>4} {'steps/s':>9} {'field ticks/s':>14} {'trials':>7} "
        f"{'ticks/trial':>15} {'decisions/trial':>15} {'goals':>6} {'outs':>6}"
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(
            f"{row['policy']:<9} {row['fields']:>4} {row['steps_per_s']:>9.0f} {row['field_ticks_per_s']:>14.0f} "
            f"{row['trials']:>7} {mean_and_error(row['ticks']):>15} {mean_and_error(row['decisions']):>15} "
            f"{row['goals']:>6.1%} {row['outs']:>6.1%}"
        )
    print("(± is the standard error of the mean; times count SoccerBatch.step and reset only)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
