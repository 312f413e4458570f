"""The paper's experiment (section 6): training curves, Table 4, t-tests, figures, files.

One call, :func:`run_experiment`, runs the protocol of the paper and writes
everything it found into one directory (``results/experiment-<name>/``):

Protocol (:class:`ExperimentConfig`; the defaults are the paper's)
    * **Training**: for each of Q-learning, HAQL and CB-HAQL, ``sessions``
      sessions of ``trials`` trials each (25 x 1000). Session ``s`` of every
      algorithm runs on field ``s``'s streams
      (``SeedSequence([seed, s, stream])``, :mod:`cbharl_sim.seeding`): the three
      algorithms start their session ``s`` from the same Q-tables and the same
      start positions (common random numbers), and no two sessions share a draw.
    * **Evaluation** (Table 4's learning rows): then, on the same field,
      ``evaluation_trials`` trials (100) with the session's final Q-tables
      frozen, read three ways, in this order:

      A. ``greedy`` -- greedy on Q: no heuristic, no exploration.
      B. ``trained`` -- as trained: equation 4 (heuristic on) with exploration
         0.2, no updates. **The primary reading**: the paper's Table 4 used "the
         Q-table that the three algorithms had at the end of the 1000th trial"
         and explains CB-HAQL's fewer balls out by the agent having "performed
         less random exploration", so its evaluation still explored (a greedy
         reading has no random exploration to compare) and the heuristic still
         guided it. Every Table 4 claim is checked on it and shown on A and C.
      C. ``exploit`` -- equation 4 without exploration (heuristic on), no updates.
    * **CB-HAQL with a wrong case base** (``cbhaql_wrong``): CB-HAQL trained and
      evaluated as above, with the cases of ``wrong_case_file``
      (``tools/make_wrong_cases.py``: every play dribbles the ball sideways and
      never shoots), for the paper's claim that with cases that "implement wrong
      solutions ... the agent will learn the optimal solution anyway".
    * **Baselines**: CBR alone (Table 4's CBR row) over ``cbr_trials`` trials in
      total (500), spread over the sessions' fields (20 each); and two rows the
      paper does not give, over as many trials: a uniformly random policy
      (each robot draws from its session's exploration stream,
      ``Stream.EXPLORATION + robot``: a learner that always explores) and the
      HAQL rule alone (holding the ball, :func:`cbharl_sim.scripted.holder_play`:
      DRIBBLE_TO_GOAL, KICK_TO_GOAL within 1.5 m of the goal; the teammate holds
      it: SUPPORT; otherwise GET_BALL).

Statistics (scipy)
    * Learning curves: per session and trial, the outcome; Figures 2 to 5 show
      the percentage of each outcome per trial, mean over the sessions of a
      trailing moving average of ``window`` trials (50; fewer at the start),
      with a band of +-1 standard error across the sessions; CBR alone as a
      constant line.
    * Windowed t-tests on the goal curves: the trials are cut into
      non-overlapping windows of ``window`` trials (0-50, 50-100, ...; an
      incomplete last window is dropped); in each, the per-session goal rates of
      two algorithms are compared with **Student's two-sample t-test** (pooled
      variance, ``scipy.stats.ttest_ind(equal_var=True)``), one-sided
      (``alternative``; "first algorithm better") at level ``alpha`` (0.05),
      for CB-HAQL vs HAQL, CB-HAQL vs Q and HAQL vs Q. Student's rather than
      Welch's because the paper names it; with equal group sizes (25 and 25)
      the two statistics are identical and only the degrees of freedom differ
      (48 against Welch's <= 48). A window where both groups have zero
      variance (e.g. no goals at all) has no test and counts as not
      significant. The *horizon* is the end of the first run of consecutive
      windows where CB-HAQL is significantly better than HAQL (paper: about
      trial 300).
    * Table 4 differences: the same t-test on the per-session evaluation rates
      (and for CBR its per-session rates over its 20 trials), one-sided in the
      direction of each claim.

Claims checked (:func:`check_claims`), from the data
    1. CB-HAQL > HAQL > Q-learning in goals (Table 4, mean rates).
    2. CB-HAQL better than HAQL early (the first window significant) and
       comparable late (two-sided t-test on the per-session goal rates of the
       second half of training not significant).
    3. Q-learning has the most balls out (Table 4).
    4. CB-HAQL at least as good as CBR alone in goals (Table 4 mean rates).

    5. CB-HAQL with wrong cases reaches HAQL's level: the first trial from
       which no window of its goal curve is significantly below HAQL's
       (two-sided), up to the end of training.

    Claims 1, 3 and 4 are checked on the ``trained`` reading (primary) and
    reported on ``greedy`` and ``exploit`` too; claims 2 and 5 on the training
    curves. The report also gives each algorithm's visit statistics (states
    visited, updates per visited state and per (state, available action)).

Files (each written atomically; ``experiment.json`` last, so it marks a finished run)
    ``outcomes.npz`` (per session and trial: ``<algorithm>_<phase>_{outcome,ticks,decisions}``
    for phases ``train``, ``greedy``, ``trained``, ``exploit``, and ``<baseline>_{...}``; -1
    where no trial), ``fig2_goal.png`` .. ``fig5_out.png``, ``table4.md`` and
    ``table4.csv`` (the three readings, beside the paper's), ``ttests.csv`` (every
    window), ``summary.txt`` (what is printed) and ``experiment.json`` (config,
    seeds, configs of the simulator, learners and retrieval, case-file hash, git
    commit, wall and CPU times, package versions, and every number above).

Modules (this one runs them in order, :func:`run_experiment`, and gathers their public names)
    * :mod:`cbharl_agents.protocol`: the config, the algorithms, phases and
      readings, the plan of jobs (:func:`plan_jobs`: CB-HAQL's sessions in one
      batch, Q-learning and HAQL in small batches around it, the baselines), and
      one job's play (:func:`run_learning`, :func:`run_baseline`);
    * :mod:`cbharl_agents.engine`: a job's batch played through its phases, in
      compiled code where it can (:func:`~cbharl_agents.engine.play_phases`),
      exactly as :func:`cbharl_agents.teams.play` would, bit for bit;
    * :mod:`cbharl_agents.workers`: the jobs on ``workers`` processes, merged;
    * :mod:`cbharl_agents.analysis`: Table 4, the t-tests, the claims;
    * :mod:`cbharl_agents.report`: the tables, figures, summary and files.

    A field's phases run back to back on its streams: trials 0..999 train,
    1000..1099 greedy, 1100..1199 as trained, 1200..1299 exploit.

Pure Python + numpy + numba (scipy, matplotlib only for the statistics and
figures); no rclpy. Importing any of these modules has no side effect.
"""

from __future__ import annotations

import os
import pathlib
import time

# The public names of the modules below, gathered here: ``from cbharl_agents.experiment import ...``.
from cbharl_agents.analysis import (
    COMPARISONS, METRIC_OUTCOMES, METRICS, PAPER_HORIZON, PAPER_TABLE4, check_claims, curve_tests, difference_tests,
    first_run, rate, table4, ttest, window_rates, window_ttests,
)  # fmt: skip
from cbharl_agents.engine import Phase, Record, play_phases
from cbharl_agents.learner import LearnerConfig
from cbharl_agents.protocol import (
    BASELINES, CASE_LEARNING, LABELS, LEARNING, PRESETS, PRIMARY_READING, READING_LETTER, READING_POLICY, READING_TEXT,
    READINGS, ExperimentConfig, Job, baseline_trials_per_session, plan_jobs, resolve_workers, run_baseline, run_learning,
    job_case_file, wrong_case_file,
)  # fmt: skip
from cbharl_agents.report import (
    FIGURES, METRIC_LABELS, figures, jsonable, package_versions, summary_text, table4_csv, table4_markdown, ttest_csv,
    write_results,
)  # fmt: skip
from cbharl_agents.session_cache import SessionCache
from cbharl_agents.teams import RandomTeam, RuleTeam
from cbharl_agents.workers import Task, merge_results, run_sessions, run_task
from cbharl_cbr.casebase import default_case_file
from cbharl_cbr.retrieval import RetrievalConfig
from cbharl_sim.config import SimConfig
from cbharl_framework.settings import validate

__all__ = [
    "BASELINES", "CASE_LEARNING", "COMPARISONS", "FIGURES", "LABELS", "LEARNING", "METRICS", "METRIC_LABELS",
    "METRIC_OUTCOMES", "PAPER_HORIZON", "PAPER_TABLE4", "PRESETS", "PRIMARY_READING", "READINGS", "READING_LETTER",
    "READING_POLICY", "READING_TEXT", "ExperimentConfig", "Job", "Phase", "RandomTeam", "Record", "RuleTeam", "Task",
    "baseline_trials_per_session", "check_claims", "curve_tests", "difference_tests", "figures", "finish_run", "first_run",
    "jsonable", "merge_results", "package_versions", "plan_jobs", "play_phases", "rate", "resolve_workers",
    "run_baseline", "run_experiment", "run_learning", "run_sessions", "run_task", "summary_text", "table4",
    "table4_csv", "table4_markdown", "ttest", "ttest_csv", "window_rates", "window_ttests", "wrong_case_file",
]  # fmt: skip


def run_experiment(
    config: ExperimentConfig = ExperimentConfig(),
    name: str = "paper",
    results_dir: str | os.PathLike = "results",
    sim_config: SimConfig = SimConfig(),
    learner_config: LearnerConfig = LearnerConfig(),
    retrieval_config: RetrievalConfig = RetrievalConfig(),
    progress: bool = True,
    cache: SessionCache | None = None,
) -> dict:
    """Run the experiment and write ``<results_dir>/experiment-<name>/``; the result (what the files hold).

    Every file is written atomically (a temporary file, then ``os.replace``);
    ``experiment.json`` last, so that its presence marks a finished run. With a ``cache``
    (:mod:`cbharl_agents.session_cache`) the learning sessions it holds are read, not played.
    """
    start = time.perf_counter()
    validate(sim_config, "simulator config: ")
    validate(learner_config, "learner config: ")
    out_dir = pathlib.Path(results_dir) / f"experiment-{name}"
    # experiment.json is written last: a directory without it holds an unfinished run, never an old one.
    (out_dir / "experiment.json").unlink(missing_ok=True)
    raw = run_sessions(config, sim_config, learner_config, retrieval_config, progress, cache)
    return finish_run(config, raw, name, out_dir, resolve_workers(config), start, sim_config, learner_config,
                      retrieval_config)  # fmt: skip


def finish_run(
    config: ExperimentConfig,
    raw: dict,
    name: str,
    out_dir: pathlib.Path,
    workers: int,
    started: float,
    sim_config: SimConfig = SimConfig(),
    learner_config: LearnerConfig = LearnerConfig(),
    retrieval_config: RetrievalConfig = RetrievalConfig(),
    extra: dict | None = None,
) -> dict:
    """The statistics and files of a run whose sessions are played (``raw``, :func:`merge_results`'s); the result.

    ``started`` is the run's start (``time.perf_counter()``); ``extra`` is added to
    ``experiment.json`` (a sweep cell's values and tasks).
    """
    table = table4(raw, config)
    curves = curve_tests(raw, config)
    diffs = difference_tests(raw, config)
    claims = check_claims(raw, config, table, curves, diffs)
    run = curves.get("cbhaql_vs_haql", {}).get("first_run")
    horizon = None if run is None else run["end"]
    case_files = {"cbr_and_cbhaql": default_case_file()}
    case_files |= {a: wrong_case_file(config) for a in config.algorithm_list() if job_case_file(config, [a]) is not None}
    result = {
        "config": config, "name": name, "out_dir": str(out_dir), "workers": workers, "raw": raw,
        "table4": table, "curve_tests": curves, "difference_tests": diffs, "claims": claims, "horizon": horizon,
        "sim_config": sim_config, "learner_config": learner_config, "retrieval_config": retrieval_config,
        "case_files": case_files,
    }  # fmt: skip
    write_results(result, started, extra)
    return result
