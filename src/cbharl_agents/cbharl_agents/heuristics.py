"""The heuristic providers: the only thing that tells Q-learning, HAQL and CB-HAQL apart.

A provider names, for a robot deciding on some fields, the action the heuristic
suggests there (``pi_H(s)`` of equation 5), or -1 for none (H = 0):

* ``q``: :class:`NoHeuristic`, plain Q-learning;
* ``haql``: :class:`RuleHeuristic`, the paper's rule "if holding the ball, go to
  the opponents' goal", not taking the opponents into account, as a whole play:
  dribble towards the goal, shoot when within range
  (:func:`cbharl_sim.scripted.holder_play`);
* ``cbhaql``: :class:`CaseHeuristic`, the next action of the team's active case
  (Table 3), from a :class:`cbharl_cbr.tracker.TeamCaseTracker` shared by both
  robots of a field.

Each provider has a kind (:data:`NONE`, :data:`RULE`, :data:`CASES`): the
algorithms' records (:mod:`cbharl_agents.algorithms`) name it, and the
experiment engine's compiled loop decides by it (the rule in compiled code, the
cases from the tracker's answer).

Pure Python + numpy + numba.
"""

from __future__ import annotations

import numpy as np

from cbharl_framework.compiled import njit
from cbharl_sim.scripted import holder_play

#: The providers' kinds.
NONE, RULE, CASES = 0, 1, 2


@njit
def rule_suggestion(ball, holder, attack_direction, i, robot):
    """HAQL's rule for attacker ``robot`` on field ``i``: the holder's play, or -1 (none) without the ball.

    :class:`RuleHeuristic` and the experiment engine's compiled loop both ask it.
    """
    if holder[i] != robot:
        return -1
    return holder_play(ball[i, 0], ball[i, 1], float(attack_direction[i]))


class NoHeuristic:
    """Q-learning: never a suggestion."""

    kind = NONE

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        return np.full(len(fields), -1, dtype=np.int64)


class RuleHeuristic:
    """HAQL: whenever holding the ball, dribble to the goal and shoot when within range."""

    kind = RULE

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        ball, holder, direction = np.asarray(obs.ball), np.asarray(obs.holder), np.asarray(obs.attack_direction)
        return np.array([rule_suggestion(ball, holder, direction, int(i), int(robot)) for i in fields], dtype=np.int64)


class CaseHeuristic:
    """CB-HAQL: the robot's next action in the team's active case (one per decision)."""

    kind = CASES

    def __init__(self, tracker) -> None:
        self.tracker = tracker

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        deciding = np.zeros((len(fields), 2), dtype=bool)
        deciding[:, robot] = True
        return self.suggest_team(obs, fields, deciding)[:, robot]

    def suggest_team(self, obs, fields: np.ndarray, deciding: np.ndarray) -> np.ndarray:
        """Both robots at once, ``(len(fields), 2)``, for the robots ``deciding`` (the tracker allows it)."""
        asking = np.zeros((len(obs.ball), 2), dtype=bool)
        asking[fields] = deciding
        return self.tracker.suggest(obs, asking)[fields]


def provider(kind: int, tracker=None):
    """A provider of ``kind`` (``tracker``: the team's case tracker, which :data:`CASES` needs)."""
    if kind == CASES:
        if tracker is None:
            raise ValueError("the case-based heuristic needs the team's case tracker")
        return CaseHeuristic(tracker)
    return {NONE: NoHeuristic, RULE: RuleHeuristic}[kind]()
