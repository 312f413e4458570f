"""The learners' state: a documented, frozen discretisation of what a robot sees.

The paper does not publish its state encoding (domain notes, "Learning"). Everything
is read in the *attack frame* (the field turned so that the attacked goal is at
+x), so one table serves both attack directions.

Design (decided before any learning row was looked at, then frozen). The
criterion is the paper's protocol: a table must be *learnable in 1000 trials*, so
most visited (state, action) pairs get tens of updates. The first encoding (ball
in 18 cells, each attacker in 9, possession, defender: 13,122 states) failed it:
each table visited about 935 states, with about 3 updates per visited (state,
action) pair in 1000 trials, too few for any learned value to move off its random
initialisation. This one keeps only what a robot must tell apart to choose its
action, from soccer sense:

==============  ======  ============================================================
feature         values  cells
==============  ======  ============================================================
possession      5       :class:`~cbharl_sim.vocabulary.Possession`: I hold the ball, my
                        teammate does, it is free and I am nearer to where it will be
                        in 1 s (lying still, or rolling to me), it is free and my
                        teammate is nearer. It decides which actions are available
                        (:mod:`cbharl_sim.availability`), so they are a function of
                        the state
ball to goal    4       distance of the ball to the attacked goal's centre: within the
                        rule's kick range (< 1.5 m, ``RULE_KICK_DISTANCE``), 1.5-2.5 m,
                        2.5-3.5 m (the centre spot is 2.7 m away), beyond 3.5 m
ball side       3       the ball's y: left of -0.6 m, within 0.6 m of the goal's axis
                        (the goal is 0.8 m wide), right of +0.6 m; where a shot can go
teammate        2       whether my teammate is nearer the goal than the ball (open
                        ahead for a pass) or not
defender        3       where the defender is, relative to the ball: 0 "in the way"
                        (0 < dx <= 1.0 m towards the goal and |dy| < 0.5 m), 1 ahead of
                        the ball but aside, 2 level with or behind it
==============  ======  ============================================================

``N_STATES = 5 * 4 * 3 * 2 * 3 = 360``; a Q-table has 2,880 float64 entries (23 KB).
With about 10-20 decisions per robot and trial, 1000 trials give tens of updates
per visited pair. The experiment prints the visit statistics
(:func:`cbharl_agents.learner.visit_statistics`) beside Table 4.

Pure Python + numpy + numba.
"""

from __future__ import annotations

import math

import numpy as np

from cbharl_sim.availability import MASK_OF_POSSESSION, possession
from cbharl_framework.compiled import njit
from cbharl_sim.config import FIELD
from cbharl_sim.vocabulary import N_POSSESSIONS, RULE_KICK_DISTANCE

#: Upper edges of the ball-to-goal distance bands [m] (the last band is open).
GOAL_DISTANCE_EDGES = (RULE_KICK_DISTANCE, 2.5, 3.5)
SIDE_HALF_WIDTH = 0.6  # the central band of the ball's y [m]
IN_THE_WAY_DX, IN_THE_WAY_DY = 1.0, 0.5
DEFENDER_VALUES = 3  # in the way, ahead aside, level or behind

#: The number of values of each feature, in the order they make the state index (possession first).
FEATURE_SIZES = (N_POSSESSIONS, len(GOAL_DISTANCE_EDGES) + 1, 3, 2, DEFENDER_VALUES)
N_STATES = int(np.prod(FEATURE_SIZES))
_EDGES = np.array(GOAL_DISTANCE_EDGES)
HALF_LENGTH = FIELD.half_length


@njit
def encode_one(ball, ball_vel, pos, holder, attack_direction, i, robot):
    """The state index of attacker ``robot`` on field ``i`` of these arrays (an observation's)."""
    turn = float(attack_direction[i])  # the attack frame: a half-turn for -x
    bx, by = ball[i, 0] * turn, ball[i, 1] * turn
    to_goal = math.hypot(bx - HALF_LENGTH, by)
    distance = 0
    while distance < len(_EDGES) and to_goal >= _EDGES[distance]:
        distance += 1
    side = 0 if by < -SIDE_HALF_WIDTH else (2 if by > SIDE_HALF_WIDTH else 1)
    mx, my = pos[i, 1 - robot, 0] * turn, pos[i, 1 - robot, 1] * turn
    mate_ahead = 1 if math.hypot(mx - HALF_LENGTH, my) < to_goal else 0
    dx = pos[i, 2, 0] * turn - bx
    dy = pos[i, 2, 1] * turn - by
    if 0 < dx <= IN_THE_WAY_DX and abs(dy) < IN_THE_WAY_DY:
        defender = 0
    elif dx > 0:
        defender = 1
    else:
        defender = 2
    state = possession(ball, ball_vel, pos, holder, i, robot)
    sizes = FEATURE_SIZES
    for feature, size in ((distance, sizes[1]), (side, sizes[2]), (mate_ahead, sizes[3]), (defender, sizes[4])):
        state = state * size + feature
    return state


@njit
def _encode_all(ball, ball_vel, pos, holder, attack_direction, robot, out):
    for i in range(ball.shape[0]):
        out[i] = encode_one(ball, ball_vel, pos, holder, attack_direction, i, robot)


def state_masks() -> np.ndarray:
    """``(N_STATES,)``: the bit mask of the actions available in each state (its possession, the first feature)."""
    return MASK_OF_POSSESSION[np.arange(N_STATES) // (N_STATES // N_POSSESSIONS)]


def encode(obs, robot: int) -> np.ndarray:
    """The state index (``0 .. N_STATES-1``) of attacker ``robot`` on each field of ``obs``."""
    out = np.empty(len(obs.ball), dtype=np.int64)
    _encode_all(obs.ball, obs.ball_vel, obs.pos, obs.holder, obs.attack_direction, robot, out)
    return out
