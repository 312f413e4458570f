"""Which actions an attacker may choose now: :data:`cbharl_sim.vocabulary.ACTION_PRECONDITION`, applied.

The one place the preconditions are applied. An attacker's :class:`~cbharl_sim.vocabulary.Possession`
follows from the ball, the robots' positions and the holder; the actions it may
choose are the ones whose precondition lists that possession, as a bit mask
(bit ``a`` set: action ``a`` is available). The learners' choice and update, the
HAQL rule, the case tracker and the simulator node all ask these functions; the
learners' state (:mod:`cbharl_agents.encoder`) holds the possession, so the
available actions are a function of the state.

Pure Python + numpy + numba.
"""

from __future__ import annotations

import math

import numpy as np

from cbharl_framework.compiled import njit
from cbharl_sim.vocabulary import ACTION_PRECONDITION, N_ACTIONS, N_POSSESSIONS, Action, Possession

#: ``MASK_OF_POSSESSION[p]``: the bit mask of the actions available in possession ``p``.
MASK_OF_POSSESSION = np.array(
    [sum(1 << int(a) for a in Action if p in ACTION_PRECONDITION[a]) for p in range(N_POSSESSIONS)], dtype=np.int64
)
MINE, MATE, FREE_NEAREST, FREE_COMING, FREE_FARTHER = (int(p) for p in Possession)


#: A free ball is the attacker's nearer to where the ball will be this long from now [s] (its
#: velocity extrapolated): a pass in flight is the receiver's, not the passer's.
LOOKAHEAD = 1.0
#: A free ball slower than this [m/s] lies still: nobody can wait for it to come.
ROLLING_SPEED = 0.1


@njit
def possession(ball, ball_vel, pos, holder, i, robot):
    """Attacker ``robot``'s :class:`~cbharl_sim.vocabulary.Possession` on field ``i``."""
    if holder[i] == robot:
        return MINE
    if holder[i] == 1 - robot:
        return MATE
    x = ball[i, 0] + ball_vel[i, 0] * LOOKAHEAD
    y = ball[i, 1] + ball_vel[i, 1] * LOOKAHEAD
    mine = math.hypot(pos[i, robot, 0] - x, pos[i, robot, 1] - y)
    mate = math.hypot(pos[i, 1 - robot, 0] - x, pos[i, 1 - robot, 1] - y)
    if not (mine < mate or (mine == mate and robot == 0)):
        return FREE_FARTHER
    vx, vy = ball_vel[i, 0], ball_vel[i, 1]
    towards_me = vx * (pos[i, robot, 0] - ball[i, 0]) + vy * (pos[i, robot, 1] - ball[i, 1]) > 0
    return FREE_COMING if towards_me and math.hypot(vx, vy) > ROLLING_SPEED else FREE_NEAREST


@njit
def mask_of(possession_value):
    """The bit mask of the actions available in a possession."""
    return MASK_OF_POSSESSION[possession_value]


@njit
def available_mask(ball, ball_vel, pos, holder, i, robot):
    """The bit mask of the actions attacker ``robot`` may choose on field ``i``."""
    return MASK_OF_POSSESSION[possession(ball, ball_vel, pos, holder, i, robot)]


@njit
def is_available(mask, action):
    return action >= 0 and (mask >> action) & 1 == 1


def masks(obs, robot: int) -> np.ndarray:
    """``(B,)`` bit masks of the actions attacker ``robot`` may choose on each field of ``obs``."""
    ball, ball_vel, pos, holder = (np.asarray(a) for a in (obs.ball, obs.ball_vel, obs.pos, obs.holder))
    return np.array([available_mask(ball, ball_vel, pos, holder, i, robot) for i in range(len(ball))], dtype=np.int64)


def action_mask(obs, robot: int) -> np.ndarray:
    """``(B, N_ACTIONS)`` bool: the actions attacker ``robot`` may choose on each field of ``obs``."""
    return (masks(obs, robot)[:, None] >> np.arange(N_ACTIONS)) & 1 == 1


def names(mask: int) -> str:
    """The available actions of ``mask``, for messages (e.g. ``"WAIT, SUPPORT"``)."""
    return ", ".join(a.name for a in Action if (int(mask) >> int(a)) & 1)


def why_unavailable(action: int, possession_value: int) -> str:
    """Why ``action`` cannot be chosen in ``possession_value``, in words (for refusals)."""
    allowed = " or ".join(Possession(p).name for p in ACTION_PRECONDITION[Action(action)])
    return (
        f"{Action(action).name} is not available to an attacker whose possession is {Possession(possession_value).name} "
        f"(it needs {allowed}; available: {names(MASK_OF_POSSESSION[possession_value])})"
    )
