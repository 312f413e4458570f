"""The paper's future work, run (``make extensions``): case-based heuristics in Q(lambda) and SARSA(lambda).

The paper ends: "in future work we plan to incorporate CBR in other well known RL
algorithms, like SARSA, Q(lambda) ...". This runs the paper's protocol
(:mod:`cbharl_agents.protocol`: 25 sessions x 1000 trials, the evaluation readings,
the same seed as ``make experiment``, so the same start positions and initial
tables, session by session) for three families X of learners, each plain, with the
HAQL rule and with the case base (:mod:`cbharl_agents.algorithms`):

* Q-learning: ``q``, ``haql``, ``cbhaql`` (the paper's three);
* Watkins' Q(lambda): ``q_lambda``, ``haq_lambda``, ``cbhaq_lambda``;
* SARSA(lambda): ``sarsa_lambda``, ``hasarsa_lambda``, ``cbhasarsa_lambda``

(:mod:`cbharl_agents.learner` for the update rules; ``trace_lambda`` and ``traces``
at their defaults). It is one :func:`~cbharl_agents.experiment.run_experiment`
(``results/experiment-extensions/``: Table 4 in every reading, Figures 2-5, the
paper's own claims on its three learners, ``outcomes.npz``) and, in
``results/extensions/``:

* ``extensions.md``: Table 4 in the primary reading for the nine learners and the
  baselines, and the acceleration test of each family;
* ``extensions_goal.png``: the goal curves, one panel per family;
* ``extensions.json``: the rows, the tests, the configs, seed and git commit.

The acceleration test is the paper's ("CB-HAQL is better than HAQL and Q-learning
until the 300th trial"), as :mod:`cbharl_agents.analysis` checks it for CB-HAQL:
Student's t-test of the per-session goal rates in each 50-trial window of
training, one-sided (CB-HA-X better); it HOLDS for a family when CB-HA-X is
significantly better than both HA-X and X in the first window. The first run of
significant windows against each is printed beside it.

The sessions played are kept in ``results/session-cache``; those it already holds (after ``make
experiment``: Q-learning's, HAQL's and CB-HAQL's) are read, not played (:mod:`cbharl_agents.session_cache`).

Usage: python -m cbharl_agents.extensions [--preset paper|small] [--results-dir results] [--no-cache]
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import math
import pathlib
import sys
import time

import numpy as np

from cbharl_agents import algorithms as registry
from cbharl_agents.analysis import METRICS, goal_curve_test
from cbharl_agents.curves import moving_average
from cbharl_agents.experiment import LABELS, METRIC_LABELS, PRESETS, PRIMARY_READING, READING_TEXT, run_experiment
from cbharl_agents.report import cache_note
from cbharl_agents.session_cache import session_cache
from cbharl_framework.files import atomic_write, git_commit
from cbharl_sim.vocabulary import Outcome

#: The families: (name, plain X, HA-X, CB-HA-X), named by the plain learner.
FAMILIES = tuple((LABELS[plain], plain, ha, cb) for plain, ha, cb in registry.FAMILIES)
ALGORITHMS = ",".join(a for family in FAMILIES for a in family[1:])
ROW_BASELINES = registry.BASELINES


def acceleration_test(raw: dict, config, plain: str, ha: str, cb: str) -> dict:
    """The windowed t-tests of CB-HA-X's goal curve against HA-X's and X's; holds if the first window is significant in both."""
    out = {"plain": plain, "ha": ha, "cb": cb}
    for other in (ha, plain):
        res = goal_curve_test(raw, config, cb, other)
        run = res["first_run"]
        out[other] = {
            "first_window_p": float(np.nan_to_num(res["p"][0], nan=1.0)),
            "first_window_significant": bool(res["significant"][0]),
            "first_run": None if run is None else [run["start"], run["end"]],
            "significant_windows": int(res["significant"].sum()),
            "windows": len(res["significant"]),
            "first_window_goal_pct": [100 * float(res["mean_a"][0]), 100 * float(res["mean_b"][0])],
        }
    out["holds"] = bool(out[ha]["first_window_significant"] and out[plain]["first_window_significant"])
    return out


def acceleration_lines(tests: dict, config) -> list[str]:
    lines = []
    for (family, plain, ha, cb), test in zip(FAMILIES, tests.values()):
        parts = []
        for other in (ha, plain):
            t = test[other]
            run = "none" if t["first_run"] is None else f"trials {t['first_run'][0]}-{t['first_run'][1]}"
            parts.append(f"vs {LABELS[other]}: first {config.window} trials {t['first_window_goal_pct'][0]:.1f} % against "
                         f"{t['first_window_goal_pct'][1]:.1f} %, p {t['first_window_p']:.3g}; significant windows "
                         f"{t['significant_windows']}/{t['windows']}, first run {run}")  # fmt: skip
        verdict = "HOLDS" if test["holds"] else "FAILS"
        lines.append(f"- {family}: {LABELS[cb]} faster than {LABELS[ha]} and {LABELS[plain]}: **{verdict}** ({'; '.join(parts)})")
    return lines


def markdown(rows: dict, tests: dict, config, seconds: float, cache: str = "") -> str:
    lines = [
        "# The paper's future work: case-based heuristics in Q(λ) and SARSA(λ)",
        "",
        f"Reading {PRIMARY_READING}: {READING_TEXT[PRIMARY_READING]}. {config.sessions} sessions x {config.trials} trials, "
        f"seed {config.seed}; % of the evaluation trials, +- one standard error across sessions. Wall time {seconds:.0f} s{cache}.",
        "",
        "| approach | " + " | ".join(METRIC_LABELS[m] for m in METRICS) + " |",
        "|---|" + "---:|" * len(METRICS),
    ]
    for name, row in rows.items():
        lines.append(f"| {LABELS[name]} | " + " | ".join(f"{row[m]:.1f} +- {row[m + '_se']:.1f}" for m in METRICS) + " |")
    lines += ["", f"Acceleration (one-sided Student's t-test of the per-session goal rates by {config.window}-trial "
              f"windows of training, level {config.alpha}; HOLDS if the first window is significant against both):", ""]
    return "\n".join(lines + acceleration_lines(tests, config)) + "\n"


def figure(raw: dict, config) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    fig, axes = plt.subplots(1, len(FAMILIES), figsize=(4.4 * len(FAMILIES), 3.8), dpi=110, sharey=True)
    x = np.arange(1, config.trials + 1)
    for ax, (family, *members) in zip(axes, FAMILIES):
        for name, style in zip(members, ("-", "--", "-")):
            ma = moving_average(raw["learning"][name]["train"]["outcome"] == Outcome.GOAL, config.window) * 100
            mean, se = ma.mean(axis=0), ma.std(axis=0, ddof=1) / math.sqrt(ma.shape[0])
            colour = registry.BY_NAME[name].colour
            ax.plot(x, mean, style, color=colour, lw=1.4, label=LABELS[name])
            ax.fill_between(x, mean - se, mean + se, color=colour, alpha=0.2, lw=0)
        ax.set_title(f"{family}: goals per trial", fontsize=10)
        ax.set_xlabel("Trials")
        ax.set_xlim(0, config.trials)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[0].set_ylabel(f"Goals [%] ({config.window}-trial average, +-1 SE)")
    axes[0].set_ylim(bottom=0)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def run_extensions(preset: str = "paper", results_dir: str = "results", cache: bool = True) -> dict:
    """Run the nine learners through the paper's protocol; the rows and tests (and write ``results_dir/extensions/``).

    With ``cache``, the sessions ``results_dir``'s session cache holds are read from it (those of
    Q-learning, HAQL and CB-HAQL after ``make experiment``: :mod:`cbharl_agents.session_cache`)."""
    start = time.perf_counter()
    config = dataclasses.replace(PRESETS[preset], algorithms=ALGORITHMS)
    suffix = "" if preset == "paper" else f"-{preset}"
    result = run_experiment(config, name="extensions" + suffix, results_dir=results_dir, progress=False,
                            cache=session_cache(results_dir, cache))  # fmt: skip
    seconds = time.perf_counter() - start
    primary = result["table4"][PRIMARY_READING]
    rows = {a: primary[a] for a in (*config.algorithm_list(), *ROW_BASELINES)}
    tests = {family: acceleration_test(result["raw"], config, *members) for family, *members in FAMILIES}
    directory = pathlib.Path(results_dir) / ("extensions" + suffix)
    read = cache_note(result)
    text = markdown(rows, tests, config, seconds, read)
    atomic_write(directory / "extensions_goal.png", figure(result["raw"], config))
    atomic_write(directory / "extensions.md", text.encode())
    record = {
        "preset": preset, "config": dataclasses.asdict(config), "seed": config.seed, "git_commit": git_commit(),
        "learner_config": dataclasses.asdict(result["learner_config"]), "reading": PRIMARY_READING,
        "rows": rows, "acceleration_tests": tests, "wall_seconds": seconds,
        "cached_sessions": {job["algorithms"][0]: job["sessions"] for job in result["raw"]["jobs"] if job["cached"]},
    }  # fmt: skip
    atomic_write(directory / "extensions.json", (json.dumps(record, indent=2, default=float) + "\n").encode())
    print(text)
    return {"rows": rows, "tests": tests, "wall_seconds": seconds, "directory": directory, "cache": read}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    parser.add_argument("--results-dir", default="results")
    parser.add_argument("--no-cache", action="store_true", help="play every session, none read from RESULTS_DIR/session-cache")
    args = parser.parse_args(argv)
    out = run_extensions(args.preset, args.results_dir, not args.no_cache)
    print(f"make extensions: {out['wall_seconds']:.1f} s wall{out['cache']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
