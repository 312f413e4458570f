"""A scripted attacker policy: go to the ball, dribble towards the goal, kick.

A fixed reference player (no learning, no cases), used by the first ``make run``
and by tests that need plausible play. Vectorised over fields and attackers.
"""

from __future__ import annotations

import numpy as np

from cbharl_sim.config import FIELD
from cbharl_sim.vocabulary import Action

#: Kick when the ball is this close to the attacked goal's centre [m].
KICK_DISTANCE = 1.5


def scripted_actions(ball: np.ndarray, holder: np.ndarray, attack_direction: np.ndarray) -> np.ndarray:
    """The scripted action of each attacker, ``(B, 2)``, for ball ``(B, 2)`` and holder ``(B,)``."""
    goal_x = FIELD.half_length * np.asarray(attack_direction, dtype=float)
    near_goal = np.hypot(ball[:, 0] - goal_x, ball[:, 1]) <= KICK_DISTANCE
    with_ball = np.where(near_goal, Action.KICK_TO_GOAL, Action.DRIBBLE_TO_GOAL)
    me = np.arange(2)
    holds = holder[:, None] == me
    mate_holds = holder[:, None] == me[::-1]
    return np.where(holds, with_ball[:, None], np.where(mate_holds, Action.SUPPORT, Action.GET_BALL)).astype(np.int64)
