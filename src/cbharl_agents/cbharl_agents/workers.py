"""The experiment's jobs on worker processes, and their results merged into per-trial arrays.

:func:`run_sessions` runs every job of :func:`cbharl_agents.protocol.plan_jobs`
on ``workers`` processes (:class:`~concurrent.futures.ProcessPoolExecutor`,
largest job first) or in this process, with tqdm progress bars fed through a
queue, and merges the records (:func:`merge_results`). The numbers do not depend
on the number of workers or the plan (each field has its own streams).

Pure Python + numpy; no rclpy. Importing it does nothing else.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from typing import Callable

import numpy as np

from cbharl_agents import algorithms as registry
from cbharl_agents import encoder
from cbharl_agents import learner as learner_core
from cbharl_agents.learner import LearnerConfig
from cbharl_agents.protocol import (
    BASELINES, LABELS, RECORD_TYPES, ExperimentConfig, Job, baseline_trials_per_session, job_case_file,
    phase_widths, plan_jobs, resolve_workers, run_baseline, run_learning,
)  # fmt: skip
from cbharl_agents.session_cache import SessionCache
from cbharl_cbr.casebase import default_case_file, load_case_base
from cbharl_cbr.retrieval import RetrievalConfig, Retriever
from cbharl_framework.files import sha256_of
from cbharl_sim.config import SimConfig

_progress_queue = None


def _init_worker(queue) -> None:
    global _progress_queue
    _progress_queue = queue


@dataclasses.dataclass(frozen=True)
class Task:
    job: Job
    config: ExperimentConfig
    sim_config: SimConfig
    learner_config: LearnerConfig
    retrieval_config: RetrievalConfig


def run_task(task: Task) -> dict:
    """Run one job (in a worker, or in process); the per-field records with their labels."""
    start, cpu_start = time.perf_counter(), time.process_time()
    job = task.job
    report = None
    if _progress_queue is not None:
        pending: dict[str, int] = {}
        last = [time.monotonic()]

        def report(name: str, count: int) -> None:
            pending[name] = pending.get(name, 0) + count
            if time.monotonic() - last[0] > 0.25:
                _progress_queue.put(dict(pending))
                pending.clear()
                last[0] = time.monotonic()

    case_file = job_case_file(task.config, job.algorithms)
    retriever = Retriever(load_case_base(case_file), task.retrieval_config)
    out = {"job": dataclasses.asdict(job), "pid": os.getpid()}
    if job.algorithms == BASELINES:
        out["baselines"] = {
            name: dataclasses.asdict(
                run_baseline(name, task.config, job.sessions, job.baseline_trials, task.sim_config, retriever, report)
            )
            for name in BASELINES
        }
    else:
        learned = run_learning(task.config, job.sessions, job.algorithms, task.sim_config, task.learner_config, retriever, report)
        out.update(
            algorithm=learned["algorithm"],
            session=learned["session"],
            records={k: dataclasses.asdict(v) for k, v in learned["records"].items()},
            updates=[lrn.tables.updates for lrn in learned["learners"]],  # per robot, (fields, states, actions)
        )
    if _progress_queue is not None and pending:
        _progress_queue.put(dict(pending))
    out["seconds"] = time.perf_counter() - start
    out["cpu_seconds"] = time.process_time() - cpu_start
    return out


def run_sessions(
    config: ExperimentConfig,
    sim_config: SimConfig = SimConfig(),
    learner_config: LearnerConfig = LearnerConfig(),
    retrieval_config: RetrievalConfig = RetrievalConfig(),
    progress: bool = True,
    cache: SessionCache | None = None,
) -> dict:
    """Run every job of ``config`` (on ``workers`` processes); the per-trial arrays, ``(sessions, trials)``.

    With a ``cache``, the learning sessions it holds are read from it, not played, and those played are kept in it.
    """
    start = time.perf_counter()
    workers = resolve_workers(config)
    per_session = sum(phase_widths(config.trials, config.evaluation_trials).values())
    kept: list[dict] = []  # one result per algorithm, of its sessions read from the cache
    materials: dict[tuple[str, int], dict] = {}
    to_play = {a: tuple(range(config.sessions)) for a in config.algorithm_list()}
    if cache is not None:
        for a in config.algorithm_list():
            cases = sha256_of(job_case_file(config, [a]) or default_case_file()) if registry.BY_NAME[a].needs_cases else None
            materials |= {(a, s): cache.material(config, sim_config, learner_config, retrieval_config, cases, a, s)
                          for s in range(config.sessions)}  # fmt: skip
            found = {s: cache.get(materials[a, s]) for s in range(config.sessions)}
            to_play[a] = tuple(s for s, entry in found.items() if entry is None)
            if len(to_play[a]) < config.sessions:
                kept.append(_cached_result(a, {s: e for s, e in found.items() if e is not None}))
    tasks = [Task(job, config, sim_config, learner_config, retrieval_config) for job in plan_jobs(config, workers, to_play)]
    totals = {a: config.sessions * per_session for a in config.algorithm_list()}
    totals.update({b: config.cbr_trials for b in BASELINES})
    bars = _progress_bars(totals, progress)
    for r in kept if bars else ():
        bars[r["algorithm"][0]].update(len(r["session"]) * per_session)

    def keep(r: dict) -> None:  # as each job ends: a run stopped half-way keeps the sessions of its ended jobs
        for field, (a, s) in enumerate(zip(r.get("algorithm", ()), r.get("session", ()))):
            records = {ph: {k: np.asarray(rec[k])[field] for k, _ in RECORD_TYPES} for ph, rec in r["records"].items()}
            cache.put(materials[a, s], records, [robot_updates[field] for robot_updates in r["updates"]])

    done = keep if cache is not None else (lambda r: None)
    try:
        if workers == 1:
            results = [_run_in_process(task, bars, done) for task in tasks]
        else:
            results = _run_pool(tasks, workers, bars, done)
    finally:
        for bar in (bars or {}).values():
            bar.close()
    return merge_results(config, results + kept, time.perf_counter() - start)


def _cached_result(algorithm: str, entries: dict[int, dict]) -> dict:
    """The sessions of ``algorithm`` read from the cache, as the result of a job that played them."""
    sessions = sorted(entries)
    phases = entries[sessions[0]]["records"]
    return {
        "job": {"algorithms": [algorithm], "sessions": sessions}, "pid": None, "seconds": 0.0, "cpu_seconds": 0.0, "cached": True,
        "algorithm": [algorithm] * len(sessions), "session": sessions,
        "records": {ph: {k: np.stack([entries[s]["records"][ph][k] for s in sessions]) for k, _ in RECORD_TYPES} for ph in phases},
        "updates": [np.stack([entries[s]["updates"][robot] for s in sessions]) for robot in range(len(entries[sessions[0]]["updates"]))],
    }  # fmt: skip


def _run_in_process(task: Task, bars, done: Callable[[dict], None]) -> dict:
    global _progress_queue

    class _Direct:
        def put(self, counts: dict) -> None:
            for name, count in counts.items():
                bars[name].update(count)

    _progress_queue = _Direct() if bars else None
    try:
        result = run_task(task)
    finally:
        _progress_queue = None
    done(result)
    return result


def _run_pool(tasks: list[Task], workers: int, bars, done: Callable[[dict], None]) -> list[dict]:
    """``tasks`` on ``workers`` processes; ``done(result)`` is called here as each ends."""
    import multiprocessing
    import queue as queue_module
    from concurrent.futures import ProcessPoolExecutor, wait

    # spawn, not fork: the caller may hold threads (ROS, pytest plugins) that fork would copy half-way.
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()

    def drain() -> None:
        while True:
            try:
                counts = queue.get_nowait()
            except queue_module.Empty:
                return
            for name, count in counts.items():
                if bars:
                    bars[name].update(count)

    with ProcessPoolExecutor(min(workers, len(tasks)), mp_context=ctx, initializer=_init_worker, initargs=(queue,)) as pool:
        futures = [pool.submit(run_task, task) for task in tasks]  # in order: the pool starts the largest first
        reported: set = set()
        while len(reported) < len(futures):
            finished = wait(futures, timeout=0.2)[0]
            drain()
            for future in [f for f in futures if f in finished and f not in reported]:
                reported.add(future)
                done(future.result())
        results = [f.result() for f in futures]
    drain()
    queue.close()
    queue.join_thread()
    return results


def _progress_bars(totals: dict[str, int], enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return {
        name: tqdm(total=total, desc=f"{LABELS[name]:>16}", unit="trial", position=k, leave=True, mininterval=0.5, file=sys.stderr)
        for k, (name, total) in enumerate(totals.items())
    }


def merge_results(config: ExperimentConfig, results: list[dict], seconds: float) -> dict:
    """The per-trial arrays by algorithm and phase, ``(sessions, trials)``, sessions in order (-1: no trial)."""
    S = config.sessions
    widths = phase_widths(config.trials, config.evaluation_trials)
    learning = {a: {ph: {k: np.full((S, w), -1, dtype=dt) for k, dt in RECORD_TYPES} for ph, w in widths.items()}
                for a in config.algorithm_list()}  # fmt: skip
    updates: dict[str, dict[int, list[np.ndarray]]] = {a: {} for a in config.algorithm_list()}  # session -> per robot
    width = max(baseline_trials_per_session(config.cbr_trials, S))
    baselines = {b: {k: np.full((S, width), -1, dtype=dt) for k, dt in RECORD_TYPES} for b in BASELINES}
    for r in results:
        if "baselines" in r:
            rows = list(r["job"]["sessions"])
            for b, rec in r["baselines"].items():
                for k, _ in RECORD_TYPES:
                    part = np.asarray(rec[k])
                    baselines[b][k][rows, : part.shape[1]] = part
        else:
            for field, (a, session) in enumerate(zip(r["algorithm"], r["session"])):
                for ph, rec in r["records"].items():
                    for k, _ in RECORD_TYPES:
                        learning[a][ph][k][session] = rec[k][field]
                updates[a][session] = [robot_updates[field] for robot_updates in r["updates"]]
    jobs = [{"algorithms": r["job"]["algorithms"], "sessions": len(r["job"]["sessions"]), "seconds": r["seconds"],
             "cpu_seconds": r["cpu_seconds"], "pid": r["pid"], "cached": r.get("cached", False)} for r in results]  # fmt: skip
    masks = encoder.state_masks()
    visits = {a: learner_core.visit_statistics(np.array([u for s in sorted(by) for u in by[s]]), masks)
              for a, by in updates.items() if by}  # in session order, whatever the plan or the cache
    return {"learning": learning, "baselines": baselines, "seconds": seconds, "jobs": jobs, "visits": visits}
