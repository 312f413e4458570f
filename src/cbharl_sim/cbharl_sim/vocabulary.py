"""The named constants every component shares: robots, actions, outcomes, rewards.

This module is the single source of these numbers. The constant blocks of the
``cbharl_msgs`` interface files are generated from it (``tools/gen_msg_constants.py``)
and a test fails if the two drift apart.

Pure Python: no rclpy, no numpy.
"""

from __future__ import annotations

import enum


class Robot(enum.IntEnum):
    """Robot indices in every state array and message (attackers first)."""

    ATTACKER1 = 0
    ATTACKER2 = 1
    DEFENDER = 2
    GOALIE = 3


N_ATTACKERS = 2
N_ROBOTS = 4
ROBOT_NAMES = ("attacker1", "attacker2", "defender", "goalie")


class Team(enum.IntEnum):
    """Who a robot plays for."""

    ATTACKERS = 0  # ours: controlled by the algorithm under test
    OPPONENTS = 1  # reactive defender and goalie


class Action(enum.IntEnum):
    """The attackers' parameter-free macro-actions (shared by cases and learners).

    Semantics, durations and noise are documented in :mod:`cbharl_sim.soccer`.
    "Left" and "right" are counter-clockwise and clockwise of the line to the
    attacked goal: they keep their meaning under the half-turn of the field (the
    same play attacking -x) and swap under any mirror image (y or x).
    """

    WAIT = 0
    GET_BALL = 1
    DRIBBLE_TO_GOAL = 2
    DODGE_LEFT = 3
    DODGE_RIGHT = 4
    KICK_TO_GOAL = 5
    PASS = 6
    SUPPORT = 7


N_ACTIONS = len(Action)

#: What a robot's "current action" field holds when it has none (opponents, or
#: an attacker waiting for a command).
ACTION_NONE = 255

class Possession(enum.IntEnum):
    """Who has the ball, as one attacker sees it: what decides which actions it may choose."""

    MINE = 0  # I hold the ball
    MATE = 1  # my teammate holds it
    FREE_NEAREST = 2  # nobody holds it and I am the attacker nearer to it (attacker1 on a tie)
    FREE_COMING = 3  # as FREE_NEAREST, and it rolls towards me (a pass on its way)
    FREE_FARTHER = 4  # nobody holds it and my teammate is nearer to it


N_POSSESSIONS = len(Possession)

#: Each action's precondition: the possessions in which an attacker may choose it
#: (paper, equation 2: a random action is "chosen among those available in state s").
#: The greedy and the random choice, the heuristics' suggestions, the cases' steps
#: and the max of the Q update all range over these; the simulator refuses a
#: command outside them. Soccer sense, decided: the holder plays the
#: ball (a robot may not hold it without playing it: the 2005 rules limit ball
#: holding); a free ball is the nearer attacker's to get, so only the farther
#: one may stay off it (WAIT, SUPPORT), and the nearer one may wait only for a
#: ball rolling to it (a pass: the cases' receivers stand still for it); nobody
#: takes the ball from a teammate. Hence no state in which both attackers can
#: idle while the ball lies still: every trial moves on.
ACTION_PRECONDITION = {
    Action.WAIT: (Possession.MATE, Possession.FREE_COMING, Possession.FREE_FARTHER),
    Action.GET_BALL: (Possession.FREE_NEAREST, Possession.FREE_COMING, Possession.FREE_FARTHER),
    Action.DRIBBLE_TO_GOAL: (Possession.MINE,),
    Action.DODGE_LEFT: (Possession.MINE,),
    Action.DODGE_RIGHT: (Possession.MINE,),
    Action.KICK_TO_GOAL: (Possession.MINE,),
    Action.PASS: (Possession.MINE,),
    Action.SUPPORT: (Possession.MATE, Possession.FREE_FARTHER),
}

#: The HAQL rule of the paper, section 6: "if holding the ball, go to the
#: opponents' goal", as a whole play: dribble towards the goal until the ball is
#: within ``RULE_KICK_DISTANCE`` of the goal's centre, then shoot
#: (:func:`cbharl_sim.scripted.holder_play`).
HAQL_RULE_ACTION = Action.DRIBBLE_TO_GOAL
HAQL_RULE_SHOT = Action.KICK_TO_GOAL
#: Where the rule (and the scripted player) shoots: 1.5 m from the goal's centre,
#: just outside the penalty area (0.65 m deep), within an AIBO kick's sure range.
RULE_KICK_DISTANCE = 1.5

#: Actions with a side, and their mirror image (used by the case symmetries).
MIRRORED_ACTION = {
    Action.DODGE_LEFT: Action.DODGE_RIGHT,
    Action.DODGE_RIGHT: Action.DODGE_LEFT,
}


class Outcome(enum.IntEnum):
    """How a trial ended (paper, section 6; TIMEOUT is our truncation)."""

    NONE = 0  # the trial is still running
    GOAL = 1  # the ball entered the attacked goal
    CLOSE = 2  # over the attacked end line outside the goal, within 0.25 m of a post
    BLOCK = 3  # the goalie touched the ball
    OUT = 4  # any other exit from the field
    TIMEOUT = 5  # the time limit ran out (a truncation: learners bootstrap)


#: Outcomes that end a trial as a true terminal state (no bootstrap).
TERMINAL_OUTCOMES = (Outcome.GOAL, Outcome.CLOSE, Outcome.BLOCK, Outcome.OUT)

#: Team reward at the end of a trial (paper: +100 goal, -100 out or goalie touch).
OUTCOME_REWARD = {
    Outcome.NONE: 0.0,
    Outcome.GOAL: 100.0,
    Outcome.CLOSE: -100.0,
    Outcome.BLOCK: -100.0,
    Outcome.OUT: -100.0,
    Outcome.TIMEOUT: 0.0,
}
