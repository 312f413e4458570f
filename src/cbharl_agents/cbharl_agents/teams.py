"""Teams of two attackers over ``B`` fields, and the in-process loop that plays them.

A team turns observations into commands (:meth:`act`) and hears the end of each
trial (:meth:`end_trial`), in exactly the order the ROS graph gives them to the
learner nodes: at a decision tick each deciding robot updates its previous
decision (on the reward since, from the observation's ``trial_return``) and
chooses; at a trial's terminal state each robot makes its terminal update. :func:`play` runs
a team on a :class:`~cbharl_sim.soccer.SoccerBatch`: the experiment engine and
the lockstep-equivalence test both use it.

Algorithms (:mod:`cbharl_agents.algorithms`): the learners ``q``, ``haql``,
``cbhaql`` and their lambda variants (one :class:`LearningTeam`, their records'
heuristic providers and update rules) and
the teams that do not learn: ``cbr`` (:class:`CBRTeam`) and the experiment's two
baselines the paper does not have, :class:`RandomTeam` and :class:`RuleTeam`.
Pure Python + numpy.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from cbharl_agents import algorithms, encoder, heuristics
from cbharl_agents.learner import POLICY_EQUATION_4, POLICY_GREEDY, LearnerConfig, QTables, RobotLearner
from cbharl_cbr.policy import cbr_actions
from cbharl_cbr.retrieval import Retriever
from cbharl_cbr.tracker import TeamCaseTracker
from cbharl_sim import availability, scripted, seeding
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import N_ACTIONS, N_ATTACKERS, RULE_KICK_DISTANCE

def robot_tables(
    config: LearnerConfig, run_seed: int, sessions: Sequence[int], robot: int, algorithm_of_table: Sequence[str] | None = None
) -> QTables:
    """The Q-tables of one robot, one per session, each from its session's own streams; table ``k`` learns by the
    update rule of algorithm ``algorithm_of_table[k]`` (default: one-step Q-learning for all)."""
    return QTables(
        config,
        encoder.N_STATES,
        N_ACTIONS,
        [seeding.generator(run_seed, s, seeding.robot_stream(seeding.Stream.Q_INIT, robot)) for s in sessions],
        [seeding.generator(run_seed, s, seeding.robot_stream(seeding.Stream.EXPLORATION, robot)) for s in sessions],
        None if algorithm_of_table is None else [algorithms.get(a).rule for a in algorithm_of_table],
    )


class LearningTeam:
    """Two learners with one heuristic provider: Q-learning, HAQL, CB-HAQL or one of their lambda variants.

    ``learning`` and ``policy`` (``learner.POLICY_*``) select how it plays:
    training (the default: learning, equation 4 with exploration), or
    evaluating a frozen table by one of Table 4's readings: greedy on Q (no
    heuristic, no exploration), as trained (equation 4 with exploration) or
    equation 4 without exploration.
    """

    def __init__(self, heuristic, learners: Sequence[RobotLearner], tracker: TeamCaseTracker | None = None) -> None:
        self.heuristic = heuristic
        self.learners = list(learners)
        self.tracker = tracker
        self.learning = True
        self.policy = POLICY_EQUATION_4

    def act(self, obs, deciding: np.ndarray) -> np.ndarray:
        actions = np.full(deciding.shape, -1, dtype=np.int64)
        for robot, learner in enumerate(self.learners):
            fields = np.flatnonzero(deciding[:, robot])
            if len(fields):
                greedy = self.policy == POLICY_GREEDY
                suggested = np.full(len(fields), -1) if greedy else self.heuristic.suggest(obs, robot, fields)
                actions[fields, robot] = learner.decide(obs, fields, suggested, self.learning, self.policy)
        return actions

    def end_trial(self, obs, fields: np.ndarray) -> None:
        for learner in self.learners:
            learner.end_trial(obs, fields, self.learning)
        if self.tracker is not None:
            self.tracker.end_trial(fields)


class CBRTeam:
    """The paper's CBR row: cases only, with the documented default (:mod:`cbharl_cbr.policy`)."""

    def __init__(self, tracker: TeamCaseTracker) -> None:
        self.tracker = tracker

    def act(self, obs, deciding: np.ndarray) -> np.ndarray:
        return cbr_actions(self.tracker, obs, deciding)

    def end_trial(self, obs, fields: np.ndarray) -> None:
        self.tracker.end_trial(fields)


class RandomTeam:
    """A uniformly random policy over the available actions: each robot of each field draws from its own seeded generator."""

    def __init__(self, generators: Sequence[Sequence[np.random.Generator]]) -> None:
        self.generators = [list(pair) for pair in generators]

    def act(self, obs, deciding: np.ndarray) -> np.ndarray:
        actions = np.full(deciding.shape, -1, dtype=np.int64)
        for field, robot in np.argwhere(deciding):
            choices = np.flatnonzero(availability.action_mask(obs.field(field), robot)[0])
            actions[field, robot] = choices[self.generators[field][robot].integers(len(choices))]
        return actions

    def end_trial(self, obs, fields: np.ndarray) -> None:
        pass


class RuleTeam:
    """The HAQL rule alone: the holder's play of the rule (:func:`cbharl_sim.scripted.holder_play`); without
    the ball, support the teammate holding it, else get the ball (:func:`cbharl_sim.scripted.scripted_actions`).

    ``kick_distance`` other than the rule's own is for probes only (``tools/diagnose.py rule-range``).
    """

    def __init__(self, kick_distance: float = RULE_KICK_DISTANCE) -> None:
        self.kick_distance = kick_distance

    def act(self, obs, deciding: np.ndarray) -> np.ndarray:
        chosen = scripted.scripted_actions(obs.ball, obs.holder, obs.attack_direction, self.kick_distance)
        return np.where(deciding, chosen, -1).astype(np.int64)

    def end_trial(self, obs, fields: np.ndarray) -> None:
        pass


def make_team(
    algorithm: str,
    run_seed: int,
    sessions: Sequence[int],
    learner_config: LearnerConfig = LearnerConfig(),
    retriever: Retriever | None = None,
):
    """The team of ``algorithm`` (a record of :mod:`cbharl_agents.algorithms`) on ``len(sessions)`` fields
    (``retriever``: the case base of an algorithm that needs cases)."""
    spec = algorithms.get(algorithm)
    if spec.needs_cases and retriever is None:
        raise ValueError(f"algorithm {algorithm!r} needs a case retriever")
    tracker = TeamCaseTracker(retriever, len(sessions)) if spec.needs_cases else None
    if not spec.learns:
        return _baseline_team(spec, run_seed, sessions, tracker)
    learners = [
        RobotLearner(robot_tables(learner_config, run_seed, sessions, robot, [algorithm] * len(sessions)), robot)
        for robot in range(N_ATTACKERS)
    ]
    return LearningTeam(spec.provider(tracker), learners, tracker)


def _baseline_team(spec: algorithms.Algorithm, run_seed: int, sessions: Sequence[int], tracker: TeamCaseTracker | None):
    if spec.plays == heuristics.CASES:
        return CBRTeam(tracker)
    if spec.plays == heuristics.NONE:
        return RandomTeam(
            [[seeding.generator(run_seed, s, seeding.robot_stream(seeding.Stream.EXPLORATION, r)) for r in range(N_ATTACKERS)]
             for s in sessions]  # fmt: skip
        )
    return RuleTeam()  # heuristics.RULE


UNTIL_DECISION = 2**31 - 1  # ticks: no limit (a trial's time limit ends it)


def play(
    batch: SoccerBatch,
    team,
    trials: int,
    on_trial_end: Callable[[np.ndarray], None] | None = None,
) -> np.ndarray:
    """Play ``trials`` trials on every field of ``batch``; the outcomes, ``(B, trials)``.

    ``on_trial_end(fields)`` is called after the team's terminal updates, before
    those fields are reset (e.g. to record per-trial statistics).
    """
    n = batch.n_fields
    outcomes = np.zeros((n, trials), dtype=np.int64)
    played = np.zeros(n, dtype=np.int64)
    batch.reset()
    s = batch.s
    obs = s.observation()
    while True:
        deciding = s.must_decide & ~s.done[:, None]
        was_done = s.done.copy()
        # Every tick until the next decision or trial end in one compiled call, as the lockstep simulator node plays.
        batch.step_until_decision(team.act(obs, deciding) if deciding.any() else None, max_ticks=UNTIL_DECISION)
        ended = np.flatnonzero(s.done & ~was_done)
        if len(ended):
            team.end_trial(obs, ended)
            outcomes[ended, played[ended]] = s.outcome[ended]
            played[ended] += 1
            if on_trial_end is not None:
                on_trial_end(ended)
            again = ended[played[ended] < trials]
            if len(again):
                batch.reset(again)
            if (played >= trials).all():
                return outcomes
