"""Between the rules core's arrays and cbharl_msgs messages (one field at a time).

:func:`field_state_msg` is how the simulator publishes a field;
:func:`observation_from_msg` is how every other node reads one back, checking it
first: a malformed state raises :class:`MalformedState` naming what is wrong.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from cbharl_msgs.msg import FieldState, RobotState, TrialResult
from geometry_msgs.msg import Point, Vector3

from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.field_drawing import FRAME_ID
from cbharl_framework.settings import describe
from cbharl_sim.soccer import FieldArrays, Observation
from cbharl_sim.vocabulary import ACTION_NONE, N_ACTIONS, N_ROBOTS, OUTCOME_REWARD, ROBOT_NAMES, Outcome, Team

#: [m] how far beyond the carpet's edge a position may lie: robots stay on the carpet and the
#: ball leaves it only by a tick's roll after it crossed a line (the trial ends there), so a
#: position beyond this describes no field.
OFF_CARPET_MARGIN = 1.0
_LIMITS = {"x": FIELD.carpet_half_length + OFF_CARPET_MARGIN, "y": FIELD.carpet_half_width + OFF_CARPET_MARGIN,
           "z": OFF_CARPET_MARGIN}  # fmt: skip
#: [m/s] the fastest ball a state may hold: 3 times the highest speed setting allows (a kick's noise is far less).
MAX_BALL_SPEED = 3 * max(spec.high for spec in describe(SimConfig) if spec.name.endswith("_speed"))
#: [rad] the largest heading magnitude: any angle wraps into it, and float64 still resolves 1e-9 rad there.
MAX_HEADING = 1e6
#: [s] the tick lengths the simulator allows (setting dt).
_DT = next(spec for spec in describe(SimConfig) if spec.name == "dt")
#: the largest |trial_return|: the team is rewarded only at a trial's end.
MAX_TRIAL_RETURN = max(abs(r) for r in OUTCOME_REWARD.values())


class MalformedState(ValueError):
    """A FieldState message that does not describe a field; the message says why."""


def time_msg(seconds: float) -> Time:
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def field_state_msg(s: FieldArrays, field: int, dt: float, stamp: Time) -> FieldState:
    """The FieldState of field ``field`` of ``s``."""
    msg = FieldState()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME_ID
    msg.trial = int(max(s.trial[field], 0))
    msg.step = int(s.step[field])
    msg.dt = float(dt)
    msg.attack_direction = int(s.attack_direction[field])
    msg.ball = Point(x=float(s.ball[field, 0]), y=float(s.ball[field, 1]), z=0.0)
    msg.ball_velocity = Vector3(x=float(s.ball_vel[field, 0]), y=float(s.ball_vel[field, 1]), z=0.0)
    msg.ball_holder = int(s.holder[field])
    robots = []
    for r in range(N_ROBOTS):
        robot = RobotState()
        robot.name = ROBOT_NAMES[r]
        robot.team = int(Team.ATTACKERS if r < 2 else Team.OPPONENTS)
        robot.position = Point(x=float(s.pos[field, r, 0]), y=float(s.pos[field, r, 1]), z=0.0)
        robot.heading = float(s.heading[field, r])
        robot.has_ball = bool(s.holder[field] == r)
        if r < 2:
            robot.action = int(s.action[field, r])
            robot.must_decide = bool(s.must_decide[field, r])
            robot.decision_step = int(s.decision_step[field, r])
        else:
            robot.action = ACTION_NONE
        robots.append(robot)
    msg.robots = robots
    msg.outcome = int(s.outcome[field])
    msg.trial_return = float(s.trial_return[field])
    msg.done = bool(s.done[field])
    return msg


def trial_result_msg(
    trial: int, outcome: int, steps: int, dt: float, returns: np.ndarray, decisions: np.ndarray, stamp: Time
) -> TrialResult:
    msg = TrialResult()
    msg.header.stamp = stamp
    msg.header.frame_id = FRAME_ID
    msg.trial = int(trial)
    msg.outcome = int(outcome)
    msg.steps = int(steps)
    msg.duration = float(steps * dt)
    msg.returns = [float(x) for x in returns]
    msg.decisions = [int(x) for x in decisions]
    return msg


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise MalformedState(f"{what} is {value}, not a finite number")
    return value


def _bounded(value: float, what: str, limit: float, unit: str, allowed: str) -> float:
    """A finite ``value`` with ``|value| <= limit``; else :class:`MalformedState` naming ``what``, the value and ``allowed``."""
    _finite(value, what)
    if abs(value) > limit:
        raise MalformedState(f"{what} is {value:g}{unit}, {allowed}")
    return value


def _coordinate(value: float, what: str) -> float:
    """A finite coordinate (``what`` ends in ``.x``, ``.y`` or ``.z``) no further off the carpet than ``OFF_CARPET_MARGIN``."""
    axis, limit = what[-1], _LIMITS[what[-1]]
    extent = f"the carpet and {OFF_CARPET_MARGIN:g} m" if axis != "z" else "the field is flat"
    return _bounded(value, what, limit, " m", f"off the field (|{axis}| <= {limit:g} m: {extent})")


def _point(point, what: str) -> tuple[float, float]:
    """The (x, y) of a position ``point``, each coordinate (z too) checked."""
    _coordinate(point.z, f"{what}.z")
    return _coordinate(point.x, f"{what}.x"), _coordinate(point.y, f"{what}.y")


def _velocity(vector, what: str) -> tuple[float, float]:
    """The (x, y) of a ball velocity, each component finite and the speed at most ``MAX_BALL_SPEED``."""
    x, y, z = (_finite(getattr(vector, axis), f"{what}.{axis}") for axis in "xyz")
    speed = math.hypot(x, y, z)
    if speed > MAX_BALL_SPEED:
        raise MalformedState(f"{what} is ({x:g}, {y:g}, {z:g}) m/s, a speed of {speed:g} m/s "
                             f"(at most {MAX_BALL_SPEED:g} m/s: 3 times the fastest speed setting)")  # fmt: skip
    return x, y


def observation_from_msg(msg: FieldState) -> Observation:
    """The :class:`Observation` (B = 1) of a FieldState message, checked."""
    if len(msg.robots) != N_ROBOTS:
        raise MalformedState(f"robots has {len(msg.robots)} entries, expected {N_ROBOTS} ({', '.join(ROBOT_NAMES)})")
    if msg.attack_direction not in (1, -1):
        raise MalformedState(f"attack_direction is {msg.attack_direction}, expected 1 or -1")
    if msg.ball_holder not in (-1, 0, 1):
        raise MalformedState(f"ball_holder is {msg.ball_holder}, expected -1, 0 or 1 (only attackers hold the ball)")
    if msg.outcome not in set(Outcome):
        raise MalformedState(f"outcome is {msg.outcome}, not an Outcome")
    _finite(msg.dt, "dt")
    if not _DT.low <= msg.dt <= _DT.high:
        raise MalformedState(f"dt is {msg.dt:g} s, expected {_DT.low:g} to {_DT.high:g} s (the simulator's setting dt)")
    pos = np.zeros((1, N_ROBOTS, 2))
    heading = np.zeros((1, N_ROBOTS))
    for r, robot in enumerate(msg.robots):
        pos[0, r] = _point(robot.position, f"robots[{r}].position")
        heading[0, r] = _bounded(robot.heading, f"robots[{r}].heading", MAX_HEADING, " rad", f"expected |heading| <= {MAX_HEADING:g} rad")
    attackers = msg.robots[:2]
    for r, robot in enumerate(attackers):
        if robot.action != ACTION_NONE and robot.action >= N_ACTIONS:
            raise MalformedState(f"robots[{r}].action is {robot.action}, not an action")
        if robot.must_decide and robot.decision_step > msg.step:  # a robot never started waiting after the state's step
            raise MalformedState(f"robots[{r}].decision_step is {robot.decision_step}, expected at most step ({msg.step})")
    return Observation(
        ball=np.array([_point(msg.ball, "ball")]),
        ball_vel=np.array([_velocity(msg.ball_velocity, "ball_velocity")]),
        pos=pos,
        heading=heading,
        holder=np.array([msg.ball_holder], dtype=np.int64),
        action=np.array([[robot.action for robot in attackers]], dtype=np.int64),
        must_decide=np.array([[robot.must_decide for robot in attackers]], dtype=bool),
        decision_step=np.array([[robot.decision_step for robot in attackers]], dtype=np.int64),
        attack_direction=np.array([msg.attack_direction], dtype=np.int64),
        trial=np.array([msg.trial], dtype=np.int64),
        step=np.array([msg.step], dtype=np.int64),
        outcome=np.array([msg.outcome], dtype=np.int64),
        trial_return=np.array([_bounded(msg.trial_return, "trial_return", MAX_TRIAL_RETURN, "",
                                        f"expected |trial_return| <= {MAX_TRIAL_RETURN:g} (rewards come at a trial's end)")]),
        done=np.array([msg.done], dtype=bool),
    )
