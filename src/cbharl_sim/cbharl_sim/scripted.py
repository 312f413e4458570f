"""The scripted attacker: the HAQL rule's play with the ball, and the plainest play without it.

``holder_play`` is the paper's HAQL rule as a whole play ("if holding the ball, go
to the opponents' goal", section 6): DRIBBLE_TO_GOAL until the ball is within
:data:`~cbharl_sim.vocabulary.RULE_KICK_DISTANCE` of the attacked goal's centre,
then KICK_TO_GOAL; the opponents are not taken into account. It is the one
definition the HAQL heuristic (:func:`cbharl_agents.heuristics.rule_suggestion`),
the experiment engine's compiled loop and the "rule alone" baseline use.

:func:`scripted_actions` adds the plainest play without the ball (SUPPORT while the
teammate holds it, GET_BALL otherwise): the player of the scripted attacker nodes
(:mod:`cbharl_sim.ros.scripted_attacker_node`), the CBR team's default where no case step applies, and the "HAQL
rule alone" row of the experiment. Every action it names is available
(:mod:`cbharl_sim.availability`).
"""

from __future__ import annotations

import math

import numpy as np

from cbharl_framework.compiled import njit
from cbharl_sim.config import FIELD
from cbharl_sim.vocabulary import HAQL_RULE_ACTION, HAQL_RULE_SHOT, RULE_KICK_DISTANCE, Action

_DRIBBLE, _SHOT = int(HAQL_RULE_ACTION), int(HAQL_RULE_SHOT)
_HALF_LENGTH = FIELD.half_length


@njit
def holder_play(ball_x, ball_y, attack_direction, kick_distance=RULE_KICK_DISTANCE):
    """The HAQL rule's action for the ball holder: dribble to the goal, shoot when within range.

    ``kick_distance`` other than the rule's own is for probes only (``tools/diagnose.py rule-range``).
    """
    to_goal = math.hypot(ball_x - _HALF_LENGTH * attack_direction, ball_y)
    return _SHOT if to_goal <= kick_distance else _DRIBBLE


def scripted_actions(
    ball: np.ndarray, holder: np.ndarray, attack_direction: np.ndarray, kick_distance: float = RULE_KICK_DISTANCE
) -> np.ndarray:
    """The scripted action of each attacker, ``(B, 2)``, for ball ``(B, 2)`` and holder ``(B,)``."""
    ball = np.asarray(ball, dtype=float)
    directions = np.asarray(attack_direction)
    with_ball = np.array([holder_play(x, y, float(d), kick_distance) for (x, y), d in zip(ball, directions)], dtype=np.int64)
    me = np.arange(2)
    holds = np.asarray(holder)[:, None] == me
    mate_holds = np.asarray(holder)[:, None] == me[::-1]
    return np.where(holds, with_ball[:, None], np.where(mate_holds, Action.SUPPORT, Action.GET_BALL)).astype(np.int64)
