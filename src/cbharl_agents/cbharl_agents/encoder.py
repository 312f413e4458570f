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


def _band(value: np.ndarray, half_extent: float, bands: int) -> np.ndarray:
    """Which of ``bands`` equal bands over [-half_extent, half_extent] holds ``value`` (clamped)."""
    band = np.floor((value + half_extent) / (2 * half_extent) * bands).astype(np.int64)
    return np.clip(band, 0, bands - 1)


def _cell(xy: np.ndarray, x_bands: int, y_bands: int) -> np.ndarray:
    return _band(xy[..., 0], FIELD.half_length, x_bands) * y_bands + _band(xy[..., 1], FIELD.half_width, y_bands)


def encode(obs, robot: int) -> np.ndarray:
    """The state index (``0 .. N_STATES-1``) of attacker ``robot`` on each field of ``obs``."""
    turn = obs.attack_direction.astype(float)[:, None]  # the attack frame: a half-turn for -x
    ball = obs.ball * turn
    me = obs.pos[:, robot] * turn
    mate = obs.pos[:, 1 - robot] * turn
    defender = obs.pos[:, 2] * turn
    possession = np.where(obs.holder == robot, 0, np.where(obs.holder == 1 - robot, 1, 2))
    dx = defender[:, 0] - ball[:, 0]
    dy = defender[:, 1] - ball[:, 1]
    defender_where = np.where((dx > 0) & (dx <= IN_THE_WAY_DX) & (np.abs(dy) < IN_THE_WAY_DY), 0, np.where(dx > 0, 1, 2))
    features = (
        _cell(ball, BALL_X_BANDS, BALL_Y_BANDS),
        _cell(me, POS_X_BANDS, POS_Y_BANDS),
        _cell(mate, POS_X_BANDS, POS_Y_BANDS),
        possession,
        defender_where,
    )
    return np.ravel_multi_index(features, _SIZES)
