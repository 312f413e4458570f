"""``make sensitivity``: the learning-rate question, on the sweep path (:mod:`cbharl_agents.sweep`).

    python -m cbharl_agents.sensitivity [--preset full|tiny] [--results-dir results] [--workers N]
                                        [--scheduler tcp://HOST:8786] [--no-progress]

Two sweeps, run together on one Dask cluster by :func:`cbharl_agents.sweep.run_sweeps`
(a ``LocalCluster`` of ``--workers`` processes on 127.0.0.1 unless ``--scheduler``
is given), so every cell is exactly ``cbharl-experiment`` with its settings:

``alpha-h``: the grid
    ``learner.alpha`` in :data:`ALPHAS` x ``learner.heuristic_update`` in
    :data:`HEURISTIC_UPDATES` (the setting's named values), each cell the paper's
    protocol (preset ``paper``: 25 sessions x 1000 trials, Q-learning, HAQL,
    CB-HAQL and CB-HAQL on the wrong case base, the baselines, the seed 2009).
``long-run``: the paper's extra run (section 6: "Experiments executed until the 10.000th trial showed that the Q-Learning still had not converged")
    Q-learning, HAQL and CB-HAQL, 5 sessions x 10,000 trials, at alpha 0.9 and at
    :data:`SMALLER_ALPHA`, with ``heuristic_update = every_decision``
    (:data:`DEFAULT_HEURISTIC_UPDATE`; the paper's Table 3 recomputes H in its loop).

**The smaller alpha, 0.1, is fixed here before any run**, not picked from results:
it is the step size textbook examples of tabular Q-learning commonly use, and
the issue's own example; with a constant step size alpha, Q(s, a) is an
exponentially weighted average of the returns seen whose weights fall by
(1 - alpha) per update, an effective memory of about (2 - alpha) / alpha
returns: 19 at 0.1 against 1.2 at 0.9, so it is the smallest value of the grid
that still weighs the last ten or twenty returns rather than averaging over
hundreds (0.02: about 100), which 10,000 trials of 5 sessions can afford.

**"Converged"** (:func:`convergence`): a learner's run has converged when the goal
rates of its last two :data:`CONVERGENCE_WINDOW`-trial windows (trials
8000-9000 and 9000-10,000), one rate per session, do not differ by Welch's
two-sided t-test (``scipy.stats.ttest_ind(equal_var=False)``): p >
:data:`CONVERGENCE_P` (0.05). With 5 sessions the test has little power: "not
different" is the paper's observation tested as it can be, not proof of a
limit. Two windows without variance (no test) count as converged when their
means are equal.

Output, ``<results-dir>/sensitivity/`` (built in ``sensitivity.partial/`` and
renamed when complete, so ``sensitivity/`` only ever holds a finished run; each
file written atomically, ``sensitivity.json`` last):

``sensitivity.md``
    one Table 4 row (reading B, the primary one) per cell and learner; the
    paper's claims per cell (:func:`cbharl_agents.analysis.check_claims`, as every
    cell's ``experiment.json`` has them), HOLDS / FAILS / n/a; the best alpha; the
    long run's windows and convergence tests.
``claims_heatmap.png``
    per cell, each learner's goal % (reading B), and which claims hold.
``goal_curves.png``
    the goal curves of the default cell (alpha 0.9, ``every_decision``) and of the
    best alpha (:func:`best_alpha`: at ``every_decision``, the alpha with the
    highest mean reading-B goal % of Q-learning, HAQL and CB-HAQL).
``long_run_curves.png``
    the long run's goal curves at both alphas.
``sensitivity.json``
    the presets' configs, seed, git commit, sweep files, rows, claims, best alpha,
    convergence tests, wall time.
``sweep-alpha-h/``, ``sweep-long-run/``
    the sweeps' own files (``alpha-h.yaml`` and ``long-run.yaml`` beside them
    run again with ``cbharl-sweep``), every cell's experiment files.

Preset ``tiny`` (2 sessions x 20 trials, long run 2 x 40 trials with 10-trial
windows) is what the unit test runs. Prints the tables and the wall time.

Pure Python + numpy + scipy + matplotlib (+ Dask to run); no rclpy.
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import os
import pathlib
import shutil
import sys
import time
from typing import Sequence

import numpy as np
import yaml

from cbharl_agents import ablations, algorithms, analysis, sweep
from cbharl_agents.curves import moving_average
from cbharl_agents.protocol import LABELS, PRESETS, PRIMARY_READING, READING_TEXT, ExperimentConfig
from cbharl_agents.report import jsonable
from cbharl_framework.files import atomic_write, git_commit
from cbharl_sim.vocabulary import Outcome

ALPHAS = (0.9, 0.5, 0.2, 0.1, 0.05, 0.02)
HEURISTIC_UPDATES = ("every_decision", "once")
DEFAULT_ALPHA = 0.9  # the paper's, and LearnerConfig's
DEFAULT_HEURISTIC_UPDATE = "every_decision"
SMALLER_ALPHA = 0.1  # fixed before any run: see the module docstring
LONG_ALGORITHMS = ",".join(algorithms.PAPER_LEARNERS)
CONVERGENCE_P = 0.05
#: The metrics of a Table 4 row in sensitivity.md.
ROW_METRICS = analysis.METRICS

# The two sweeps' protocols, and the long run's convergence windows, per preset.
PROTOCOLS = {
    "full": {
        "alpha-h": PRESETS["paper"],
        # 200-trial curves: 10,000 trials of 5 sessions; the paper's 20 CBR trials per session
        "long-run": dataclasses.replace(PRESETS["paper"], sessions=5, trials=10_000, cbr_trials=100, window=200,
                                        algorithms=LONG_ALGORITHMS),
        "convergence_window": 1000,
    },
    "tiny": {
        "alpha-h": ExperimentConfig(sessions=2, trials=20, evaluation_trials=4, cbr_trials=4, window=5),
        "long-run": ExperimentConfig(sessions=2, trials=40, evaluation_trials=4, cbr_trials=4, window=5, algorithms=LONG_ALGORITHMS),
        "convergence_window": 10,
    },
}
CONVERGENCE_WINDOW = PROTOCOLS["full"]["convergence_window"]


def sweep_file(name: str, config: ExperimentConfig, grid: dict) -> dict:
    """The ``cbharl-sweep`` file of one sweep: ``config`` as preset paper plus the settings that differ from it."""
    paper = dataclasses.asdict(PRESETS["paper"])
    experiment = {"preset": "paper"} | {k: v for k, v in dataclasses.asdict(config).items() if v != paper[k]}
    return {"name": name, "experiment": experiment, "grid": grid, "heatmap": "cbhaql"}


def sweeps(preset: str, directory: pathlib.Path) -> list[sweep.Sweep]:
    """The long run and the alpha x H grid (in that order: the long run's jobs are the largest), written as sweep
    files into ``directory`` and read back by :func:`cbharl_agents.sweep.load_sweep`."""
    protocol = PROTOCOLS[preset]
    files = {
        "long-run": sweep_file("long-run", protocol["long-run"], {"learner.alpha": [DEFAULT_ALPHA, SMALLER_ALPHA],
                                                                  "learner.heuristic_update": [DEFAULT_HEURISTIC_UPDATE]}),
        "alpha-h": sweep_file("alpha-h", protocol["alpha-h"], {"learner.alpha": list(ALPHAS),
                                                               "learner.heuristic_update": list(HEURISTIC_UPDATES)}),
    }  # fmt: skip
    out = []
    for name, content in files.items():
        path = directory / f"{name}.yaml"
        atomic_write(path, yaml.safe_dump(content, sort_keys=False).encode())
        out.append(sweep.load_sweep(path))
    return out


def _cell_results(result: dict, spec: sweep.Sweep) -> list[dict]:
    """Per cell of a finished sweep: its values, ``experiment.json`` and training outcomes ``{algorithm: (S, T)}``."""
    cells = []
    for cell in spec.cells:
        directory = result["out_dir"] / "cells" / cell.name
        with np.load(directory / "outcomes.npz") as arrays:
            train = {a: arrays[f"{a}_train_outcome"] for a in cell.config.algorithm_list()}
        cells.append({"cell": cell, "values": dict(cell.values), "metadata": json.loads((directory / "experiment.json").read_text()),
                      "train": train})  # fmt: skip
    return cells


def goal_curve(outcomes: np.ndarray, window: int) -> list[float]:
    """The goal % per trial, mean over sessions of a trailing ``window``-trial average (Figure 2's curve)."""
    return (moving_average(outcomes == Outcome.GOAL, window).mean(axis=0) * 100).tolist()


BEST_ALPHA_RULE = "at H every_decision, the highest mean reading-B goal % of Q-learning, HAQL and CB-HAQL"


def best_alpha(cells: list[dict]) -> float:
    """The alpha of :data:`BEST_ALPHA_RULE` (the first of :data:`ALPHAS` on a tie)."""

    def score(c: dict) -> float:
        return float(np.mean([c["metadata"]["table4"][PRIMARY_READING][a]["goal"] for a in algorithms.PAPER_LEARNERS]))

    candidates = [c for c in cells if c["values"]["learner.heuristic_update"] == DEFAULT_HEURISTIC_UPDATE]
    return max(candidates, key=score)["values"]["learner.alpha"]


def convergence(outcomes: np.ndarray, window: int) -> dict:
    """Welch's two-sided t-test of the last two ``window``-trial windows' per-session goal rates; converged if p > 0.05."""
    from scipy import stats

    rates = analysis.window_rates(outcomes == Outcome.GOAL, window)  # (sessions, windows)
    if rates.shape[1] < 2:
        raise ValueError(f"convergence: {outcomes.shape[1]} trials make {rates.shape[1]} windows of {window}; need 2")
    before, last = rates[:, -2], rates[:, -1]
    with np.errstate(all="ignore"):
        p = float(stats.ttest_ind(before, last, equal_var=False).pvalue)
    converged = bool(before.mean() == last.mean()) if math.isnan(p) else p > CONVERGENCE_P
    return {"window_goal_pct": (rates.mean(axis=0) * 100).tolist(), "before_last_pct": float(before.mean() * 100),
            "last_pct": float(last.mean() * 100), "p_welch": p, "converged": converged}  # fmt: skip


def _verdict(holds) -> str:
    return {True: "HOLDS", False: "FAILS", None: "n/a"}[holds]


def _cell_label(values: dict) -> str:
    return f"alpha {values['learner.alpha']:g}, H {values['learner.heuristic_update']}"


def markdown(grid: list[dict], long_run: list[dict], best: float, window: int) -> str:
    """sensitivity.md: the Table 4 rows, the claims per cell, the best alpha and the long run's tests."""
    config = grid[0]["cell"].config
    algorithms = config.algorithm_list()
    lines = [
        "# Sensitivity: learning rate alpha x heuristic_update",
        "",
        f"Each cell is the experiment ({config.sessions} sessions x {config.trials} trials, seed {config.seed}). "
        f"Reading B: {READING_TEXT[PRIMARY_READING]}; % of the evaluation trials, +- one standard error across sessions.",
        "",
        "## Table 4 row per cell (reading B)",
        "",
        "| alpha | H | algorithm | " + " | ".join(ROW_METRICS) + " |",
        "|---:|---|---|" + "---:|" * len(ROW_METRICS),
    ]
    for c in grid:
        for a in algorithms:
            row = c["metadata"]["table4"][PRIMARY_READING][a]
            cells = " | ".join(f"{row[m]:.1f} +- {row[m + '_se']:.1f}" for m in ROW_METRICS)
            lines.append(f"| {c['values']['learner.alpha']:g} | {c['values']['learner.heuristic_update']} | {LABELS[a]} | {cells} |")
    claims = [claim["claim"] for claim in grid[0]["metadata"]["claims"]]
    lines += ["", "## The paper's claims per cell", "", "| alpha | H | " + " | ".join(claims) + " |",
              "|---:|---|" + "---|" * len(claims)]  # fmt: skip
    for c in grid:
        verdicts = {claim["claim"]: _verdict(claim["holds"]) for claim in c["metadata"]["claims"]}
        lines.append(f"| {c['values']['learner.alpha']:g} | {c['values']['learner.heuristic_update']} | "
                     + " | ".join(verdicts.get(name, "-") for name in claims) + " |")  # fmt: skip
    lines += ["", f"Best alpha ({BEST_ALPHA_RULE}): **{best:g}**.", ""]
    long_config = long_run[0]["cell"].config
    lines += [
        f"## The long run: {long_config.sessions} sessions x {long_config.trials} trials",
        "",
        f"Goal % of the training trials by {window}-trial window (mean over sessions); converged: the last two windows' "
        f"per-session goal rates do not differ (Welch's two-sided t-test, p > {CONVERGENCE_P}).",
        "",
        "| alpha | algorithm | goal % by window | p (last two) | converged |",
        "|---:|---|---|---:|---|",
    ]
    for c in long_run:
        for a, test in c["convergence"].items():
            windows = " ".join(f"{g:.1f}" for g in test["window_goal_pct"])
            lines.append(f"| {c['values']['learner.alpha']:g} | {LABELS[a]} | {windows} | {test['p_welch']:.3g} | "
                         f"{'yes' if test['converged'] else 'no'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def claims_heatmap(grid: list[dict]) -> bytes:
    """Per cell (columns): each learner's reading-B goal % (left) and which claims hold (right)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure

    algorithms = grid[0]["cell"].config.algorithm_list()
    claims = [claim["claim"] for claim in grid[0]["metadata"]["claims"]]
    goals = np.array([[c["metadata"]["table4"][PRIMARY_READING][a]["goal"] for c in grid] for a in algorithms])
    code = {True: 1.0, False: 0.0, None: 0.5}
    holds = np.array([[code[{cl["claim"]: cl["holds"] for cl in c["metadata"]["claims"]}.get(name)] for c in grid] for name in claims])
    columns = [_cell_label(c["values"]).replace(", H ", "\n") for c in grid]
    fig = Figure(figsize=(max(8.0, 0.9 * len(grid) + 4.5), 2.2 + 0.42 * (len(algorithms) + len(claims))), dpi=110)
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, gridspec_kw={"height_ratios": [len(algorithms), len(claims)]})
    image = top.imshow(goals, cmap="viridis", aspect="auto")
    for (i, j), value in np.ndenumerate(goals):
        top.text(j, i, f"{value:.1f}", ha="center", va="center", fontsize=7, color="white" if value < goals.mean() else "black")
    top.set_yticks(range(len(algorithms)), [LABELS[a] for a in algorithms], fontsize=8)
    top.set_xticks(range(len(grid)), columns, fontsize=7)
    top.set_title("goal % (reading B, as trained) per cell", fontsize=9)
    fig.colorbar(image, ax=top, label="goal %")
    bottom.imshow(holds, cmap=ListedColormap(["tab:red", "lightgrey", "tab:green"]), vmin=0, vmax=1, aspect="auto")
    for (i, j), value in np.ndenumerate(holds):
        bottom.text(j, i, {1.0: "HOLDS", 0.0: "FAILS", 0.5: "n/a"}[value], ha="center", va="center", fontsize=6)
    bottom.set_yticks(range(len(claims)), claims, fontsize=6)
    bottom.set_xticks(range(len(grid)), columns, fontsize=7)
    bottom.set_title("the paper's claims per cell", fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


def _curves(cells: dict[str, dict]) -> dict:
    """The ``out`` of :func:`cbharl_agents.ablations.figure`: per labelled cell, each algorithm's goal curve."""
    return {label: {"goal_curve_mean": {a: goal_curve(o, c["cell"].config.window) for a, o in c["train"].items()}}
            for label, c in cells.items()}  # fmt: skip


def run_sensitivity(preset: str = "full", results_dir: str | os.PathLike = "results", workers: int = 2,
                    scheduler: str | None = None, progress: bool = True, log=print) -> dict:  # fmt: skip
    """Run both sweeps and write ``<results_dir>/sensitivity/``; the summary (what ``sensitivity.json`` holds)."""
    start = time.perf_counter()
    final = pathlib.Path(results_dir) / "sensitivity"
    partial = final.with_name("sensitivity.partial")
    shutil.rmtree(partial, ignore_errors=True)  # a run is made whole, never resumed from another commit's cells
    specs = sweeps(preset, partial)
    results = sweep.run_sweeps(specs, partial, scheduler, workers, progress, log)
    long_run, grid = (_cell_results(r, s) for r, s in zip(results, specs))
    window = PROTOCOLS[preset]["convergence_window"]
    for c in long_run:
        c["convergence"] = {a: convergence(o, window) for a, o in c["train"].items()}
    best = best_alpha(grid)
    at = {c["values"]["learner.alpha"]: c for c in grid if c["values"]["learner.heuristic_update"] == DEFAULT_HEURISTIC_UPDATE}
    shown = {f"alpha {DEFAULT_ALPHA:g}, H {DEFAULT_HEURISTIC_UPDATE} (default)": at[DEFAULT_ALPHA]}
    if best != DEFAULT_ALPHA:
        shown[f"alpha {best:g}, H {DEFAULT_HEURISTIC_UPDATE} (best alpha)"] = at[best]
    text = markdown(grid, long_run, best, window)
    atomic_write(partial / "sensitivity.md", text.encode())
    atomic_write(partial / "claims_heatmap.png", claims_heatmap(grid))
    atomic_write(partial / "goal_curves.png", ablations.figure(_curves(shown), grid[0]["cell"].config))
    long_curves = _curves({_cell_label(c["values"]): c for c in long_run})
    atomic_write(partial / "long_run_curves.png", ablations.figure(long_curves, long_run[0]["cell"].config))
    summary = {
        "preset": preset,
        "configs": {s.name: dataclasses.asdict(s.cells[0].config) for s in specs},
        "seed": specs[1].cells[0].config.seed,
        "git_commit": git_commit(),
        "sweep_files": {s.name: s.source for s in specs},
        "alphas": ALPHAS, "heuristic_updates": HEURISTIC_UPDATES, "smaller_alpha": SMALLER_ALPHA,
        "reading": PRIMARY_READING,
        "rows": [{"values": c["values"], "table4": {a: c["metadata"]["table4"][PRIMARY_READING][a] for a in c["train"]},
                  "claims": c["metadata"]["claims"]} for c in grid],
        "best_alpha": best, "best_alpha_rule": BEST_ALPHA_RULE,
        "convergence": {"window": window, "p": CONVERGENCE_P, "test": "Welch's two-sided t-test of the last two windows",
                        "runs": [{"values": c["values"], "tests": c["convergence"]} for c in long_run]},
        "retried_tasks": [key for r in results for key in r["retried"]],
        "wall_seconds": time.perf_counter() - start,
    }  # fmt: skip
    atomic_write(partial / "sensitivity.json", (json.dumps(jsonable(summary), indent=2) + "\n").encode())
    if final.exists():  # rename the finished run into place; the old one goes only once the new one is there
        old = final.with_name(f".sensitivity-old-{os.getpid()}")
        final.rename(old)
        partial.rename(final)
        shutil.rmtree(old)
    else:
        partial.rename(final)
    log(text)
    return summary | {"out_dir": final}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="make sensitivity", description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PROTOCOLS), default="full", help="full (the issue's) or tiny (tests)")
    parser.add_argument("--results-dir", default="results", help="where sensitivity/ goes (default: results)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="LocalCluster worker processes (default: one per CPU)")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler (default: a LocalCluster on 127.0.0.1)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers = {args.workers} is not allowed: expected an integer >= 1")
    start = time.perf_counter()
    result = run_sensitivity(args.preset, args.results_dir, args.workers, args.scheduler, not args.no_progress)
    print(f"make sensitivity: {time.perf_counter() - start:.1f} s wall; files in {result['out_dir']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
