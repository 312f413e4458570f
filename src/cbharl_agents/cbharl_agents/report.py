"""The experiment's report: Table 4 as Markdown and CSV, the t-test table, Figures 2 to 5, the summary, the files.

Every file is written atomically (:func:`cbharl_framework.files.atomic_write`), and
:func:`write_results` writes ``experiment.json`` last, so that its presence
marks a finished run.

Pure Python + numpy + matplotlib; no rclpy.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import io
import json
import math
import os
import pathlib
import platform
import time

import numpy as np

from cbharl_agents import algorithms as registry
from cbharl_agents.analysis import METRIC_OUTCOMES, METRICS, PAPER_HORIZON, PAPER_TABLE4
from cbharl_agents.curves import moving_average
from cbharl_agents.protocol import (
    LABELS, PRIMARY_READING, READING_LETTER, READING_TEXT, READINGS, ExperimentConfig, baseline_trials_per_session,
)  # fmt: skip
from cbharl_framework.files import atomic_write, atomic_write_npz, git_commit, sha256_of
from cbharl_sim.vocabulary import Outcome

METRIC_LABELS = {"goal": "goal", "close": "close", "to_goal": "to-goal", "blocked": "blocked", "out": "out", "timeout": "timeout"}
FIGURES = {
    "fig2_goal.png": ("goal", "Goals", "Fig. 2"),
    "fig3_close.png": ("close", "Close to Goal", "Fig. 3"),
    "fig4_blocked.png": ("blocked", "Blocked balls", "Fig. 4"),
    "fig5_out.png": ("out", "Out of the field", "Fig. 5"),
}


def _write_text(path: pathlib.Path, text: str) -> None:
    atomic_write(path, text.encode())


def package_versions() -> dict:
    versions = {"python": platform.python_version()}
    for name in ("numpy", "numba", "scipy", "matplotlib", "tqdm"):
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def _fmt(x: float) -> str:
    return f"{x:.1f}"


def table4_rows(config: ExperimentConfig) -> list[str]:
    """Table 4's rows: the case-based baseline first (the paper's reference, CBR), the learners, then the other baselines."""
    reference = [a for a in registry.BASELINES if registry.BY_NAME[a].needs_cases]
    return [*reference, *config.algorithm_list(), *(a for a in registry.BASELINES if a not in reference)]


def table4_markdown(table: dict, config: ExperimentConfig) -> str:
    """Table 4, ours beside the paper's, for each reading."""
    lines = [
        "# Table 4: ball outcome classification (%), ours (paper)",
        "",
        f"{config.sessions} sessions x {config.trials} training trials; learning rows: {config.evaluation_trials} evaluation "
        f"trials per session with its final Q-tables ({config.sessions * config.evaluation_trials} in all); CBR and the "
        f"baselines: {config.cbr_trials} trials over the sessions' fields. Percentages pooled over all trials; "
        "+- is one standard error across sessions. The paper has no timeout column (our truncation at the time limit) "
        "and no random or rule rows.",
        "",
        "The claims on Table 4 (CB-HAQL > HAQL > Q in goals; Q-learning has the most outs; CB-HAQL at least as good as "
        f"CBR) are checked on reading {READING_LETTER[PRIMARY_READING]}, the primary one, and shown on the others.",
        "",
    ]
    headers = ["approach", *(METRIC_LABELS[m] for m in METRICS), "trials"]
    for reading in READINGS:
        letter = READING_LETTER[reading]
        lines += [f"## Reading {letter}: {READING_TEXT[reading]}", ""]
        lines.append("| " + " | ".join(headers) + " |")
        lines.append("|" + "|".join(["---"] + ["---:"] * (len(headers) - 1)) + "|")
        for name in table4_rows(config):
            row = table[reading][name]
            paper = PAPER_TABLE4.get(name, {})
            cells = [LABELS[name]]
            for m in METRICS:
                ours = f"{_fmt(row[m])} +- {_fmt(row[m + '_se'])}"
                cells.append(f"{ours} ({paper[m]})" if m in paper else f"{ours} (-)")
            cells.append(str(row["trials"]))
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def table4_csv(table: dict) -> str:
    cols = ["reading", "approach", "trials"] + [c for m in METRICS for c in (m, m + "_se")] + [f"paper_{m}" for m in METRICS[:-1]]
    lines = [",".join(cols)]
    for reading, rows in table.items():
        for name, row in rows.items():
            paper = PAPER_TABLE4.get(name, {})
            values = [reading, name, str(row["trials"])]
            values += [f"{row[c]:.4f}" for m in METRICS for c in (m, m + "_se")]
            values += [str(paper[m]) if m in paper else "" for m in METRICS[:-1]]
            lines.append(",".join(values))
    return "\n".join(lines) + "\n"


def ttest_csv(curves: dict) -> str:
    lines = ["comparison,start,end,mean_a_pct,mean_b_pct,t,p,significant"]
    for name, res in curves.items():
        for k in range(len(res["start"])):
            lines.append(
                f"{name},{res['start'][k]},{res['end'][k]},{100 * res['mean_a'][k]:.3f},{100 * res['mean_b'][k]:.3f},"
                f"{res['t'][k]:.4f},{res['p'][k]:.6g},{int(res['significant'][k])}"
            )
    return "\n".join(lines) + "\n"


def figures(raw: dict, config: ExperimentConfig, table: dict) -> dict[str, bytes]:
    """Figures 2 to 5 as PNG bytes: % per trial, mean over sessions of a moving average, +-1 SE band, CBR constant."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    colours = {a.name: a.colour for a in registry.REGISTRY}
    out = {}
    x = np.arange(1, config.trials + 1)
    for filename, (metric, ylabel, fig_name) in FIGURES.items():
        fig, ax = plt.subplots(figsize=(7.0, 4.4), dpi=110)
        cbr = table[PRIMARY_READING]["cbr"][metric]
        ax.axhline(cbr, color=colours["cbr"], lw=1.2, ls="--", label=f"CBR ({_fmt(cbr)}%)")
        for a in config.algorithm_list():
            hits = np.isin(raw["learning"][a]["train"]["outcome"], [int(o) for o in METRIC_OUTCOMES[metric]])
            ma = moving_average(hits, config.window) * 100
            mean = ma.mean(axis=0)
            se = ma.std(axis=0, ddof=1) / math.sqrt(ma.shape[0])
            ax.plot(x, mean, color=colours[a], lw=1.4, label=LABELS[a])
            ax.fill_between(x, mean - se, mean + se, color=colours[a], alpha=0.2, lw=0)
        ax.set_xlim(0, config.trials)
        ax.set_ylim(bottom=0)
        ax.set_xlabel("Trials")
        ax.set_ylabel(f"{ylabel} [%]")
        ax.set_title(
            f"{fig_name} (reproduction): {ylabel.lower()} per trial, mean of {config.sessions} sessions,\n"
            f"moving average of {config.window} trials, band +-1 standard error across sessions",
            fontsize=9,
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
        fig.tight_layout()
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png")
        plt.close(fig)
        out[filename] = buffer.getvalue()
    return out


def visits_text(visits: dict) -> list[str]:
    """The visit statistics of the training, one line per algorithm."""
    lines = ["How far training reached (per robot's table, mean over the tables; available actions only):"]
    for a, v in visits.items():
        lines.append(
            f"  {LABELS[a]:<20} {v['visited_states']:.0f} of {v['states']} states visited, "
            f"{v['updates_per_visited_state']:.0f} updates per visited state, {v['updates_per_visited_pair']:.1f} per "
            f"visited (state, action) pair (median {v['median_updates_per_visited_pair']:.0f}; "
            f"{100 * v['visited_pairs_never_updated']:.0f} % never updated)"
        )
    return lines


def cache_note(result: dict) -> str:
    """``, N of M learning sessions read from the session cache`` if any were (else nothing)."""
    config: ExperimentConfig = result["config"]
    read = sum(job["sessions"] for job in result["raw"]["jobs"] if job["cached"])
    total = config.sessions * len(config.algorithm_list())
    return f", {read} of {total} learning sessions read from the session cache" if read else ""


def summary_text(result: dict) -> str:
    """What :func:`run_experiment` prints at the end, computed from its result."""
    config: ExperimentConfig = result["config"]
    table = result["table4"]
    lines = [f"Experiment {result['name']!r}: {config.sessions} sessions x {config.trials} trials, seed {config.seed}, "
             f"{result['workers']} worker(s)", ""]  # fmt: skip
    for reading in READINGS:
        letter = READING_LETTER[reading]
        lines.append(f"Table 4, reading {letter}: {READING_TEXT[reading]}; ours (paper), %")
        lines.append(f"  {'approach':<20}" + "".join(f"{METRIC_LABELS[m]:>14}" for m in METRICS))
        for name in table4_rows(config):
            row, paper = table[reading][name], PAPER_TABLE4.get(name, {})
            cells = "".join(f"{_fmt(row[m]) + ' (' + (str(paper[m]) if m in paper else '-') + ')':>14}" for m in METRICS)
            lines.append(f"  {LABELS[name]:<20}{cells}")
        lines.append("")
    lines += visits_text(result["raw"]["visits"]) + [""]
    alt = "one-sided" if config.alternative == "one-sided" else "two-sided"
    lines.append(f"t-tests on the goal curves (Student's, {alt}, alpha {config.alpha:g}, "
                 f"{config.window}-trial non-overlapping windows, across sessions):")  # fmt: skip
    for name, res in result["curve_tests"].items():
        a, b = name.split("_vs_")
        n_sig = int(res["significant"].sum())
        run = res["first_run"]
        where = "none" if run is None else f"trials {run['start']}-{run['end']}"
        lines.append(f"  {LABELS[a]} better than {LABELS[b]}: first significant run {where}; "
                     f"{n_sig} of {len(res['significant'])} windows significant")  # fmt: skip
    horizon = result["horizon"]
    lines.append(f"  horizon (end of the first run CB-HAQL > HAQL): {horizon if horizon is not None else 'none'} "
                 f"(paper: about {PAPER_HORIZON})")  # fmt: skip
    lines.append("")
    lines.append("The paper's claims, from these data:")
    for claim in result["claims"]:
        verdict = {True: "HOLDS", False: "FAILS", None: "n/a"}[claim["holds"]]
        lines.append(f"  [{verdict}] {claim['claim']}: {claim['detail']}")
    lines.append("")
    lines.append(f"Wall time {result['wall_seconds']:.1f} s (sessions {result['raw']['seconds']:.1f} s{cache_note(result)}); "
                 f"files in {result['out_dir']}")  # fmt: skip
    return "\n".join(lines)


def jsonable(x):
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(float(x)) else float(x)
    return x


def write_results(result: dict, started: float, extra: dict | None = None) -> None:
    """Write the files of a finished run ``result`` (:func:`cbharl_agents.experiment.run_experiment`'s) into its
    ``out_dir``; set its ``wall_seconds`` (since ``started``, ``time.perf_counter()``) and ``summary``.

    ``experiment.json`` (the config, seeds, the simulator, learner and retrieval
    configs used, the case files' hashes, git commit, times, packages and every
    number, then ``extra``'s entries) is written last.
    """
    config: ExperimentConfig = result["config"]
    raw, table, curves = result["raw"], result["table4"], result["curve_tests"]
    out_dir = pathlib.Path(result["out_dir"])
    arrays = {}
    for a, phases in raw["learning"].items():
        for phase, rec in phases.items():
            for k, v in rec.items():
                arrays[f"{a}_{phase}_{k}"] = v
    for b, rec in raw["baselines"].items():
        for k, v in rec.items():
            arrays[f"{b}_{k}"] = v
    arrays["sessions"] = np.arange(config.sessions)
    atomic_write_npz(out_dir / "outcomes.npz", arrays)
    for filename, png in figures(raw, config, table).items():
        atomic_write(out_dir / filename, png)
    _write_text(out_dir / "table4.md", table4_markdown(table, config))
    _write_text(out_dir / "table4.csv", table4_csv(table))
    _write_text(out_dir / "ttests.csv", ttest_csv(curves))
    result["wall_seconds"] = time.perf_counter() - started
    summary = summary_text(result)
    _write_text(out_dir / "summary.txt", summary + "\n")
    ticks = sum(int(rec["ticks"][rec["ticks"] >= 0].sum()) for ph in raw["learning"].values() for rec in ph.values())
    ticks += sum(int(rec["ticks"][rec["ticks"] >= 0].sum()) for rec in raw["baselines"].values())
    metadata = {
        "name": result["name"],
        "config": dataclasses.asdict(config),
        "workers_used": result["workers"],
        "seeds": {
            "run_seed": config.seed,
            "sessions": list(range(config.sessions)),
            "streams": "numpy.random.SeedSequence([run_seed, session, stream_id]); stream ids of cbharl_sim.seeding.Stream "
            "(FIELD_NOISE 0, START_POSITIONS 1, EXPLORATION 10+robot, Q_INIT 20+robot); the random baseline draws "
            "from EXPLORATION+robot",
        },
        "protocol": {
            "phases_per_learning_field": ["train", *READINGS],
            "primary_reading": PRIMARY_READING,
            "readings": READING_TEXT,
            "baseline_trials_per_session": baseline_trials_per_session(config.cbr_trials, config.sessions),
            "t_test": f"Student's two-sample (pooled variance), {config.alternative}, alpha {config.alpha}, "
            f"{config.window}-trial non-overlapping windows of the goal curves, across sessions",
        },
        "sim_config": dataclasses.asdict(result["sim_config"]),
        "learner_config": dataclasses.asdict(result["learner_config"]),
        "retrieval_config": dataclasses.asdict(result["retrieval_config"]),
        "case_files": {use: {"path": str(path), "sha256": sha256_of(path)} for use, path in result["case_files"].items()},
        "git_commit": git_commit(),
        "wall_seconds": result["wall_seconds"],
        "sessions_seconds": raw["seconds"],
        "jobs": raw["jobs"],
        "field_ticks": ticks,
        "packages": package_versions(),
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform()},
        "table4": table,
        "paper_table4": PAPER_TABLE4,
        "horizon": result["horizon"],
        "paper_horizon": PAPER_HORIZON,
        "visits": raw["visits"],
        "curve_tests": result["curve_tests"],
        "difference_tests": result["difference_tests"],
        "claims": result["claims"],
        "files": ["outcomes.npz", *FIGURES, "table4.md", "table4.csv", "ttests.csv", "summary.txt", "experiment.json"],
        "outcome_codes": {o.name.lower(): int(o) for o in Outcome},
    } | (extra or {})
    _write_text(out_dir / "experiment.json", json.dumps(jsonable(metadata), indent=2) + "\n")
    result["summary"] = summary
