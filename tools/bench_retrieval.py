"""Benchmark of case retrieval: time per query against the targets.

    python tools/bench_retrieval.py [--queries Q]

Prints the median (and 95th percentile) time of one query (B = 1, random valid
states) against 136 cases (the real case file if
``cbharl_cbr.casebase.load_case_base`` loads it, else synthetic ones) and
against 100,000 synthetic cases, and the time per field of a B = 25 batched
query, next to the targets (100 us and 5 ms for B = 1). "in scope" is the share
of fields with a case in scope, i.e. that ran every stage; "found" the share
that retrieved a case.

Synthetic cases look like hand-written ones: the ball anywhere on the field,
role 0 just behind it and role 1 within 1.5 m, the opponents in their home
regions, scopes of 0.3-0.8 m (ball) and 0.3-1.0 m (opponents), a ball path of
2-4 waypoints towards the goal, half of them x-mirrored for attack -x.
Random states: the ball and the attackers anywhere on the playing area, the
defender in its home region, the goalie in its penalty area.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

# Falls back to the source tree when the packages are not importable (no workspace).
_ROOT = Path(__file__).resolve().parents[1]
sys.path += [str(_ROOT / "src" / "cbharl_framework"), str(_ROOT / "src" / "cbharl_sim"), str(_ROOT / "src" / "cbharl_cbr")]

import numpy as np  # noqa: E402

from cbharl_cbr.cases import CaseBase  # noqa: E402
from cbharl_cbr.retrieval import Reason, RetrievalConfig, Retriever  # noqa: E402
from cbharl_sim.config import FIELD, SimConfig  # noqa: E402
from cbharl_sim.soccer import Observation  # noqa: E402
from cbharl_sim.vocabulary import N_ACTIONS  # noqa: E402

SEED = 2009
WAYPOINTS = 4
LARGE = 100_000
TARGET_SMALL_US = 100.0
TARGET_LARGE_US = 5000.0
#: The reasons of a field that had a case in scope, i.e. ran every stage.
IN_SCOPE = [Reason.FOUND, Reason.SIMILARITY_BELOW_THRESHOLD, Reason.COST_ABOVE_THRESHOLD, Reason.BALL_PATH_BLOCKED,
            Reason.OPPONENT_THREATENS_BALL]  # fmt: skip


def synthetic_case_base(n_cases: int, rng: np.random.Generator) -> CaseBase:
    """``n_cases`` plausible cases (see the module docstring), in the arrays of :class:`CaseBase`."""
    ball = rng.uniform([-2.5, -1.6], [2.5, 1.6], size=(n_cases, 2))
    roles = np.stack([ball - [0.2, 0.0], ball + rng.uniform(-1.0, 1.0, size=(n_cases, 2))], axis=1)
    opponents = np.stack([defender_positions(n_cases, rng), goalie_positions(n_cases, rng, in_front=True)], axis=1)
    goal = np.array([FIELD.half_length, 0.0])
    along = np.linspace(0.0, 1.0, WAYPOINTS)[None, :, None]  # from the ball (0) to the goal (1)
    wobble = rng.normal(0.0, 0.1, (n_cases, WAYPOINTS, 2)) * (along > 0)
    path = ball[:, None, :] + along * (goal - ball)[:, None, :] + wobble
    length = rng.integers(2, WAYPOINTS + 1, n_cases)
    path = np.take_along_axis(path, np.minimum(np.arange(WAYPOINTS), length[:, None] - 1)[:, :, None], axis=1)
    direction = np.where(np.arange(n_cases) % 2 == 0, 1, -1)
    x_mirror = np.stack([direction, np.ones(n_cases)], axis=1)  # the x-mirror for the cases attacking -x

    def sequence() -> tuple[int, ...]:
        return tuple(int(a) for a in rng.integers(0, N_ACTIONS, rng.integers(1, 4)))

    return CaseBase(
        ids=tuple(f"synthetic_{i}" for i in range(n_cases)),
        descriptions=("synthetic",) * n_cases,
        attack_direction=direction,
        ball=ball * x_mirror,
        roles=roles * x_mirror[:, None],
        opponents=opponents * x_mirror[:, None],
        ball_scope=rng.uniform(0.3, 0.8, (n_cases, 2)),
        opponent_scope=rng.uniform(0.3, 1.0, (n_cases, 2, 2)),
        ball_path=path * x_mirror[:, None],
        ball_path_length=length,
        sequences=tuple((sequence(), sequence()) for _ in range(n_cases)),
    )


def defender_positions(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of the defender's home region (attack +x)."""
    sim = SimConfig()
    low, high = [sim.defender_near_x, -sim.defender_half_width], [sim.defender_far_x, sim.defender_half_width]
    return rng.uniform(low, high, (n, 2))


def goalie_positions(n: int, rng: np.random.Generator, in_front: bool = False) -> np.ndarray:
    """``n`` goalie positions: on its guard line in front of the goal, or anywhere in its penalty area."""
    if in_front:
        return np.stack([np.full(n, FIELD.half_length - SimConfig().goalie_depth), rng.uniform(-0.4, 0.4, n)], axis=1)
    low = [FIELD.half_length - FIELD.penalty_depth, -FIELD.penalty_half_width]
    return rng.uniform(low, [FIELD.half_length, FIELD.penalty_half_width], (n, 2))


def random_states(n_fields: int, rng: np.random.Generator) -> Observation:
    """``n_fields`` random valid states attacking +x (see the module docstring)."""
    half = np.array([FIELD.half_length - FIELD.robot_radius, FIELD.half_width - FIELD.robot_radius])
    attackers = rng.uniform(-half, half, (n_fields, 2, 2))
    opponents = np.stack([defender_positions(n_fields, rng), goalie_positions(n_fields, rng)], axis=1)
    zeros2, zeros = np.zeros((n_fields, 2), dtype=np.int64), np.zeros(n_fields, dtype=np.int64)
    return Observation(
        ball=rng.uniform(-half, half, (n_fields, 2)), ball_vel=np.zeros((n_fields, 2)),
        pos=np.concatenate([attackers, opponents], axis=1), heading=np.zeros((n_fields, 4)),
        holder=np.full(n_fields, -1), action=zeros2, must_decide=np.ones((n_fields, 2), dtype=bool),
        decision_step=zeros2, attack_direction=np.ones(n_fields, dtype=np.int64), trial=zeros, step=zeros,
        outcome=zeros, trial_return=np.zeros(n_fields), done=np.zeros(n_fields, dtype=bool),
    )  # fmt: skip


def real_case_base() -> CaseBase | None:
    """The real case file, if its loader is there and loads it (else say why)."""
    try:
        from cbharl_cbr.casebase import load_case_base

        return load_case_base()
    except Exception as error:  # any failure of a file being written means: measure synthetic cases
        print(f"(real case file not used: {type(error).__name__}: {error})")
        return None


def query_times(retriever: Retriever, states: list[Observation]) -> dict:
    """Median and 95th percentile wall time of one retrieve() call [us], and the shares
    of fields with a case in scope (they run every stage) and with a case found."""
    for obs in states[:20]:  # warm-up
        retriever.retrieve(obs)
    times, in_scope, found = [], 0, 0
    for obs in states:
        start = time.perf_counter()
        result = retriever.retrieve(obs)
        times.append(time.perf_counter() - start)
        in_scope += int(np.isin(result.reason, IN_SCOPE).sum())
        found += int(result.found.sum())
    fields = len(states) * len(states[0].ball)
    return {
        "median": float(np.median(times)) * 1e6,
        "p95": float(np.percentile(times, 95)) * 1e6,
        "in_scope": in_scope / fields,
        "found": found / fields,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--queries", type=int, default=2000, help="B = 1 queries per measurement (default 2000)")
    args = parser.parse_args()
    rng = np.random.default_rng(SEED)
    real = real_case_base()
    small = real if real is not None else synthetic_case_base(136, rng)
    small_name = f"{len(small)} {'real' if small is real else 'synthetic'} cases"
    benches = [
        (small_name, small, TARGET_SMALL_US, args.queries),
        (f"{LARGE:,} synthetic cases", synthetic_case_base(LARGE, rng), TARGET_LARGE_US, max(50, args.queries // 10)),
    ]
    print(f"{'case base':<24} {'B':>3} {'median/field':>13} {'p95/field':>11} ", end="")
    print(f"{'target':>9} {'in scope':>9} {'found':>6}")
    for name, case_base, target, queries in benches:
        retriever = Retriever(case_base, RetrievalConfig())
        for n_fields in (1, 25):
            states = [random_states(n_fields, rng) for _ in range(max(20, queries // n_fields))]
            t = query_times(retriever, states)
            target_text, verdict = ("-", "")  # the targets are for one query (B = 1)
            if n_fields == 1:
                target_text, verdict = f"{target:.0f} us", "ok" if t["median"] <= target else "MISSED"
            print(
                f"{name:<24} {n_fields:>3} {t['median'] / n_fields:>10.1f} us {t['p95'] / n_fields:>8.1f} us "
                f"{target_text:>9} {t['in_scope']:>9.0%} {t['found']:>6.0%}  {verdict}"
            )


if __name__ == "__main__":
    main()
