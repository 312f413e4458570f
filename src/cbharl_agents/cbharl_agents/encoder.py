"""The learners' state: a documented, frozen discretisation of what a robot sees.

The paper does not publish its state encoding (domain notes, "Learning"); this is
ours, designed once from the task and frozen before any learning run (changing
it is a re-calibration, to be reported as such). Everything is read in the
*attack frame* (the field turned so that the attacked goal is at +x), so one
table serves both attack directions.

Features of the state of robot ``r`` (``me``) on a field:

=============  =======  ==========================================================
feature        values   cells
=============  =======  ==========================================================
ball           6 x 3    x in 6 bands of 0.9 m over the 5.4 m length, y in 3 bands
                        of 1.2 m over the 3.6 m width (ball outside the lines: the
                        nearest band)
me             3 x 3    my position: x in 3 bands of 1.8 m, y in 3 bands of 1.2 m
teammate       3 x 3    the teammate's position, same cells
possession     3        0: I hold the ball, 1: my teammate does, 2: nobody
defender       3        where the defender is, relative to the ball: 0 "in the
                        way" (0 < dx <= 1.0 m towards the goal and |dy| < 0.5 m),
                        1 ahead of the ball but aside, 2 level with or behind it
=============  =======  ==========================================================

``N_STATES = 18 * 9 * 9 * 3 * 3 = 13,122`` states; with the 8 actions a Q-table
has 104,976 float64 entries: **840 KB per robot**. The paper's experiment (25
sessions x 3 algorithms x 2 robots = 150 tables) holds 126 MB of tables, well
inside the 4 GiB budget.

Pure Python + numpy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from cbharl_sim.config import FIELD

BALL_X_BANDS, BALL_Y_BANDS = 6, 3
POS_X_BANDS, POS_Y_BANDS = 3, 3
POSSESSION_VALUES = 3  # me, teammate, nobody
DEFENDER_VALUES = 3  # in the way, ahead aside, level or behind
IN_THE_WAY_DX, IN_THE_WAY_DY = 1.0, 0.5

_SIZES = (
    BALL_X_BANDS * BALL_Y_BANDS,
    POS_X_BANDS * POS_Y_BANDS,
    POS_X_BANDS * POS_Y_BANDS,
    POSSESSION_VALUES,
    DEFENDER_VALUES,
)
N_STATES = int(np.prod(_SIZES))
HALF_LENGTH, HALF_WIDTH = FIELD.half_length, FIELD.half_width


@numba.njit(cache=True)
def _band(value: float, half_extent: float, bands: int) -> int:
    """Which of ``bands`` equal bands over [-half_extent, half_extent] holds ``value`` (clamped)."""
    band = int(math.floor((value + half_extent) / (2 * half_extent) * bands))
    return min(max(band, 0), bands - 1)


@numba.njit(cache=True)
def _encode(ball, pos, holder, attack_direction, robot, out):
    hl, hw = HALF_LENGTH, HALF_WIDTH
    for i in range(ball.shape[0]):
        turn = float(attack_direction[i])  # the attack frame: a half-turn for -x
        bx, by = ball[i, 0] * turn, ball[i, 1] * turn
        ball_cell = _band(bx, hl, BALL_X_BANDS) * BALL_Y_BANDS + _band(by, hw, BALL_Y_BANDS)
        me = _band(pos[i, robot, 0] * turn, hl, POS_X_BANDS) * POS_Y_BANDS + _band(pos[i, robot, 1] * turn, hw, POS_Y_BANDS)
        mate = _band(pos[i, 1 - robot, 0] * turn, hl, POS_X_BANDS) * POS_Y_BANDS + _band(
            pos[i, 1 - robot, 1] * turn, hw, POS_Y_BANDS
        )
        possession = 0 if holder[i] == robot else (1 if holder[i] == 1 - robot else 2)
        dx = pos[i, 2, 0] * turn - bx
        dy = pos[i, 2, 1] * turn - by
        if 0 < dx <= IN_THE_WAY_DX and abs(dy) < IN_THE_WAY_DY:
            defender = 0
        elif dx > 0:
            defender = 1
        else:
            defender = 2
        state = ball_cell
        for feature, size in ((me, _SIZES[1]), (mate, _SIZES[2]), (possession, _SIZES[3]), (defender, _SIZES[4])):
            state = state * size + feature
        out[i] = state


def encode(obs, robot: int) -> np.ndarray:
    """The state index (``0 .. N_STATES-1``) of attacker ``robot`` on each field of ``obs``."""
    out = np.empty(len(obs.ball), dtype=np.int64)
    _encode(obs.ball, obs.pos, obs.holder, obs.attack_direction, robot, out)
    return out
