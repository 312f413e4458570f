"""``cbharl-sweep``: a grid of experiments on a Dask cluster, one task per job of a cell.

    cbharl-sweep SWEEP.yaml [--scheduler tcp://HOST:8786] [--workers N]
                                             [--results-dir DIR] [--no-progress]

The sweep file (YAML; every key and value is checked, a mistake stops the
sweep with one line naming it)::

    name: xi-eta                    # results go to DIR/sweep-<name>/ (default: the file's stem)
    experiment:                     # ExperimentConfig for every cell: a preset, then its settings
      preset: small
      sessions: 3
    grid:                           # the axes, in order: every combination is a cell
      learner.xi: [0.5, 1.0, 2.0]   # LearnerConfig settings
      learner.eta: [0.5, 1.0]
      retrieval.cost_threshold: [1.5]            # RetrievalConfig settings
      experiment.wrong_case_file: [real, wrong]  # cbhaql_wrong's case file: real, wrong or a path
    heatmap: cbhaql                 # algorithm of the heat map (default cbhaql)

Axis names are ``experiment.<field>``, ``learner.<field>`` or ``retrieval.<field>``;
``experiment.wrong_case_file`` takes ``real`` (the shipped ``cases.yaml``), ``wrong``
(``cases-wrong.yaml``) or a path (relative to the sweep file), each loaded once to
check it. There is no "empty" case base: a case file needs at least one case (an
empty one is refused as a mistake), and CB-HAQL without cases is Q-learning (no
retrieval finds a case, so H = 0 at every decision), which every cell runs as ``q``.

Engine: Dask ``distributed``. Without ``--scheduler`` the sweep starts a
``LocalCluster`` of ``--workers`` processes bound to 127.0.0.1; with one it
submits to that cluster, whose workers must run this project's environment
(``tools/wsrun dask worker tcp://HOST:8786``). Each task is one of a cell's
jobs as :func:`cbharl_agents.experiment.plan_jobs` makes them (a batch of
sessions: the CB-HAQL batch of each case base, Q-learning and HAQL, the
baselines; :func:`plan_width` says for how many workers a cell is planned), run
by the engine's own job runner on the sessions' streams ``SeedSequence([seed,
session, stream])``, so a task keeps the engine's batching (one case-tracker
call per tick for all of a batch's sessions) and a worker pays its start-up
once. A field's results do not depend on the batch it runs in, so a cell's
numbers are bit for bit those of :func:`~cbharl_agents.experiment.run_experiment`
(``cbharl-experiment``) with the same settings, whatever the cluster (tested).
Dask re-runs a task whose worker was lost (up to its scheduler's
``allowed-failures``, 3 by default), and one that raised up to ``RETRIES`` times;
a task that ran more than once is reported.

Files, each written atomically. When a cell's last job is in, a task on a
worker makes its files from the jobs' results (:func:`cell_files`: the
statistics and figures scale with the cluster) and the sweep writes them,
``experiment.json`` last, so an interrupted sweep run again resumes with the
cells that lack it:

``sweep-<name>/cells/<cell>/``
    the experiment's files (``outcomes.npz``, figures, ``table4.md``/``.csv``,
    ``ttests.csv``, ``summary.txt``, ``experiment.json``: the cell's values,
    configs, seed, case-file hashes, git commit, the numbers, the tasks' workers
    and times).
``sweep-<name>/sweep.csv``
    one row per cell: its values, each algorithm's goal % at the last training
    trial (mean over sessions of the last ``window`` trials), the horizon, every
    claim HOLDS / FAILS / n/a.
``sweep-<name>/heatmap.png``
    the heat map algorithm's final goal % over the first two axes (the mean over
    any further axes).
``sweep-<name>/sweep.json``
    the sweep file as read, the cells, git commit and the wall time.

Uses the experiment engine's own job runner (:class:`~cbharl_agents.experiment.Task`,
:func:`~cbharl_agents.experiment.run_task`), its merge of the jobs' results
(:func:`~cbharl_agents.experiment.merge_results`) and its JSON conversion
(:func:`~cbharl_agents.experiment.jsonable`), so a cell is exactly one experiment.

Pure Python: no rclpy.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import itertools
import json
import logging
import os
import pathlib
import sys
import tempfile
import time
from typing import Any, Sequence

import numpy as np

from cbharl_agents import experiment as ex
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.casebase import CASE_FILE_NAME, WRONG_CASE_FILE_NAME, CaseFileError, default_case_file, load_case_base
from cbharl_cbr.retrieval import RetrievalConfig
from cbharl_sim.config import SimConfig
from cbharl_framework.files import atomic_write, git_commit
from cbharl_framework.inputs import InputFileError, read_yaml
from cbharl_framework.settings import SettingError, build, describe
from cbharl_sim.vocabulary import Outcome

SECTIONS = {"experiment": ex.ExperimentConfig, "learner": LearnerConfig, "retrieval": RetrievalConfig}
TOP_KEYS = ("name", "experiment", "grid", "heatmap")
CASE_NAMES = {"real": CASE_FILE_NAME, "wrong": WRONG_CASE_FILE_NAME}
#: Dask re-runs a task that raised this many more times (a lost worker's tasks: the scheduler's allowed-failures).
RETRIES = 3


class SweepError(ValueError):
    """A sweep file that cannot be run; the message is one line naming the key, its value and what is allowed."""


@dataclasses.dataclass(frozen=True)
class Cell:
    """One combination of the grid's values: the three configs of one experiment."""

    index: int
    values: tuple[tuple[str, Any], ...]  # (axis, value) in axis order
    config: ex.ExperimentConfig
    learner_config: LearnerConfig
    retrieval_config: RetrievalConfig

    @property
    def name(self) -> str:
        def short(value: Any) -> str:
            return pathlib.Path(value).stem if isinstance(value, str) and os.sep in value else str(value)

        return f"{self.index:03d}_" + "_".join(f"{axis.split('.')[1]}={short(v)}" for axis, v in self.values)


@dataclasses.dataclass(frozen=True)
class Sweep:
    name: str
    axes: tuple[tuple[str, tuple[Any, ...]], ...]
    cells: tuple[Cell, ...]
    heatmap: str
    source: dict


def _case_file(value: Any, where: str, base: pathlib.Path) -> str:
    if not isinstance(value, str) or not value:
        raise SweepError(f"{where} = {value!r} is not allowed: expected real, wrong or the path of a case file")
    path = default_case_file(CASE_NAMES[value]) if value in CASE_NAMES else (base / value).resolve()
    try:
        load_case_base(path)
    except (CaseFileError, OSError) as error:
        lines = str(error).splitlines() or [type(error).__name__]
        more = f" (and {len(lines) - 1} more mistakes)" if len(lines) > 1 else ""
        raise SweepError(f"{where} = {value!r}: cannot load case file {path}: {lines[0]}{more}") from None
    return str(path)


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file (see the module docstring); :class:`SweepError` names the first mistake."""
    path = pathlib.Path(path)
    try:
        data = read_yaml(path, path.name)
    except InputFileError as error:
        raise SweepError(str(error)) from None
    where = f"{path.name}: "
    if not isinstance(data, dict):
        raise SweepError(f"{where}expected a mapping with keys {', '.join(TOP_KEYS)}, got {type(data).__name__}")
    unknown = sorted(set(data) - set(TOP_KEYS), key=str)
    if unknown:
        raise SweepError(f"{where}{unknown[0]!r} is not a key of a sweep file; known: {', '.join(TOP_KEYS)}")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_." for c in name):
        raise SweepError(f"{where}name = {name!r} is not allowed: expected a non-empty string of letters, digits, -, _ or .")

    experiment = data.get("experiment") or {}
    if not isinstance(experiment, dict):
        raise SweepError(f"{where}experiment = {experiment!r} is not allowed: expected a mapping of ExperimentConfig settings")
    experiment = dict(experiment)
    preset = experiment.pop("preset", "paper")
    if preset not in ex.PRESETS:
        raise SweepError(f"{where}experiment.preset = {preset!r} is not allowed: expected one of {', '.join(sorted(ex.PRESETS))}")
    base_values = {"experiment": dataclasses.asdict(ex.PRESETS[preset]) | experiment, "learner": {}, "retrieval": {}}
    if "wrong_case_file" in experiment:
        base_values["experiment"]["wrong_case_file"] = _case_file(
            experiment["wrong_case_file"], f"{where}experiment.wrong_case_file", path.parent
        )

    grid = data.get("grid")
    if not isinstance(grid, dict) or not grid:
        raise SweepError(f"{where}grid = {grid!r} is not allowed: expected a mapping of axes (section.setting: [values])")
    axes = []
    for axis, values in grid.items():
        section, _, field = str(axis).partition(".")
        if section not in SECTIONS or not field:
            raise SweepError(f"{where}grid: axis {axis!r} is not allowed: expected <section>.<setting> with section one of "
                             f"{', '.join(SECTIONS)}")  # fmt: skip
        specs = {s.name: s for s in describe(SECTIONS[section])}
        if field not in specs:
            raise SweepError(f"{where}grid: {field!r} is not a setting of {SECTIONS[section].__name__}; known: {', '.join(specs)}")
        if not isinstance(values, list) or not values:
            raise SweepError(f"{where}grid: {axis} = {values!r} is not allowed: expected a non-empty list of values")
        checked = []
        for k, value in enumerate(values):
            item = f"{where}grid: {axis}[{k}]"
            if (section, field) == ("experiment", "wrong_case_file"):
                checked.append(_case_file(value, item, path.parent))
                continue
            try:
                checked.append(specs[field].check(value, ""))
            except SettingError as error:
                raise SweepError(f"{item}: {error}") from None
        if len(set(map(repr, checked))) != len(checked):
            raise SweepError(f"{where}grid: {axis} = {values!r} is not allowed: the values must be distinct")
        axes.append((str(axis), tuple(checked)))

    cells = []
    for index, combination in enumerate(itertools.product(*(values for _, values in axes))):
        values = {s: dict(v) for s, v in base_values.items()}
        for (axis, _), value in zip(axes, combination):
            section, _, field = axis.partition(".")
            values[section][field] = value
        label = ", ".join(f"{a}={v}" for (a, _), v in zip(axes, combination))
        try:
            configs = {s: build(cls, values[s], f"{where}") for s, cls in SECTIONS.items()}
        except (SettingError, ValueError) as error:
            raise SweepError(f"{' '.join(str(error).split())} (cell {label})") from None
        cells.append(Cell(index, tuple((a, v) for (a, _), v in zip(axes, combination)), configs["experiment"],
                          configs["learner"], configs["retrieval"]))  # fmt: skip

    heatmap = data.get("heatmap", "cbhaql")
    algorithms = set(cells[0].config.algorithm_list())
    if heatmap not in ex.LEARNING or heatmap not in algorithms:
        raise SweepError(f"{where}heatmap = {heatmap!r} is not allowed: expected one of the algorithms run: "
                         f"{', '.join(cells[0].config.algorithm_list())}")  # fmt: skip
    return Sweep(name, tuple(axes), tuple(cells), heatmap, data)


# --------------------------------------------------------------------------- tasks
def plan_width(cells: int, workers: int) -> int:
    """The ``workers`` that each of ``cells`` cells is planned for (:func:`~cbharl_agents.experiment.plan_jobs`) on a
    cluster of ``workers``.

    With two cells or more per worker the cells alone keep the workers busy, so a cell is planned as for one
    process (1: each case base's CB-HAQL sessions in one batch, Q-learning and HAQL in one, the baselines), which
    makes the fewest case-tracker calls and Python stops; with fewer cells, as for the whole cluster.
    """
    return 1 if cells >= 2 * workers else workers


def run_cell_job(cell: Cell, job: ex.Job) -> dict:
    """One task: one of ``cell``'s jobs, by the engine's job runner (in a Dask worker, or in process)."""
    task = ex.Task(job, cell.config, SimConfig(), cell.learner_config, cell.retrieval_config)
    return ex.run_task(task) | {"host": os.uname().nodename}


# --------------------------------------------------------------------------- output
def final_goal(raw: dict, config: ex.ExperimentConfig, algorithm: str) -> float:
    """Goal % at the last training trial: the mean over sessions of the last ``window`` trials' goal rate."""
    outcomes = raw["learning"][algorithm]["train"]["outcome"][:, -config.window :]
    return float((outcomes == Outcome.GOAL).mean() * 100)


def write_cell(cell: Cell, tasks: list[dict], out_dir: pathlib.Path, seconds: float, workers: int) -> None:
    """Merge a cell's tasks (its jobs' results) and write the experiment's files for it (``experiment.json`` last), as
    :func:`~cbharl_agents.experiment.run_experiment` does, with the cell's values and tasks; ``seconds``: the sweep's
    time so far."""
    config = cell.config
    tasks = sorted(tasks, key=lambda t: t["order"])  # the plan's order, whatever order they finished in
    (out_dir / "experiment.json").unlink(missing_ok=True)
    raw = ex.merge_results(config, tasks, seconds)
    extra = {
        "cell": cell.name, "values": dict(cell.values),
        "tasks": [{"algorithms": t["job"]["algorithms"], "sessions": t["job"]["sessions"], "host": t["host"], "pid": t["pid"],
                   "attempts": t["attempts"], "seconds": t["seconds"]} for t in tasks],
        "final_goal": {a: final_goal(raw, config, a) for a in config.algorithm_list()},
    }  # fmt: skip
    ex.finish_run(config, raw, cell.name, out_dir, workers, time.perf_counter() - seconds, SimConfig(), cell.learner_config,
                  cell.retrieval_config, extra)  # fmt: skip


def cell_files(cell: Cell, out_dir: str, seconds: float, workers: int, attempts: list[int], *results: dict) -> dict[str, bytes]:
    """A task: :func:`write_cell` of the jobs' ``results`` (in plan order, each run ``attempts[k]`` times) into a
    temporary directory of the worker; the files' bytes, for the client to write into ``out_dir``.

    The statistics and figures are most of a small cell's cost; made by a worker, they scale with the cluster, and
    nothing needs a filesystem shared with the client.
    """
    tasks = [r | {"order": k, "attempts": n} for k, (r, n) in enumerate(zip(results, attempts))]
    with tempfile.TemporaryDirectory(prefix="cbharl-sweep-cell-") as directory:
        write_cell(cell, tasks, pathlib.Path(directory), seconds, workers)
        files = {path.name: path.read_bytes() for path in pathlib.Path(directory).iterdir()}
    files["summary.txt"] = files["summary.txt"].replace(directory.encode(), out_dir.encode())  # "files in <out_dir>"
    return files


def cell_row(cell: Cell, metadata: dict) -> dict:
    """The sweep.csv row of a cell, from its experiment.json content."""
    config = cell.config
    row = {"cell": cell.name} | {axis: value for axis, value in cell.values}
    for a in config.algorithm_list():
        row[f"{a}_goal_at_trial_{config.trials}"] = metadata["final_goal"][a]
    row["horizon"] = "none" if metadata["horizon"] is None else metadata["horizon"]
    for claim in metadata["claims"]:
        row[claim["claim"]] = {True: "HOLDS", False: "FAILS", None: "n/a"}[claim["holds"]]
    return row


def sweep_csv(rows: list[dict]) -> str:
    columns = list(dict.fromkeys(k for row in rows for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, columns, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def heatmap_png(sweep: Sweep, rows: list[dict]) -> bytes:
    """The heat map algorithm's final goal % over the first two axes (mean over the others)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    (x_axis, x_values), (y_axis, y_values) = (sweep.axes + (("(none)", ("-",)),))[:2]
    column = f"{sweep.heatmap}_goal_at_trial_{sweep.cells[0].config.trials}"
    grid = np.zeros((len(y_values), len(x_values)))
    counts = np.zeros_like(grid)
    for cell, row in zip(sweep.cells, rows):
        values = dict(cell.values)
        i = y_values.index(values[y_axis]) if y_axis in values else 0
        grid[i, x_values.index(values[x_axis])] += row[column]
        counts[i, x_values.index(values[x_axis])] += 1
    grid /= counts
    label = lambda v: pathlib.Path(v).stem if isinstance(v, str) and os.sep in v else str(v)  # noqa: E731
    fig = Figure(figsize=(1.2 * len(x_values) + 2.6, 0.8 * len(y_values) + 1.8), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    image = ax.imshow(grid, cmap="viridis", origin="lower", aspect="auto")
    for (i, j), value in np.ndenumerate(grid):
        ax.text(j, i, f"{value:.1f}", ha="center", va="center", color="white" if value < grid.mean() else "black", fontsize=9)
    ax.set_xticks(range(len(x_values)), [label(v) for v in x_values])
    ax.set_yticks(range(len(y_values)), [label(v) for v in y_values])
    ax.set_xlabel(x_axis)
    ax.set_ylabel(y_axis)
    rest = [a for a, _ in sweep.axes[2:]]
    ax.set_title(f"{ex.LABELS[sweep.heatmap]}: goal % at trial {sweep.cells[0].config.trials}"
                 + (f"\n(mean over {', '.join(rest)})" if rest else ""), fontsize=9)  # fmt: skip
    fig.colorbar(image, ax=ax, label="goal %")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()


# ----------------------------------------------------------------------------- run
def _attempts(client, keys: Sequence[str]) -> dict[str, int]:
    """How many times the scheduler started each of ``keys`` (more than 1: Dask re-ran it after a failure or a lost
    worker), from the scheduler's transition log alone (a cluster-wide story would wait for every busy worker)."""

    def count(dask_scheduler, keys):
        counts = dict.fromkeys(keys, 0)
        for transition in dask_scheduler.story(*keys):
            if transition.key in counts and transition.finish == "processing":
                counts[transition.key] += 1
        return counts

    return {key: max(1, n) for key, n in client.run_on_scheduler(count, keys=list(keys)).items()}


def run_sweep(
    sweep: Sweep,
    results_dir: str | os.PathLike = "results",
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    log=print,
) -> dict:
    """Run the cells whose ``experiment.json`` is missing, then write ``sweep.csv``, the heat map and ``sweep.json``.

    The result: ``out_dir``, the sweep.csv ``rows``, the cells that ``ran`` now, the ``retried`` tasks' keys and
    the wall ``seconds``.
    """
    return run_sweeps([sweep], results_dir, scheduler, workers, progress, log)[0]


def run_sweeps(
    sweeps: Sequence[Sweep],
    results_dir: str | os.PathLike = "results",
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
    log=print,
) -> list[dict]:
    """:func:`run_sweep` for several sweeps on one cluster (their names distinct); one result per sweep.

    Every job of every cell left to run is submitted at once, sweep after sweep, cell after cell, a cell's jobs in
    its plan's order (largest first), and Dask starts them in that order. When a cell's jobs are in, its files task
    (:func:`cell_files`) goes before the jobs still waiting, so the cells finish one after another and are written
    here while the workers go on with the next ones.
    """
    from distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    names = [s.name for s in sweeps]
    if len(set(names)) != len(names):
        raise SweepError(f"sweep names = {names!r} are not allowed: expected distinct names (each its own directory)")
    start = time.perf_counter()
    out_dirs = [pathlib.Path(results_dir) / f"sweep-{s.name}" for s in sweeps]
    cell_dir = {(k, cell.index): out_dirs[k] / "cells" / cell.name for k, s in enumerate(sweeps) for cell in s.cells}
    todo = [(k, cell) for k, s in enumerate(sweeps) for cell in s.cells if not (cell_dir[k, cell.index] / "experiment.json").exists()]
    for k, s in enumerate(sweeps):
        left = sum(1 for j, _ in todo if j == k)
        if left < len(s.cells):
            log(f"cbharl-sweep: {len(s.cells) - left} of {len(s.cells)} cells already done in {out_dirs[k]}; running the {left} left")
    cluster = None
    if todo and scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR)  # fmt: skip
    client = Client(cluster if cluster is not None else scheduler) if todo else None
    retried: list[list[str]] = [[] for _ in sweeps]
    try:
        if client is not None:
            n_workers = len(client.scheduler_info(n_workers=-1)["workers"])
            width = plan_width(len(todo), max(1, n_workers))
            run_id = f"{os.getpid()}.{time.time_ns()}"  # keys of this run only: a scheduler keeps the story of earlier ones
            what, jobs_of = {}, {}
            for k, cell in todo:
                jobs = ex.plan_jobs(cell.config, width)
                jobs_of[k, cell.index] = [None] * len(jobs)
                for order, job in enumerate(jobs):
                    future = client.submit(run_cell_job, cell, job, key=f"{sweeps[k].name}-{cell.name}-job{order}-{run_id}",
                                           retries=RETRIES, pure=False)  # fmt: skip
                    what[future] = (k, cell, order)
            keys = [(k, future.key) for future, (k, _, _) in what.items()]
            log(f"cbharl-sweep: {len(todo)} cells, {len(what)} job tasks (a cell's jobs as for {width} worker(s)) and "
                f"{len(todo)} file tasks on {client.scheduler.address} ({n_workers} workers)")  # fmt: skip
            bar = tqdm(total=len(what) + len(todo), desc="cbharl-sweep", unit="task", disable=not progress, file=sys.stderr)
            finished = as_completed(list(what))
            for future in finished:
                k, cell, order = what.pop(future)
                if future.status == "error":
                    future.result()  # raises the task's error
                bar.update(1)
                if order is None:  # a cell's files: written here, experiment.json last (it marks the cell done)
                    files = future.result()
                    for name in sorted(files, key=lambda n: n == "experiment.json"):
                        atomic_write(cell_dir[k, cell.index] / name, files[name])
                    continue
                jobs = jobs_of[k, cell.index]
                jobs[order] = future
                if all(f is not None for f in jobs):  # the cell's files made by a worker, from its jobs' results where they are
                    del jobs_of[k, cell.index]
                    attempts = _attempts(client, [f.key for f in jobs])
                    for key, n in attempts.items():
                        if n > 1:
                            retried[k].append(key)
                            bar.write(f"cbharl-sweep: task {key} ran {n} times (a worker failed or was lost; Dask re-ran it)",
                                      file=sys.stderr)  # fmt: skip
                    (cell_dir[k, cell.index] / "experiment.json").unlink(missing_ok=True)
                    files = client.submit(cell_files, cell, str(cell_dir[k, cell.index]), time.perf_counter() - start, n_workers,
                                          list(attempts.values()), *jobs, key=f"{sweeps[k].name}-{cell.name}-files-{run_id}",
                                          retries=RETRIES, pure=False, priority=1)  # fmt: skip
                    what[files] = (k, cell, None)
                    keys.append((k, files.key))
                    finished.add(files)
            bar.close()
            # The files tasks, and a finished job whose result was on a lost worker (run again for its cell's files).
            attempts = _attempts(client, [key for _, key in keys])
            for k, key in keys:
                if key not in retried[k] and attempts[key] > 1:
                    retried[k].append(key)
                    log(f"cbharl-sweep: task {key} ran {attempts[key]} times (a worker failed or was lost; Dask re-ran it)")
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()

    results = []
    seconds = time.perf_counter() - start
    for k, sweep in enumerate(sweeps):
        rows = [cell_row(cell, json.loads((cell_dir[k, cell.index] / "experiment.json").read_text())) for cell in sweep.cells]
        atomic_write(out_dirs[k] / "sweep.csv", sweep_csv(rows).encode())
        atomic_write(out_dirs[k] / "heatmap.png", heatmap_png(sweep, rows))
        ran = [c.name for j, c in todo if j == k]
        record = {"name": sweep.name, "sweep_file": sweep.source, "cells": [c.name for c in sweep.cells], "ran": ran,
                  "retried_tasks": retried[k], "scheduler": scheduler or "LocalCluster on 127.0.0.1", "git_commit": git_commit(),
                  "wall_seconds": seconds}  # fmt: skip
        atomic_write(out_dirs[k] / "sweep.json", (json.dumps(ex.jsonable(record), indent=2) + "\n").encode())
        log(f"cbharl-sweep: {sweep.name}: {len(sweep.cells)} cells ({len(ran)} run now) in {seconds:.1f} s; files in {out_dirs[k]}")
        results.append({"out_dir": out_dirs[k], "rows": rows, "ran": ran, "retried": retried[k], "seconds": seconds})
    return results


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cbharl-sweep", description=__doc__.splitlines()[0])
    parser.add_argument("sweep_file", help="the sweep's YAML file")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler (default: a LocalCluster on 127.0.0.1)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="LocalCluster worker processes (default: one per CPU)")  # fmt: skip
    parser.add_argument("--results-dir", default="results", help="where sweep-NAME/ goes (default: results)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers = {args.workers} is not allowed: expected an integer >= 1")
    try:
        sweep = load_sweep(args.sweep_file)
    except SweepError as error:
        print(f"cbharl-sweep: {error}", file=sys.stderr)
        return 2
    result = run_sweep(sweep, args.results_dir, args.scheduler, args.workers, progress=not args.no_progress)
    print((result["out_dir"] / "sweep.csv").read_text(), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
