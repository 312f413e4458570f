"""The ablations of the paper's two ambiguous readings (``make ablations``): one experiment per variant.

Each variant is a named :class:`~cbharl_agents.learner.LearnerConfig` value changed
from the default, everything else equal (the paper's protocol, the same seed, so
the same start positions and initial tables):

* ``default``: H from the current Q at each decision (Table 3), exploration = P(random) = 0.2;
* ``h-once``: ``heuristic_update = once`` (H(s, a) computed the first time the
  heuristic suggests ``a`` in ``s`` and kept: learning can overrule it);
* ``exploitation-threshold``: ``exploration_meaning = exploitation_threshold``
  (equation 2 read literally: greedy if q <= p = 0.2, so 80 % random actions).

For each it runs :func:`~cbharl_agents.experiment.run_experiment` (files in
``results/experiment-ablation-<variant>/``) and writes, in ``results/ablations/``,
``ablations.md`` (one Table 4 row per algorithm and variant, primary reading,
beside the default's), ``ablations.json`` (the rows, configs, seed, git commit)
and ``ablations_goal.png`` (the goal curves of every variant). Prints the table
and the wall time of each run.

Usage: python -m cbharl_agents.ablations [--results-dir results] [--preset paper|small]
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import json
import pathlib
import sys
import time

import numpy as np

from cbharl_agents import algorithms
from cbharl_agents.curves import moving_average
from cbharl_agents.experiment import LABELS, METRICS, METRIC_LABELS, PRESETS, PRIMARY_READING, READING_TEXT, run_experiment
from cbharl_agents.learner import LearnerConfig
from cbharl_framework.files import atomic_write, git_commit
from cbharl_sim.vocabulary import Outcome

VARIANTS = {
    "default": LearnerConfig(),
    "h-once": dataclasses.replace(LearnerConfig(), heuristic_update="once"),
    "exploitation-threshold": dataclasses.replace(LearnerConfig(), exploration_meaning="exploitation_threshold"),
}
ALGORITHMS = ",".join(algorithms.PAPER_LEARNERS)


def run_ablations(preset: str = "paper", results_dir: str = "results") -> dict:
    """Run every variant; the rows, curves and wall times by variant (and write ``results_dir/ablations/``)."""
    config = dataclasses.replace(PRESETS[preset], algorithms=ALGORITHMS)
    out = {}
    for name, learner_config in VARIANTS.items():
        start = time.perf_counter()
        result = run_experiment(config, name=f"ablation-{name}" + ("" if preset == "paper" else f"-{preset}"),
                                results_dir=results_dir, learner_config=learner_config, progress=False)  # fmt: skip
        seconds = time.perf_counter() - start
        print(f"ablation {name}: {seconds:.1f} s wall", flush=True)
        goal_curves = {a: moving_average(result["raw"]["learning"][a]["train"]["outcome"] == Outcome.GOAL, config.window)
                       for a in config.algorithm_list()}  # fmt: skip
        out[name] = {
            "learner_config": dataclasses.asdict(learner_config),
            "rows": {a: result["table4"][PRIMARY_READING][a] for a in config.algorithm_list()},
            "goal_curve_mean": {a: (c.mean(axis=0) * 100).tolist() for a, c in goal_curves.items()},
            "claims": result["claims"],
            "wall_seconds": seconds,
        }
    directory = pathlib.Path(results_dir) / "ablations"
    text = markdown(out, config)
    atomic_write(directory / "ablations.md", text.encode())
    atomic_write(directory / "ablations_goal.png", figure(out, config))
    record = {"preset": preset, "config": dataclasses.asdict(config), "seed": config.seed, "git_commit": git_commit(),
              "reading": PRIMARY_READING, "variants": out}  # fmt: skip
    atomic_write(directory / "ablations.json", (json.dumps(record, indent=2, default=float) + "\n").encode())
    print(text)
    return out


def markdown(out: dict, config) -> str:
    lines = [
        "# Ablations: one Table 4 row per algorithm and variant (%)",
        "",
        f"Reading {PRIMARY_READING}: {READING_TEXT[PRIMARY_READING]}. {config.sessions} sessions x {config.trials} trials, "
        f"seed {config.seed}; +- one standard error across sessions.",
        "",
        "| algorithm | variant | " + " | ".join(METRIC_LABELS[m] for m in METRICS) + " | wall s |",
        "|---|---|" + "---:|" * (len(METRICS) + 1),
    ]
    for a in config.algorithm_list():
        for name, variant in out.items():
            row = variant["rows"][a]
            cells = " | ".join(f"{row[m]:.1f} +- {row[m + '_se']:.1f}" for m in METRICS)
            lines.append(f"| {LABELS[a]} | {name} | {cells} | {variant['wall_seconds']:.0f} |")
    return "\n".join(lines) + "\n"


def figure(out: dict, config) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    algorithms = config.algorithm_list()
    fig, axes = plt.subplots(1, len(algorithms), figsize=(4.2 * len(algorithms), 3.6), dpi=110, sharey=True)
    x = np.arange(1, config.trials + 1)
    for ax, a in zip(np.atleast_1d(axes), algorithms):
        for name, variant in out.items():
            ax.plot(x, variant["goal_curve_mean"][a], lw=1.3, label=name)
        ax.set_title(f"{LABELS[a]}: goals per trial ({config.window}-trial average)", fontsize=9)
        ax.set_xlabel("Trials")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("Goals [%]")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", choices=sorted(PRESETS), default="paper")
    parser.add_argument("--results-dir", default="results")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    run_ablations(args.preset, args.results_dir)
    print(f"make ablations: {time.perf_counter() - start:.1f} s wall in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
