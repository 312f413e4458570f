"""One attacker's player for a learner node (``B = 1``): its settings, decisions and statistics.

The learner node (:mod:`cbharl_agents.ros.learner_node`) turns messages into calls of
:class:`RobotAgent`; the agent makes exactly the calls the in-process team
(:mod:`cbharl_agents.teams`) makes for that robot, so that a lockstep run through the
ROS graph equals :func:`cbharl_agents.teams.play` of the same seed and session:

* the tables come from :func:`cbharl_agents.teams.robot_tables` for ``[session]``;
* ``q`` and ``haql`` ask the same heuristic providers (:mod:`cbharl_agents.heuristics`);
  ``cbhaql`` gets its robot's suggestion from the retrieval node, which asks the
  team's :class:`~cbharl_cbr.tracker.TeamCaseTracker` exactly as
  :class:`~cbharl_agents.heuristics.CaseHeuristic` does (one robot's mask);
* ``cbr`` decides with :func:`cbharl_cbr.policy.cbr_actions` itself, fed the
  service's suggestion instead of a local tracker (:class:`AnsweredSuggestion`);
* rewards come with the states: a decision's reward is the difference of the
  FieldState's ``trial_return`` (the simulator's sum of the team reward) between
  it and the next decision or the trial's end, so a state the node never saw loses
  no reward; the terminal update bootstraps only after a timeout (all in
  :meth:`~cbharl_agents.learner.RobotLearner.decide` and ``end_trial``, as in process).

Pure Python + numpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cbharl_agents import algorithms
from cbharl_agents.learner import LearnerConfig, RobotLearner
from cbharl_agents.teams import robot_tables
from cbharl_cbr.policy import cbr_actions
from cbharl_cbr.tracker import NO_SUGGESTION
from cbharl_sim.seeding import MAX_SEED
from cbharl_framework.settings import setting
from cbharl_sim.soccer import Observation
from cbharl_sim.vocabulary import N_ATTACKERS, Outcome

@dataclasses.dataclass(frozen=True)
class LearnerNodeSettings:
    """How a learner node plays (ROS parameters of node ``learner``, besides :class:`LearnerConfig`)."""

    algorithm: str = setting(
        "cbhaql", "; ".join(f"{a}: {algorithms.BY_NAME[a].description}" for a in algorithms.GRAPH),
        choices=algorithms.GRAPH, read_only=True,
    )  # fmt: skip
    seed: int = setting(0, "Run seed: the robot's Q initialisation and exploration streams", low=0, high=MAX_SEED, read_only=True)
    session: int = setting(0, "Session number, the second part of every stream's seed", low=0, high=1_000_000, read_only=True)
    mode: str = setting(
        "lockstep",
        "Must equal the simulator's. lockstep: hold each command until the team's case suggestion comes (deterministic); "
        "realtime: a late suggestion means no case for that decision (retrieval_timeout)",
        choices=("realtime", "lockstep"), read_only=True,
    )  # fmt: skip
    retrieval_timeout: float = setting(
        0.05, "realtime only: decide without a case if the team's suggestion (/case_suggestion) has not come after this long [s]",
        low=0.001, high=10.0,
    )
    retry_period: float = setting(
        1.0, "lockstep only: without the team's suggestion after this long, ask /retrieve_case (again every this long) [s]",
        low=0.05, high=60.0,
    )
    command_resend_period: float = setting(
        0.5, "Send a command again if the simulator still shows its decision this long after the send (a lost command) [s]",
        low=0.05, high=60.0,
    )
    checkpoint_dir: str = setting("", "Folder of this robot's checkpoint <robot>.ckpt; empty: no checkpoints", read_only=True)
    checkpoint_every: int = setting(
        0, "Save a checkpoint every this many finished trials (0: only at shutdown)", low=0, high=10_000_000
    )
    resume: bool = setting(
        False, "Load <checkpoint_dir>/<robot>.ckpt at start (refused if corrupt or made for another run)", read_only=True
    )


@dataclasses.dataclass
class TrialStats:
    """What a :class:`RobotAgent` counts during one trial (the LearningStats message)."""

    decisions: int = 0
    updates: int = 0
    abs_td_sum: float = 0.0
    heuristic_decisions: int = 0
    suggestions_followed: int = 0
    retrieval_requests: int = 0
    cases_found: int = 0
    retrieval_timeouts: int = 0
    retrieval_retries: int = 0
    trial_return: float = 0.0
    outcome: int = int(Outcome.NONE)
    # Wall-clock timing, for the graph's latency breakdown (filled in by the node).
    decision_seconds: float = 0.0  # summed: state received -> command published
    retrieval_seconds: float = 0.0  # summed: state received -> the team's suggestion received
    retrieval_answers: int = 0

    @property
    def mean_abs_td_error(self) -> float:
        return self.abs_td_sum / self.updates if self.updates else 0.0


class AnsweredSuggestion:
    """A stand-in for the team's tracker that gives one robot the retrieval service's answer.

    :func:`cbharl_cbr.policy.cbr_actions` asks its tracker ``suggest(obs, robots)``;
    this answers with ``action`` (``-1``: none) for ``robot`` on field 0.
    """

    def __init__(self, robot: int, action: int) -> None:
        self.robot = robot
        self.action = int(action)

    def suggest(self, obs, robots) -> np.ndarray:
        suggestion = np.full((len(obs.ball), N_ATTACKERS), NO_SUGGESTION, dtype=np.int64)
        suggestion[0, self.robot] = self.action if np.asarray(robots)[0, self.robot] else NO_SUGGESTION
        return suggestion


class RobotAgent:
    """Attacker ``robot``'s player on one field: decisions, terminal updates, per-trial statistics."""

    _FIELD = np.zeros(1, dtype=np.int64)

    def __init__(self, algorithm: str, robot: int, config: LearnerConfig, seed: int, session: int) -> None:
        self.spec = algorithms.get(algorithm, algorithms.GRAPH)
        if robot not in range(N_ATTACKERS):
            raise ValueError(f"robot {robot} is not an attacker (0..{N_ATTACKERS - 1})")
        self.algorithm = algorithm
        self.robot = robot
        self.config = config
        self.seed = int(seed)
        self.session = int(session)
        self.learner: RobotLearner | None = None
        if self.spec.learns:
            self.learner = RobotLearner(robot_tables(config, seed, [session], robot, [algorithm]), robot)
        # A case-based heuristic's suggestion comes from the retrieval service, with the state.
        self._heuristic = self.spec.provider() if self.spec.learns and not self.spec.needs_cases else None
        self.trials = 0  # trials finished (terminal update made), resumes included
        self.stats = TrialStats()

    @property
    def needs_cases(self) -> bool:
        """Whether each decision needs the retrieval service's suggestion first."""
        return self.spec.needs_cases

    @property
    def in_trial(self) -> bool:
        """Whether a decision of the current trial awaits its update (a terminal state is due)."""
        pending = self.learner is not None and bool(self.learner.pending_state[0] >= 0)
        return pending or self.stats.decisions > 0

    def decide(self, obs, case_suggestion: int = NO_SUGGESTION) -> int:
        """The robot's action in ``obs`` (B = 1), where it must decide.

        ``case_suggestion`` is the retrieval service's action for this robot (cbhaql,
        cbr; ``-1``: none); the other algorithms ignore it.
        """
        robot, stats = self.robot, self.stats
        if not self.spec.learns:  # cbr
            deciding = np.zeros((1, N_ATTACKERS), dtype=bool)
            deciding[0, robot] = True
            suggested = int(case_suggestion)
            action = int(cbr_actions(AnsweredSuggestion(robot, suggested), obs, deciding)[0, robot])
        else:
            if self._heuristic is not None:
                suggested = int(self._heuristic.suggest(obs, robot, self._FIELD)[0])
            else:
                suggested = int(case_suggestion)
            learner = self.learner
            updating = bool(learner.pending_state[0] >= 0)
            action = int(learner.decide(obs, self._FIELD, np.array([suggested], dtype=np.int64))[0])
            if updating:
                stats.updates += 1
                stats.abs_td_sum += abs(float(learner.last_td[0]))
        stats.decisions += 1
        if suggested != NO_SUGGESTION:
            stats.heuristic_decisions += 1
            stats.suggestions_followed += int(action == suggested)
        return action

    def end_trial(self, obs) -> TrialStats:
        """The terminal update at a trial's last state ``obs``; returns the trial's statistics and starts new ones."""
        stats = self.stats
        learner = self.learner
        if learner is not None:
            updating = bool(learner.pending_state[0] >= 0)
            learner.end_trial(obs, self._FIELD)
            if updating:
                stats.updates += 1
                stats.abs_td_sum += abs(float(learner.last_td[0]))
        stats.trial_return = float(obs.trial_return[0])
        stats.outcome = int(obs.outcome[0])
        self.trials += 1
        self.stats = TrialStats()
        return stats

    def abandon_trial(self) -> None:
        """Forget the current trial without an update (its end was never seen: a restarted simulator)."""
        if self.learner is not None:
            self.learner.forget_trial()
        self.stats = TrialStats()

    def warm_up(self) -> None:
        """Load the compiled kernels (encoder, choice, update) on a throwaway agent, so the first real decision is not slow."""
        dummy = RobotAgent(self.algorithm, self.robot, self.config, 0, 0)
        obs = Observation.still()
        dummy.decide(obs)
        dummy.decide(obs)
        obs.outcome[:] = int(Outcome.OUT)
        obs.done[:] = True
        dummy.end_trial(obs)

    @property
    def exploration(self) -> float:
        return self.learner.tables.config.exploration if self.learner is not None else 0.0
