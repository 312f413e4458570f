"""Calibrate the simulator on the paper's CBR row (Table 4), once; then it is frozen.

The CBR-alone team depends only on the simulator and the case base, not on
learning, so its outcome rates are the one place where the simulator meets the
paper: goal 35, close 5, blocked 38, out 22 (%, 500 trials). This tool searches
the simulator's noise and opponent parameters (:data:`TUNED`, nothing else: not
the cases, not the learners) for the point where CBR-alone over 500 trials on
the tuning seeds is within TOLERANCE points of each number with at most 2% timeouts,
then measures the row on check seeds no search has tuned on, TRIALS trials each, and writes both to
``results/calibration/calibration.json`` (atomically, with the git commit and
the case file's hash). The record of the calibration that set the defaults is
``docs/calibration.json``; a test holds the defaults and the case file to it.

Search: a scrambled Sobol sample of the box, then Nelder-Mead from the best
point; the objective is the largest distance in points to the paper's row (plus
the timeouts above 2%), on fixed seeds, so it is deterministic.

Usage: python tools/calibrate.py [--tune-seed 11 12 13 14] [--check-seed 21 22] [--samples 128] [--polish 200]
       [--timeout-weight 1] [--number N --reason TEXT] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import pathlib
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

REPO = pathlib.Path(__file__).resolve().parents[1]
for package in ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents"):
    sys.path.append(str(REPO / "src" / package))  # the source tree, unless the workspace provides the packages

from cbharl_agents.teams import make_team, play  # noqa: E402
from cbharl_cbr.casebase import default_case_file, load_case_base  # noqa: E402
from cbharl_cbr.retrieval import Retriever  # noqa: E402
from cbharl_sim.config import SimConfig  # noqa: E402
from cbharl_framework.files import atomic_write_text, git_commit  # noqa: E402
from cbharl_sim.soccer import SoccerBatch  # noqa: E402
from cbharl_sim.vocabulary import Outcome  # noqa: E402

PAPER_CBR = {"goal": 35.0, "close": 5.0, "block": 38.0, "out": 22.0}
TOLERANCE = 3.0  # points, on the check seed (since calibration 2; calibration 1 had 5)
MAX_TIMEOUT = 2.0  # %, on the check seed
TUNE_MAX_TIMEOUT = 1.0  # %, on the tuning seed: a margin, so that another seed stays under MAX_TIMEOUT
TRIALS = 500  # the paper's CBR row
TUNE_TRIALS = 1000  # tuning on twice as many keeps the search from fitting one seed's noise
FIELDS = 50

#: The simulator parameters the calibration may move (noise and opponents only),
#: with their search ranges; walking speeds stay AIBO-like (domain notes' floors).
#: The kick's direction noise, speed and range come from public ERS-7 figures
#: (``SimConfig.kick_*``) and are not tuned (since calibration 2).
TUNED = {
    "miskick_probability": (0.0, 0.2),
    "grab_success": (0.6, 1.0),
    "receive_probability": (0.4, 1.0),
    "dribble_loss_rate": (0.0, 0.3),
    "goalie_depth": (0.12, 0.5),
    "goalie_tracking": (0.0, 1.0),
    "opponent_reach": (0.0, 0.12),
    "goalie_speed": (0.15, 0.3),
    "defender_speed": (0.15, 0.3),
    "steal_rate": (0.2, 4.0),
    "opponent_reaction_time": (0.0, 0.8),
}


def configured(point: np.ndarray, base: SimConfig = SimConfig()) -> SimConfig:
    return dataclasses.replace(base, **{name: float(v) for name, v in zip(TUNED, point)})


def cbr_row(config: SimConfig, seed: int, trials: int = TRIALS) -> dict[str, float]:
    """Outcome percentages of the CBR-alone team over ``trials`` trials."""
    retriever = Retriever(load_case_base())
    fields = FIELDS if trials % FIELDS == 0 else 1
    batch = SoccerBatch(config, seed, range(fields))
    outcomes = play(batch, make_team("cbr", seed, range(fields), retriever=retriever), trials // fields)
    return {o.name.lower(): 100.0 * float((outcomes == o).mean()) for o in Outcome if o != Outcome.NONE}


def outcome_gap(row: dict[str, float]) -> float:
    """Largest gap to the paper's row in points."""
    return max(abs(row[k] - v) for k, v in PAPER_CBR.items())


def distance(row: dict[str, float], max_timeout: float = MAX_TIMEOUT, timeout_weight: float = 1.0) -> float:
    """:func:`outcome_gap` plus ``timeout_weight`` times the timeouts above ``max_timeout``."""
    return outcome_gap(row) + timeout_weight * max(0.0, row["timeout"] - max_timeout)


def _row_of(args: tuple[np.ndarray, int]) -> dict[str, float]:
    point, seed = args
    return cbr_row(configured(point), seed, TUNE_TRIALS)


def pooled(rows: list[dict[str, float]]) -> dict[str, float]:
    """The row of several equal-sized runs together."""
    return {k: float(np.mean([row[k] for row in rows])) for k in rows[0]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tune-seed", type=int, nargs="+", default=[11, 12, 13, 14],
                        help="seeds tuned on together, TUNE_TRIALS trials each (calibrations 1-3 tuned on seeds 1, 3, 4, 5)")
    parser.add_argument("--check-seed", type=int, nargs="+", default=[21, 22],
                        help="held-out seeds, TRIALS trials each, judged pooled (calibrations 1-3 checked on seed 2)")
    parser.add_argument("--samples", type=int, default=128, help="Sobol points (a power of 2 is best)")
    parser.add_argument("--polish", type=int, default=200, help="Nelder-Mead evaluations after the sample")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=str(REPO / "results" / "calibration" / "calibration.json"))
    parser.add_argument("--number", type=int, default=4, help="which calibration of the project this is")
    parser.add_argument("--reason", default="", help="why the simulator is calibrated again (recorded)")
    parser.add_argument("--timeout-weight", type=float, default=10.0,
                        help="points of the search objective per point of tuning-seed timeouts above "
                             f"{TUNE_MAX_TIMEOUT} %% (a large weight makes the limit nearly a constraint)")
    args = parser.parse_args(argv)
    lo = np.array([b[0] for b in TUNED.values()])
    hi = np.array([b[1] for b in TUNED.values()])
    start = time.time()
    defaults = np.array([getattr(SimConfig(), name) for name in TUNED])
    points = np.vstack([defaults, qmc.scale(qmc.Sobol(len(TUNED), scramble=True, seed=args.tune_seed[0]).random(args.samples), lo, hi)])
    seeds = list(args.tune_seed)
    with ProcessPoolExecutor(args.workers) as pool:

        def objective(point: np.ndarray) -> float:
            return distance(pooled(list(pool.map(_row_of, [(point, seed) for seed in seeds]))), TUNE_MAX_TIMEOUT,
                            args.timeout_weight)

        rows = list(pool.map(_row_of, [(p, seed) for p in points for seed in seeds]))
        scores = [distance(pooled(rows[k * len(seeds) : (k + 1) * len(seeds)]), TUNE_MAX_TIMEOUT, args.timeout_weight)
                  for k in range(len(points))]
        best = points[int(np.argmin(scores))]
        print(f"sample: best distance {min(scores):.1f} points after {len(points)} evaluations ({time.time() - start:.0f} s)", flush=True)
        result = minimize(
            lambda x: objective(np.clip(x, lo, hi)), best, method="Nelder-Mead",
            options={"maxfev": args.polish, "initial_simplex": best + _simplex(best, lo, hi)},
        )  # fmt: skip
    # Rounded as the defaults in cbharl_sim.config are written, and measured as rounded.
    tuned = np.array([round(float(v), 4) for v in np.clip(result.x if result.fun <= min(scores) else best, lo, hi)])
    config = configured(tuned)
    tune_row = pooled([cbr_row(config, seed, TUNE_TRIALS) for seed in seeds])
    if set(args.check_seed) & set(seeds):
        parser.error(f"--check-seed {args.check_seed} must be held out of --tune-seed {seeds}")
    check_rows = {str(seed): cbr_row(config, seed) for seed in args.check_seed}
    check_row = pooled(list(check_rows.values()))
    report = {
        "calibration": args.number,
        "reason": args.reason,
        "paper_cbr_row": PAPER_CBR,
        "tuned_parameters": {name: float(v) for name, v in zip(TUNED, tuned)},
        "tune_seed": seeds,
        "timeout_weight": args.timeout_weight,
        "tune_row": tune_row,
        "check_seed": list(args.check_seed),
        "check_rows": check_rows,
        "check_row": check_row,
        "check_distance": distance(check_row),
        "check_outcome_gap": outcome_gap(check_row),
        "outcomes_within_tolerance_on_check_seed": outcome_gap(check_row) <= TOLERANCE,
        "timeouts_within_limit_on_check_seed": check_row["timeout"] <= MAX_TIMEOUT,
        "within_tolerance_on_check_seed": distance(check_row) <= TOLERANCE and check_row["timeout"] <= MAX_TIMEOUT,
        "tune_trials": TUNE_TRIALS * len(seeds),
        "check_trials": TRIALS * len(args.check_seed),
        "evaluations": len(points) + int(result.nfev),
        "seconds": round(time.time() - start, 1),
        "case_file_sha256": hashlib.sha256(default_case_file().read_bytes()).hexdigest(),
        "git_commit": git_commit(),
    }
    atomic_write_text(args.out, json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return 0 if report["within_tolerance_on_check_seed"] else 1


def _simplex(best: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A starting simplex of 15% of each range around ``best`` (inside the box)."""
    steps = np.diag((hi - lo) * 0.15)
    toward_inside = np.where(best + 0.15 * (hi - lo) > hi, -1.0, 1.0)
    return np.vstack([np.zeros_like(best), steps * toward_inside])


if __name__ == "__main__":
    sys.exit(main())
