"""The paper's protocol (section 6): what the experiment runs, as jobs of training and evaluation phases.

:class:`ExperimentConfig` (the defaults are the paper's) names the algorithms,
sessions, trials and tests; :func:`plan_jobs` cuts the work into
:class:`Job` objects; :func:`run_learning` and :func:`run_baseline` play one
job's fields through their phases with the engine
(:func:`cbharl_agents.engine.play_phases`). See :mod:`cbharl_agents.experiment`
for the protocol in words.

Pure Python + numpy; no rclpy.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Callable, Sequence

import numpy as np

from cbharl_agents import algorithms as registry
from cbharl_agents import learner as learner_core
from cbharl_agents.engine import KIND_PYTHON, Phase, Record, play_phases
from cbharl_agents.heuristics import NONE, CaseHeuristic, NoHeuristic
from cbharl_agents.learner import LearnerConfig, RobotLearner
from cbharl_agents.teams import LearningTeam, make_team, robot_tables
from cbharl_cbr.casebase import WRONG_CASE_FILE_NAME, default_case_file, load_case_base
from cbharl_cbr.retrieval import Retriever
from cbharl_cbr.tracker import TeamCaseTracker
from cbharl_sim import seeding
from cbharl_sim.config import SimConfig
from cbharl_framework.settings import setting, validate
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import N_ATTACKERS

LEARNING = registry.LEARNING
CASE_LEARNING = tuple(a for a in LEARNING if registry.BY_NAME[a].needs_cases)  # a case tracker each job (one case base)
BASELINES = registry.BASELINES
READINGS = ("greedy", "trained", "exploit")
PRIMARY_READING = "trained"
READING_LETTER = {"greedy": "A", "trained": "B", "exploit": "C"}
READING_POLICY = {
    "greedy": learner_core.POLICY_GREEDY,
    "trained": learner_core.POLICY_EQUATION_4,
    "exploit": learner_core.POLICY_EXPLOIT,
}
LABELS = registry.LABELS
READING_TEXT = {
    "greedy": "greedy on Q (no heuristic, no exploration, table frozen)",
    "trained": "as trained (equation 4: heuristic on, exploration 0.2, table frozen): primary",
    "exploit": "equation 4 without exploration (heuristic on, table frozen)",
}
#: What a phase's record holds per trial, and the type the merged arrays keep it in.
RECORD_TYPES = (("outcome", np.int8), ("ticks", np.int32), ("decisions", np.int32))


def phase_widths(trials: int, evaluation_trials: int) -> dict[str, int]:
    """The trials of each phase of a learning field: training, then each reading's evaluation."""
    return {"train": trials} | {reading: evaluation_trials for reading in READINGS}


@dataclasses.dataclass(frozen=True)
class ExperimentConfig:
    """What the experiment runs and how it tests (defaults: the paper's, section 6)."""

    sessions: int = setting(25, "Training sessions per learning algorithm", low=2, high=10_000)
    trials: int = setting(1000, "Trials per training session", low=1, high=1_000_000)
    evaluation_trials: int = setting(
        100, "Evaluation trials per session and reading, with the session's final Q-tables frozen", low=1, high=100_000
    )
    cbr_trials: int = setting(
        500, "Trials in total of CBR alone (and of each baseline), spread over the sessions' fields", low=1, high=10_000_000
    )
    algorithms: str = setting(
        "q,haql,cbhaql,cbhaql_wrong",
        f"Learning algorithms to train, comma-separated (of {', '.join(LEARNING)}; those on the wrong case base read "
        "wrong_case_file)",
    )
    wrong_case_file: str = setting(
        "", "Case file of cbhaql_wrong (empty: the shipped wrong case base, cases-wrong.yaml, made by tools/make_wrong_cases.py)"
    )
    seed: int = setting(2009, "Run seed of every random stream", low=0, high=seeding.MAX_SEED)
    workers: int = setting(0, "Worker processes (0: one per CPU); the results do not depend on it", low=0, high=256)
    window: int = setting(50, "Moving-average window of the figures and width of the t-test windows [trials]", low=1, high=100_000)
    alpha: float = setting(0.05, "Significance level of the t-tests", low=1e-6, high=0.5)
    alternative: str = setting(
        "one-sided", "Sidedness of the comparison t-tests (one-sided: first algorithm better)", choices=("one-sided", "two-sided")
    )

    def __post_init__(self) -> None:
        validate(self, "experiment config: ")
        algorithms = self.algorithm_list()
        if not algorithms or len(set(algorithms)) != len(algorithms) or not set(algorithms) <= set(LEARNING):
            raise ValueError(
                f"experiment config: algorithms = {self.algorithms!r}: expected distinct names of {', '.join(LEARNING)}"
            )

    def algorithm_list(self) -> tuple[str, ...]:
        """The learning algorithms, in the canonical order q, haql, cbhaql."""
        named = [a.strip() for a in self.algorithms.split(",") if a.strip()]
        return tuple(sorted(named, key=lambda a: LEARNING.index(a) if a in LEARNING else len(LEARNING)))


#: The named configurations of ``--preset``.
PRESETS = {
    "paper": ExperimentConfig(),
    "small": ExperimentConfig(sessions=4, trials=60, evaluation_trials=20, cbr_trials=40, window=10),
    "paper-no-wrong": ExperimentConfig(algorithms=",".join(registry.PAPER_LEARNERS)),
}


class MixedHeuristic:
    """The heuristic of each field's algorithm, for one team over fields of several algorithms."""

    def __init__(self, algorithm_of_field: Sequence[str], tracker: TeamCaseTracker | None) -> None:
        kinds = np.array([registry.BY_NAME[a].heuristic for a in algorithm_of_field])
        providers = {registry.BY_NAME[a].heuristic: registry.BY_NAME[a].provider(tracker) for a in algorithm_of_field}
        self._groups = [(kinds == kind, provider) for kind, provider in providers.items() if kind != NONE]

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        out = NoHeuristic().suggest(obs, robot, fields)
        for mask, provider in self._groups:
            rows = np.flatnonzero(mask[fields])
            if len(rows):
                out[rows] = provider.suggest(obs, robot, fields[rows])
        return out


@dataclasses.dataclass(frozen=True)
class Job:
    """A share of the work for one worker process: some algorithms (or the baselines) on some sessions."""

    algorithms: tuple[str, ...]  # learning algorithms, or BASELINES
    sessions: tuple[int, ...]
    baseline_trials: tuple[int, ...] = ()  # per session, for the baselines


def baseline_trials_per_session(total: int, sessions: int) -> list[int]:
    """``total`` trials spread over ``sessions`` fields: the first ``total % sessions`` get one more."""
    base, extra = divmod(total, sessions)
    return [base + (1 if s < extra else 0) for s in range(sessions)]


def _chunks(sessions: Sequence[int], parts: int) -> list[tuple[int, ...]]:
    sessions = tuple(sessions)
    parts = max(1, min(parts, len(sessions)))
    bounds = np.linspace(0, len(sessions), parts + 1).round().astype(int)
    return [sessions[bounds[k] : bounds[k + 1]] for k in range(parts)]


def _guided_chunks(sessions: Sequence[int], workers: int) -> list[tuple[int, ...]]:
    """``sessions`` in chunks of a ``2 * workers``-th of those left each (OpenMP's guided schedule): large
    jobs first, one-session ones at the end to even out the workers; one chunk for one worker."""
    sessions, chunks = tuple(sessions), []
    while sessions:
        size = len(sessions) if workers == 1 else -(-len(sessions) // (2 * workers))
        chunks.append(sessions[:size])
        sessions = sessions[size:]
    return chunks


def plan_jobs(config: ExperimentConfig, workers: int, sessions_of: dict[str, tuple[int, ...]] | None = None) -> list[Job]:
    """The jobs, largest first, for a pool of ``workers`` (any plan gives the same numbers).

    ``sessions_of``: the sessions each algorithm still has to play (default: all; the others are
    read from the :mod:`~cbharl_agents.session_cache`); learners with the same sessions to play
    share jobs. The case-based learners' sessions stay together, those of every learner on
    one case base in the same batch (in ``workers // 2`` jobs at most): their
    cost is dominated by one case-tracker call per decision tick of the batch,
    whose price hardly depends on the number of fields, so one batch of all
    their sessions makes the fewest calls. The learners without cases decide in compiled
    code and stop for Python only at resets and new draws, so they split into
    jobs that fill the workers around the case-based job, of fewer sessions the
    fewer are left (:func:`_guided_chunks`), so that the workers end together
    without batches of a field or two (a 1-field batch cost 1.4 s a session, a 5-field one 1.1 s);
    the baselines (a second or two) come last.
    """
    sessions = tuple(range(config.sessions))
    algorithms = config.algorithm_list()
    to_play = {a: sessions for a in algorithms} if sessions_of is None else {a: tuple(sessions_of[a]) for a in algorithms}
    groups: dict[tuple[str | None, tuple[int, ...]], tuple[str, ...]] = {}  # (case base or None, sessions) -> learners
    for a in algorithms:
        if to_play[a]:
            key = (registry.BY_NAME[a].cases if a in CASE_LEARNING else None, to_play[a])
            groups[key] = groups.get(key, ()) + (a,)
    jobs = []
    for cases in (registry.CASES_SHIPPED, registry.CASES_WRONG):  # each case base its own tracker, so its own jobs
        for (on, chunk_of), learners in groups.items():  # one tracker call per tick serves all their fields
            if on == cases:
                jobs += [Job(learners, chunk) for chunk in _chunks(chunk_of, max(1, workers // 2))]
    for (on, chunk_of), learners in groups.items():
        if on is None:
            jobs += [Job(learners, chunk) for chunk in _guided_chunks(chunk_of, workers)]
    per_session = baseline_trials_per_session(config.cbr_trials, config.sessions)
    jobs.append(Job(BASELINES, tuple(sessions), tuple(per_session)))
    return jobs


def _reporter(labels: np.ndarray, report: Callable[[str, int], None] | None):
    if report is None:
        return None

    def on_trials(fields: np.ndarray) -> None:
        names, counts = np.unique(labels[fields], return_counts=True)
        for name, count in zip(names.tolist(), counts.tolist()):
            report(name, count)

    return on_trials


def run_learning(
    config: ExperimentConfig,
    sessions: Sequence[int],
    algorithms: Sequence[str] | None = None,
    sim_config: SimConfig = SimConfig(),
    learner_config: LearnerConfig = LearnerConfig(),
    retriever: Retriever | None = None,
    report: Callable[[str, int], None] | None = None,
    compiled: bool = True,
) -> dict:
    """Train and evaluate ``algorithms`` (default: the config's) on ``sessions``, one batch.

    Returns ``records`` (``{phase: Record}``, one row per field), the field's
    ``algorithm`` and ``session``, and the ``learners``. ``compiled=False``
    makes every decision in Python through the :class:`LearningTeam` (slower,
    the same numbers: for tests).
    """
    algorithms = tuple(config.algorithm_list() if algorithms is None else algorithms)
    algorithm_of_field = [a for a in algorithms for _ in sessions]
    session_of_field = [int(s) for _ in algorithms for s in sessions]
    n = len(session_of_field)
    batch = SoccerBatch(sim_config, config.seed, session_of_field)
    learners = [
        RobotLearner(robot_tables(learner_config, config.seed, session_of_field, robot, algorithm_of_field), robot)
        for robot in range(N_ATTACKERS)
    ]
    tracker = None
    if set(CASE_LEARNING) & set(algorithms):
        if len({registry.BY_NAME[a].cases for a in algorithms if a in CASE_LEARNING}) > 1:
            raise ValueError(f"{', '.join(a for a in algorithms if a in CASE_LEARNING)} use different case bases: run them "
                             "in separate batches")  # fmt: skip
        tracker = TeamCaseTracker(retriever if retriever is not None else Retriever(load_case_base()), n)
    heuristic = MixedHeuristic(algorithm_of_field, tracker)

    def team(learning: bool, policy: int) -> LearningTeam:
        t = LearningTeam(heuristic, learners, tracker)
        t.learning, t.policy = learning, policy
        return t

    full = lambda k: np.full(n, k, dtype=np.int64)  # noqa: E731
    phases = [Phase("train", full(config.trials), team(True, learner_core.POLICY_EQUATION_4), learning=True)]
    phases += [
        Phase(reading, full(config.evaluation_trials), team(False, READING_POLICY[reading]), policy=READING_POLICY[reading])
        for reading in READINGS
    ]
    kind = np.array([registry.BY_NAME[a].heuristic if compiled else KIND_PYTHON for a in algorithm_of_field])
    cases = CaseHeuristic(tracker) if tracker is not None else None
    records = play_phases(batch, phases, learners, kind, cases, _reporter(np.array(algorithm_of_field), report))
    return {"records": records, "algorithm": algorithm_of_field, "session": session_of_field, "learners": learners}


def run_baseline(
    name: str,
    config: ExperimentConfig,
    sessions: Sequence[int],
    trials: Sequence[int],
    sim_config: SimConfig = SimConfig(),
    retriever: Retriever | None = None,
    report: Callable[[str, int], None] | None = None,
) -> Record:
    """``trials[k]`` trials of baseline ``name`` (cbr, random, rule) on session ``sessions[k]``'s field."""
    n = len(sessions)
    batch = SoccerBatch(sim_config, config.seed, sessions)
    team = baseline_team(name, config.seed, sessions, retriever)
    phases = [Phase(name, np.asarray(trials, dtype=np.int64), team)]
    return play_phases(batch, phases, on_trials=_reporter(np.full(n, name), report))[name]


def baseline_team(name: str, run_seed: int, sessions: Sequence[int], retriever: Retriever | None = None):
    """The team of baseline ``name`` (cbr, random, rule) on one field per session."""
    registry.get(name, BASELINES)
    needs_cases = registry.BY_NAME[name].needs_cases
    return make_team(name, run_seed, sessions, retriever=retriever or (Retriever(load_case_base()) if needs_cases else None))


def wrong_case_file(config: ExperimentConfig) -> pathlib.Path:
    """The case file of the algorithms on the wrong case base: the config's, else the shipped wrong case base."""
    return pathlib.Path(config.wrong_case_file) if config.wrong_case_file else default_case_file(WRONG_CASE_FILE_NAME)


def job_case_file(config: ExperimentConfig, algorithms: Sequence[str]) -> pathlib.Path | None:
    """The case file of a job of ``algorithms`` (one case base a job): the wrong one, or None for the shipped one."""
    wrong = [registry.BY_NAME[a].cases == registry.CASES_WRONG for a in algorithms]
    if any(wrong) and not all(wrong):
        raise ValueError(f"algorithms {', '.join(algorithms)} use different case bases: run them in separate jobs")
    return wrong_case_file(config) if any(wrong) else None


def resolve_workers(config: ExperimentConfig) -> int:
    return config.workers if config.workers > 0 else (os.cpu_count() or 1)
