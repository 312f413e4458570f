"""The heuristic providers: the only thing that tells Q-learning, HAQL and CB-HAQL apart.

A provider names, for a robot deciding on some fields, the action the heuristic
suggests there (``pi_H(s)`` of equation 5), or -1 for none (H = 0):

* ``q``: :class:`NoHeuristic`, plain Q-learning;
* ``haql``: :class:`RuleHeuristic`, the paper's rule "if holding the ball, go to
  the opponents' goal" (:data:`cbharl_sim.vocabulary.HAQL_RULE_ACTION`), not
  taking the opponents into account;
* ``cbhaql``: :class:`CaseHeuristic`, the next action of the team's active case
  (Table 3), from a :class:`cbharl_cbr.tracker.TeamCaseTracker` shared by both
  robots of a field.

Pure Python + numpy + numba.
"""

from __future__ import annotations

import numba
import numpy as np

from cbharl_sim.vocabulary import HAQL_RULE_ACTION

_RULE_ACTION = int(HAQL_RULE_ACTION)


# Not cached: numba would keep the action code it compiled in after a change of the vocabulary.
@numba.njit
def rule_suggestion(holder, robot):
    """HAQL's rule for attacker ``robot`` when ``holder`` holds the ball (-1: nobody): its action, or -1 (none).

    :class:`RuleHeuristic` and the experiment engine's compiled loop both ask it.
    """
    return _RULE_ACTION if holder == robot else -1


class NoHeuristic:
    """Q-learning: never a suggestion."""

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        return np.full(len(fields), -1, dtype=np.int64)


class RuleHeuristic:
    """HAQL: dribble to the goal whenever holding the ball."""

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        return np.array([rule_suggestion(int(h), int(robot)) for h in obs.holder[fields]], dtype=np.int64)


class CaseHeuristic:
    """CB-HAQL: the robot's next action in the team's active case (one per decision)."""

    def __init__(self, tracker) -> None:
        self.tracker = tracker

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        asking = np.zeros((len(obs.ball), 2), dtype=bool)
        asking[fields, robot] = True
        return self.tracker.suggest(obs, asking)[fields, robot]
