"""Four-legged robot soccer, two attackers against a defender and a goalie, batched.

The rules core of cbharl (paper, section 6; domain notes): the state of ``B``
independent fields lives in numpy arrays and one :meth:`SoccerBatch.step` call
advances all of them by one tick. The simulator node runs ``B = 1``; the
experiment engine runs many sessions at once. There is no other implementation
of these rules.

Robots
    Index 0 and 1 are our attackers (``Robot.ATTACKER1/2``), 2 the defender,
    3 the goalie. The attackers attack the goal at ``x = +2.7 * attack_direction``
    (``+1`` by default; ``-1`` is the same game mirrored in x, as after half-time).

Action space
    ``Discrete(8)``, the attackers' parameter-free macro-actions
    (:class:`cbharl_sim.vocabulary.Action`). A robot asks for a decision
    (``must_decide``) when its current action ends or fails; until it gets a
    command it stands still. "Left"/"right" are counter-clockwise/clockwise of
    the line to the goal, so they swap under any mirror image of the field.

    ============== ======================================================================
    WAIT (0)       stand still for ``wait_duration`` (keeps the ball if holding it)
    GET_BALL (1)   walk to the ball; on reaching it one grab, which succeeds with
                   ``grab_success`` (else the ball is nudged away and the action fails);
                   fails at once if the teammate holds the ball; gives up after
                   ``get_ball_timeout``; a no-op if already holding
    DRIBBLE_TO_GOAL (2)  needs the ball: walk with it towards the attacked goal at
                   ``dribble_speed`` for ``dribble_distance`` or until the ball is within
                   ``dribble_stop_distance`` of the goal; loses the ball at
                   ``dribble_loss_rate``; fails as blocked if after ``blocked_after``
                   it made less than a quarter of its expected progress (a robot in
                   the way). The HAQL rule's action (``HAQL_RULE_ACTION``)
    DODGE_LEFT (3), DODGE_RIGHT (4)  needs the ball: dribble ``dodge_distance`` at
                   ``dodge_angle`` to the left/right of the line to the goal
    KICK_TO_GOAL (5)  needs the ball: turn with it to aim ``kick_aim_margin`` inside the
                   post the goalie covers least, then kick at ``kick_speed``; direction
                   noise ``kick_angle_noise``, relative speed noise ``kick_speed_noise``,
                   a miskick with ``miskick_probability``; ends ``kick_recovery`` later
    PASS (6)       needs the ball: as a kick, aimed at the teammate, at ``pass_speed``
                   with ``pass_angle_noise``; the teammate traps the ball when it
                   reaches it with ``receive_probability`` (if slower than
                   ``receive_max_speed``)
    SUPPORT (7)    needs to be without the ball: for ``support_duration``, walk to and
                   hold a spot ``support_advance`` ahead of the ball and
                   ``support_lateral`` to its side (the side the robot is on); ends
                   early on trapping the ball
    ============== ======================================================================

    An action that needs the ball and lacks it (or the reverse) fails after
    ``fail_duration``. Trapping a ball ends the trapping robot's action.

Opponents
    Each has a home region it never leaves: the goalie the penalty area, the
    defender a box in front of it (``defender_near_x`` .. ``defender_far_x`` from
    the centre line, ``defender_half_width``). Both face the ball and walk to the
    ball when it is inside their region. Otherwise the defender stands at the
    point of its region's boundary nearest the ball, and the goalie guards its
    goal ``goalie_depth`` in front of the goal line, on the line from the ball to
    the goal centre (a goalie on the front edge of its area, as the paper's
    literal rule puts it, leaves no shot at the goal; decided and measured). A defender that reaches a free ball in its
    region clears it back, ``clear_side_angle`` off straight back to a random
    side, with ``clear_angle_noise``; a ball held within
    its reach is taken at ``steal_rate`` and cleared. Any goalie touch ends the
    trial as ``BLOCK``.

Physics
    Fixed time step ``dt``; robots are discs that cannot overlap (attackers give
    way to opponents unless the carpet's edge pins them) and stay on the carpet; a free ball rolls with constant
    deceleration ``ball_friction`` and bounces off robots with ``ball_restitution``.

Observation
    The arrays of :class:`SoccerBatch` (positions, headings, velocities, holder,
    actions, counters), world frame. Perception is noiseless.

Reward
    Team reward at the tick a trial ends: +100 goal, -100 close, block or out,
    0 otherwise (also on timeout).

Episode end
    ``GOAL``: the whole ball crosses the attacked goal line between the posts.
    ``CLOSE``: it crosses that end line outside the goal within 0.25 m of a post.
    ``BLOCK``: the goalie touches the ball. ``OUT``: any other exit from the
    playing area. ``TIMEOUT`` (truncation): ``time_limit`` of simulated time.
    A finished field is *masked*: it stays frozen at its terminal state, with
    ``done`` set, until the caller resets it with :meth:`SoccerBatch.reset`.

Starting state
    Ball on the centre spot; defender and goalie at the centres of their home
    regions facing the ball; attackers uniformly at random on the playing area
    outside both penalty areas and the defender's region, at least 0.4 m from
    every robot and the ball, with a random heading; both must decide.

Randomness
    The rules are symmetric under the half-turn of the field, and a field with
    ``attack_direction = -1`` is the half-turned image of one with ``+1`` (same
    streams, same commands). "Left"/"right" keep their meaning under the half-turn
    and swap under a mirror.

    Each field draws from its own two streams (:mod:`cbharl_sim.seeding`):
    ``FIELD_NOISE`` for action outcomes, a fixed number of numbers per tick,
    drawn ahead in blocks; ``START_POSITIONS`` at each reset. A field's
    trajectory therefore depends only on its seed and its commands, whatever the
    batch it runs in.

Version history
    v1: first version (8 macro-actions, masked finished fields).
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from cbharl_sim import seeding
from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.settings import validate
from cbharl_sim.vocabulary import ACTION_NONE, N_ACTIONS, OUTCOME_REWARD, Action, Outcome

A = Action
_KICKS = (A.KICK_TO_GOAL, A.PASS)
_NEEDS_BALL = (A.DRIBBLE_TO_GOAL, A.DODGE_LEFT, A.DODGE_RIGHT, A.KICK_TO_GOAL, A.PASS)
_REWARD = np.array([OUTCOME_REWARD[o] for o in Outcome])

# Per-tick draws of one field, by column (fixed count: see "Randomness").
_U_GRAB, _U_MISKICK, _U_LOSS, _U_RECEIVE, _U_SPIN = 0, 2, 4, 6, 8  # + attacker index
_U_STEAL, _U_CLEAR_SIDE = 10, 11
_N_UNIFORM = 12
_N_KICK_ANGLE, _N_KICK_SPEED = 0, 2  # + attacker index
_N_CLEAR_ANGLE, _N_CLEAR_SPEED = 4, 5
_N_NORMAL = 6
_BLOCK_TICKS = 128  # ticks of draws made ahead per field

_START_CLEARANCE = 0.4
_CONTACT = FIELD.robot_radius + FIELD.ball_radius


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _unit(angle: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angle), np.sin(angle)], axis=-1)


@dataclasses.dataclass
class FieldArrays:
    """The state of ``B`` fields; every array's first axis is the field."""

    ball: np.ndarray  # (B, 2) ball centre [m]
    ball_vel: np.ndarray  # (B, 2) [m/s]
    pos: np.ndarray  # (B, 4, 2) robot centres [m]
    vel: np.ndarray  # (B, 4, 2) robot velocities over the last tick [m/s]
    heading: np.ndarray  # (B, 4) [rad]
    holder: np.ndarray  # (B,) attacker holding the ball, -1 if free
    action: np.ndarray  # (B, 2) current action, ACTION_NONE while deciding
    action_time: np.ndarray  # (B, 2) time since the action started [s]
    kicked: np.ndarray  # (B, 2) bool: the kick or pass of the current action has left
    ghost: np.ndarray  # (B,) robot the ball just left and passes through until clear of it, -1 if none
    start: np.ndarray  # (B, 2, 2) where the current action started (dribble distance)
    must_decide: np.ndarray  # (B, 2) bool
    decision_step: np.ndarray  # (B, 2) step at which the robot started waiting
    decisions: np.ndarray  # (B, 2) commands accepted in this trial
    attack_direction: np.ndarray  # (B,) +1 or -1
    trial: np.ndarray  # (B,) trials started on this field, minus one
    step: np.ndarray  # (B,) ticks since the trial started
    outcome: np.ndarray  # (B,) Outcome
    done: np.ndarray  # (B,) bool

    def take(self, idx: np.ndarray) -> "FieldArrays":
        return FieldArrays(**{f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)})

    def put(self, idx: np.ndarray, part: "FieldArrays") -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = getattr(part, f.name)


@dataclasses.dataclass(frozen=True)
class StepResult:
    """What one tick did, per field (all fields of the batch)."""

    reward: np.ndarray  # (B,) team reward of this tick
    ended: np.ndarray  # (B,) bool: the trial ended at this tick
    decide: np.ndarray  # (B, 2) bool: the robot must decide now (new or still waiting)


class SoccerBatch:
    """``B`` independent fields stepped together (see the module docstring).

    ``sessions[i]`` names field ``i``'s random streams together with
    ``run_seed``; ``attack_direction`` is +1 or -1, for all fields or per field.
    Call :meth:`reset` before the first :meth:`step`.
    """

    def __init__(
        self,
        config: SimConfig,
        run_seed: int,
        sessions: Sequence[int],
        attack_direction: int | Sequence[int] = 1,
    ) -> None:
        validate(config, "simulator config: ")
        self.config = config
        n = len(sessions)
        if n == 0:
            raise ValueError("a batch needs at least one field")
        directions = np.broadcast_to(np.asarray(attack_direction, dtype=np.int64), (n,)).copy()
        if not np.all(np.abs(directions) == 1):
            raise ValueError(f"attack_direction must be +1 or -1, got {attack_direction!r}")
        self.n_fields = n
        self.sessions = np.asarray(sessions, dtype=np.int64)
        self.run_seeds = np.full(n, int(run_seed), dtype=np.int64)
        self._noise = [None] * n
        self._start = [None] * n
        self._uniform = np.zeros((n, _BLOCK_TICKS, _N_UNIFORM))
        self._normal = np.zeros((n, _BLOCK_TICKS, _N_NORMAL))
        self._cursor = np.zeros(n, dtype=np.int64)
        for i in range(n):
            self._seed_field(i, int(run_seed))
        self.s = FieldArrays(
            ball=np.zeros((n, 2)),
            ball_vel=np.zeros((n, 2)),
            pos=np.zeros((n, 4, 2)),
            vel=np.zeros((n, 4, 2)),
            heading=np.zeros((n, 4)),
            holder=np.full(n, -1, dtype=np.int64),
            action=np.full((n, 2), ACTION_NONE, dtype=np.int64),
            action_time=np.zeros((n, 2)),
            kicked=np.zeros((n, 2), dtype=bool),
            ghost=np.full(n, -1, dtype=np.int64),
            start=np.zeros((n, 2, 2)),
            must_decide=np.zeros((n, 2), dtype=bool),
            decision_step=np.zeros((n, 2), dtype=np.int64),
            decisions=np.zeros((n, 2), dtype=np.int64),
            attack_direction=directions,
            trial=np.full(n, -1, dtype=np.int64),
            step=np.zeros(n, dtype=np.int64),
            outcome=np.zeros(n, dtype=np.int64),
            done=np.ones(n, dtype=bool),
        )

    # ------------------------------------------------------------------ seeding
    def _seed_field(self, i: int, run_seed: int) -> None:
        self.run_seeds[i] = run_seed
        session = int(self.sessions[i])
        self._noise[i] = seeding.generator(run_seed, session, seeding.Stream.FIELD_NOISE)
        self._start[i] = seeding.generator(run_seed, session, seeding.Stream.START_POSITIONS)
        self._refill(i)

    def _refill(self, i: int) -> None:
        gen = self._noise[i]
        self._uniform[i] = gen.random((_BLOCK_TICKS, _N_UNIFORM))
        self._normal[i] = gen.standard_normal((_BLOCK_TICKS, _N_NORMAL))
        self._cursor[i] = 0

    def reseed(self, field: int, run_seed: int) -> None:
        """Restart field ``field``'s random streams from ``run_seed`` (its session kept)."""
        self._seed_field(field, int(run_seed))

    def generator_states(self) -> dict:
        """Everything needed to resume the random streams exactly (for checkpoints)."""
        return {
            "run_seeds": self.run_seeds.copy(),
            "noise": [g.bit_generator.state for g in self._noise],
            "start": [g.bit_generator.state for g in self._start],
            "uniform": self._uniform.copy(),
            "normal": self._normal.copy(),
            "cursor": self._cursor.copy(),
        }

    def set_generator_states(self, states: dict) -> None:
        """Restore what :meth:`generator_states` returned."""
        self.run_seeds[:] = states["run_seeds"]
        for gen, st in zip(self._noise, states["noise"]):
            gen.bit_generator.state = st
        for gen, st in zip(self._start, states["start"]):
            gen.bit_generator.state = st
        self._uniform[:] = states["uniform"]
        self._normal[:] = states["normal"]
        self._cursor[:] = states["cursor"]

    # ---------------------------------------------------------------- geometry
    def home_regions(self, attack_direction: np.ndarray | int = 1) -> np.ndarray:
        """Opponents' home regions as ``(..., 2 [defender, goalie], 2 [min, max], 2 [x, y])``."""
        c, f = self.config, FIELD
        d = np.asarray(attack_direction, dtype=float)[..., None]
        near = np.array([c.defender_near_x, f.half_length - f.penalty_depth])
        far = np.array([c.defender_far_x, f.half_length])
        half_w = np.array([c.defender_half_width, f.penalty_half_width])
        x_a, x_b = near * d, far * d
        lo = np.stack([np.minimum(x_a, x_b), np.broadcast_to(-half_w, x_a.shape)], axis=-1)
        hi = np.stack([np.maximum(x_a, x_b), np.broadcast_to(half_w, x_a.shape)], axis=-1)
        return np.stack([lo, hi], axis=-2)

    # ------------------------------------------------------------------ resets
    def reset(self, fields: Sequence[int] | np.ndarray | None = None) -> None:
        """Start a new trial on ``fields`` (default: all)."""
        idx = np.arange(self.n_fields) if fields is None else np.asarray(fields, dtype=np.int64).reshape(-1)
        s = self.s
        for i in idx:
            d = int(s.attack_direction[i])
            regions = self.home_regions(d)
            centres = regions.mean(axis=1)  # (2, 2)
            s.ball[i] = 0.0
            s.ball_vel[i] = 0.0
            s.pos[i, 2:] = centres
            s.vel[i] = 0.0
            s.heading[i, 2:] = np.arctan2(-centres[:, 1], -centres[:, 0])
            s.pos[i, :2], s.heading[i, :2] = self._start_poses(i, d, centres)
        s.holder[idx] = -1
        s.ghost[idx] = -1
        s.action[idx] = ACTION_NONE
        s.action_time[idx] = 0.0
        s.kicked[idx] = False
        s.start[idx] = s.pos[idx, :2]
        s.must_decide[idx] = True
        s.decision_step[idx] = 0
        s.decisions[idx] = 0
        s.trial[idx] += 1
        s.step[idx] = 0
        s.outcome[idx] = Outcome.NONE
        s.done[idx] = False

    def _start_poses(self, i: int, d: int, opp_centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rejection-sample the attackers' start poses of field ``i`` (its START stream)."""
        gen = self._start[i]
        f = FIELD
        regions = np.concatenate([self.home_regions(d), self.home_regions(-d)[1:]])  # defender, both penalty areas
        lim = np.array([f.half_length - f.robot_radius, f.half_width - f.robot_radius])
        taken = [np.zeros(2), opp_centres[0], opp_centres[1]]
        poses = []
        while len(poses) < 2:
            # Drawn in the attack frame: a field attacking -x starts as the same field turned by 180 degrees.
            cand = (gen.random((64, 2)) * 2 - 1) * lim * d
            inside = np.zeros(len(cand), dtype=bool)
            for lo, hi in regions:
                inside |= np.all((cand >= lo - f.robot_radius) & (cand <= hi + f.robot_radius), axis=1)
            far = np.ones(len(cand), dtype=bool)
            for p in taken:
                far &= np.hypot(*(cand - p).T) >= _START_CLEARANCE
            ok = np.flatnonzero(~inside & far)
            if len(ok):
                taken.append(cand[ok[0]])
                poses.append(cand[ok[0]])
        heading = gen.uniform(-np.pi, np.pi, size=2)
        return np.array(poses), heading if d > 0 else _wrap(heading + np.pi)

    # -------------------------------------------------------------------- step
    def step(self, actions: np.ndarray | None = None) -> StepResult:
        """Apply commands, then advance every running field by one tick.

        ``actions`` is ``(B, 2)``: an action id for an attacker that must decide,
        ``-1`` (or :data:`ACTION_NONE`) for no command. A command to a robot that
        is not deciding, or an unknown action id, raises ``ValueError``.
        Finished fields are left as they are.
        """
        s = self.s
        n = self.n_fields
        if actions is not None:
            self._command(np.asarray(actions))
        live = ~s.done
        reward = np.zeros(n)
        ended = np.zeros(n, dtype=bool)
        if live.all():
            reward, ended = self._advance(s, np.arange(n))
        elif live.any():
            idx = np.flatnonzero(live)
            part = s.take(idx)
            reward[idx], ended[idx] = self._advance(part, idx)
            s.put(idx, part)
        return StepResult(reward=reward, ended=ended, decide=s.must_decide.copy())

    def _command(self, actions: np.ndarray) -> None:
        s = self.s
        if actions.shape != (self.n_fields, 2):
            raise ValueError(f"actions must have shape ({self.n_fields}, 2), got {actions.shape}")
        given = (actions >= 0) & (actions != ACTION_NONE)
        if not given.any():
            return
        bad = given & ((actions >= N_ACTIONS) | ~s.must_decide | s.done[:, None])
        if bad.any():
            field, robot = np.argwhere(bad)[0]
            why = "is not a known action" if actions[field, robot] >= N_ACTIONS else "was given to a robot that is not deciding"
            raise ValueError(f"field {field}, attacker {robot}: action {actions[field, robot]} {why}")
        s.action[given] = actions[given]
        s.action_time[given] = 0.0
        s.kicked[given] = False
        s.start[given] = s.pos[:, :2][given]
        s.must_decide[given] = False
        s.decisions[given] += 1

    def _draws(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """This tick's uniform and normal draws of fields ``idx`` (advances their cursors)."""
        cur = self._cursor[idx]
        u = self._uniform[idx, cur]
        z = self._normal[idx, cur]
        self._cursor[idx] = cur + 1
        for i in idx[cur + 1 == _BLOCK_TICKS]:
            self._refill(int(i))
        return u, z

    def _advance(self, s: FieldArrays, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One tick of fields ``s`` (all running); ``idx`` are their batch indices."""
        c, f = self.config, FIELD
        dt = c.dt
        u, z = self._draws(idx)
        n = len(idx)
        rows = np.arange(n)
        d = s.attack_direction.astype(float)
        goal = np.stack([f.half_length * d, np.zeros(n)], axis=-1)  # attacked goal centre
        outcome = np.zeros(n, dtype=np.int64)
        ball_before = s.ball.copy()
        pos_before = s.pos.copy()
        act = s.action
        holding = s.holder[:, None] == np.arange(2)
        mate_holds = s.holder[:, None] == np.arange(2)[::-1]
        acting = act != ACTION_NONE
        s.action_time[acting] += dt
        t = s.action_time

        # -- which actions cannot run, and which ended by their own terms
        needs_ball = np.isin(act, _NEEDS_BALL) & ~s.kicked
        cannot = acting & (
            (needs_ball & ~holding)
            | ((act == A.SUPPORT) & holding)
            | ((act == A.GET_BALL) & (holding | mate_holds))
        )
        # (Losing the ball mid-action ends the action at the tick of the loss, below.)
        end = cannot & (t >= c.fail_duration)
        end |= (act == A.WAIT) & (t >= c.wait_duration)
        end |= (act == A.GET_BALL) & (t >= c.get_ball_timeout)
        end |= (act == A.SUPPORT) & (t >= c.support_duration)
        end |= np.isin(act, _KICKS) & s.kicked & (t >= c.kick_recovery)
        running = acting & ~cannot

        # -- attackers' motion targets
        me = s.pos[:, :2]
        to_goal = goal[:, None] - me
        goal_angle = np.arctan2(to_goal[..., 1], to_goal[..., 0])
        target_angle = np.where(act == A.DODGE_LEFT, goal_angle + c.dodge_angle, goal_angle - c.dodge_angle)
        target_angle = np.where(act == A.DRIBBLE_TO_GOAL, goal_angle, target_angle)
        side = np.where(me[..., 1] >= s.ball[:, None, 1], 1.0, -1.0)
        support = np.stack(
            [
                np.broadcast_to(
                    np.clip(s.ball[:, None, 0] + d[:, None] * c.support_advance, -(f.half_length - 0.75), f.half_length - 0.75),
                    side.shape,
                ),
                np.clip(s.ball[:, None, 1] + side * c.support_lateral, -(f.half_width - 0.2), f.half_width - 0.2),
            ],
            axis=-1,
        )
        walk_to = np.where((act == A.SUPPORT)[..., None], support, s.ball[:, None])
        walk_delta = walk_to - me
        walk_dist = np.hypot(walk_delta[..., 0], walk_delta[..., 1])
        walk_angle = np.arctan2(walk_delta[..., 1], walk_delta[..., 0])
        dribbling = np.isin(act, (A.DRIBBLE_TO_GOAL, A.DODGE_LEFT, A.DODGE_RIGHT))
        walking = np.isin(act, (A.GET_BALL, A.SUPPORT))
        aiming = np.isin(act, _KICKS) & ~s.kicked
        mate = s.pos[:, ::-1][:, :2]
        aim = self._aim_points(s, goal, d, mate)
        aim_delta = aim - s.ball[:, None]
        aim_angle = np.arctan2(aim_delta[..., 1], aim_delta[..., 0])
        desired = np.where(dribbling, target_angle, np.where(aiming, aim_angle, walk_angle))
        err = _wrap(desired - s.heading[:, :2])
        turn = np.clip(err, -c.turn_rate * dt, c.turn_rate * dt)
        moving = running & (dribbling | walking)
        turning = running & (dribbling | walking | aiming)
        s.heading[:, :2] = _wrap(s.heading[:, :2] + np.where(turning, turn, 0.0))
        speed = np.where(dribbling, c.dribble_speed, c.walk_speed) * np.maximum(0.0, np.cos(err))
        approach = np.where(act == A.GET_BALL, np.maximum(walk_dist - _CONTACT, 0.0), walk_dist)
        speed = np.where(moving, np.minimum(speed, approach / dt), 0.0)
        step_vec = _unit(s.heading[:, :2]) * (speed * dt)[..., None]
        new_pos = s.pos.copy()
        new_pos[:, :2] += step_vec
        dribbled = np.hypot(*(new_pos[:, :2] - s.start).transpose(2, 0, 1))
        end |= (act == A.DRIBBLE_TO_GOAL) & running & (
            (dribbled >= c.dribble_distance) | (np.hypot(*(s.ball - goal).T)[:, None] <= c.dribble_stop_distance)
        )
        end |= np.isin(act, (A.DODGE_LEFT, A.DODGE_RIGHT)) & running & (dribbled >= c.dodge_distance)
        end |= dribbling & running & (t >= c.blocked_after) & (dribbled < 0.25 * c.dribble_speed * t)

        # -- opponents walk to the point of their region nearest the ball, facing it
        regions = self.home_regions(s.attack_direction)  # (n, 2, 2, 2)
        opp_target = np.clip(s.ball[:, None], regions[:, :, 0], regions[:, :, 1])
        # The goalie guards its goal on the ball's line to the goal centre until the ball enters its area.
        ball_out = ~np.all((s.ball >= regions[:, 1, 0]) & (s.ball <= regions[:, 1, 1]), axis=1)
        guard_x = goal[:, 0] - d * c.goalie_depth
        dist_x = np.maximum(np.abs(goal[:, 0] - s.ball[:, 0]), c.goalie_depth)
        guard_y = np.clip(s.ball[:, 1] * c.goalie_depth / dist_x, -f.goal_half_width, f.goal_half_width)
        opp_target[:, 1] = np.where(ball_out[:, None], np.stack([guard_x, guard_y], axis=-1), opp_target[:, 1])
        opp_delta = opp_target - s.pos[:, 2:]
        opp_dist = np.hypot(opp_delta[..., 0], opp_delta[..., 1])
        opp_step = np.minimum(opp_dist, np.array([c.defender_speed, c.goalie_speed]) * dt)
        new_pos[:, 2:] += opp_delta * (opp_step / np.maximum(opp_dist, 1e-12))[..., None]
        self._separate(new_pos, regions)
        s.vel[:] = (new_pos - pos_before) / dt
        s.pos[:] = new_pos
        to_ball = s.ball[:, None] - s.pos[:, 2:]
        s.heading[:, 2:] = np.arctan2(to_ball[..., 1], to_ball[..., 0])

        # -- the ball: grabs, dribble losses, kicks
        holder = s.holder.copy()
        ball_vel = s.ball_vel.copy()
        free = holder < 0
        gap = np.hypot(*(s.ball[:, None] - s.pos[:, :2]).transpose(2, 0, 1)) - _CONTACT
        slow = np.hypot(s.ball_vel[:, 0], s.ball_vel[:, 1]) <= c.receive_max_speed
        tries = running & (act == A.GET_BALL) & (free & slow)[:, None] & (gap <= c.grab_reach)
        tries[:, 1] &= ~tries[:, 0]  # both at once: attacker1 goes first
        grabbed = tries & (u[:, _U_GRAB : _U_GRAB + 2] < c.grab_success)
        nudged = tries & ~grabbed
        end |= tries
        any_grab = grabbed.any(axis=1)
        holder = np.where(any_grab, np.argmax(grabbed, axis=1), holder)
        nudge_angle = s.heading[rows, np.argmax(nudged, axis=1)] + (u[:, _U_SPIN] - 0.5) * np.pi
        ball_vel = np.where(nudged.any(axis=1)[:, None], 0.3 * _unit(nudge_angle), ball_vel)
        ball_vel = np.where(any_grab[:, None], 0.0, ball_vel)

        h = np.clip(holder, 0, 1)
        held = holder >= 0
        drop = held & dribbling[rows, h] & running[rows, h] & (u[rows, _U_LOSS + h] < c.dribble_loss_rate * dt)
        aim_error = err - np.where(turning, turn, 0.0)  # after this tick's turn
        kick = held & aiming[rows, h] & running[rows, h] & (np.abs(aim_error[rows, h]) < c.aim_tolerance)
        is_pass = act[rows, h] == A.PASS
        miskick = kick & (u[rows, _U_MISKICK + h] < c.miskick_probability)
        kick_dir = aim_angle[rows, h] + z[rows, _N_KICK_ANGLE + h] * np.where(is_pass, c.pass_angle_noise, c.kick_angle_noise)
        kick_dir = np.where(miskick, s.heading[rows, h] + (u[rows, _U_SPIN + h] - 0.5) * np.pi, kick_dir)
        kick_speed = np.where(is_pass, c.pass_speed, c.kick_speed) * np.maximum(0.1, 1 + c.kick_speed_noise * z[rows, _N_KICK_SPEED + h])
        kick_speed = np.where(miskick, 0.4, kick_speed)
        release = drop | kick
        holder_heading = s.heading[rows, h]
        ball_vel = np.where(kick[:, None], _unit(kick_dir) * kick_speed[:, None], ball_vel)
        ball_vel = np.where(drop[:, None], _unit(holder_heading) * 0.4, ball_vel)
        end[rows, h] |= drop
        s.kicked[rows, h] |= kick

        # -- opponents touch the ball: the defender clears or steals, the goalie blocks
        opp_gap = np.hypot(*(s.ball[:, None] - s.pos[:, 2:]).transpose(2, 0, 1)) - _CONTACT
        reach = opp_gap <= c.opponent_reach
        in_def_region = np.all(
            (s.ball >= regions[:, 0, 0] - _CONTACT) & (s.ball <= regions[:, 0, 1] + _CONTACT), axis=1
        )
        holding_now = (holder >= 0) & ~release
        clear = reach[:, 0] & in_def_region & (~holding_now | (u[:, _U_STEAL] < c.steal_rate * dt))
        stolen = clear & holding_now
        end[rows, h] |= stolen & (act[rows, h] != ACTION_NONE)
        # Straight back would hit the robot in front of the defender: it sweeps to a random side.
        sweep = np.where(u[:, _U_CLEAR_SIDE] < 0.5, 1.0, -1.0)
        clear_dir = np.where(d > 0, np.pi, 0.0) + sweep * c.clear_side_angle + c.clear_angle_noise * z[:, _N_CLEAR_ANGLE]
        clear_speed = c.clear_speed * np.maximum(0.1, 1 + 0.2 * z[:, _N_CLEAR_SPEED])
        ball_vel = np.where(clear[:, None], _unit(clear_dir) * clear_speed[:, None], ball_vel)
        ghost = np.where(release | stolen, s.holder, s.ghost)  # the ball leaves its holder's front
        holder = np.where(release | clear, -1, holder)
        outcome[reach[:, 1]] = Outcome.BLOCK

        # -- move the ball
        held = holder >= 0
        h = np.clip(holder, 0, 1)
        front = s.pos[rows, h] + _unit(s.heading[rows, h]) * _CONTACT
        released = (s.holder >= 0) & ~held
        start_ball = np.where(released[:, None], s.pos[rows, np.clip(s.holder, 0, 1)] + _unit(s.heading[rows, np.clip(s.holder, 0, 1)]) * _CONTACT, s.ball)
        speed_b = np.hypot(ball_vel[:, 0], ball_vel[:, 1])
        new_speed = np.maximum(speed_b - c.ball_friction * dt, 0.0)
        mean_speed = 0.5 * (speed_b + new_speed)
        rolled = start_ball + ball_vel * (mean_speed / np.maximum(speed_b, 1e-12) * dt)[:, None]
        ball_vel = ball_vel * (new_speed / np.maximum(speed_b, 1e-12))[:, None]
        new_ball = np.where(held[:, None], front, rolled)
        ball_vel = np.where(held[:, None], s.vel[rows, h], ball_vel)

        # -- a free ball meets robots: the goalie blocks, an attacker traps, others deflect
        seg = new_ball - start_ball
        seg_len2 = np.maximum((seg**2).sum(axis=1), 1e-12)
        rel = s.pos - start_ball[:, None]
        along = np.clip((rel * seg[:, None]).sum(axis=2) / seg_len2[:, None], 0.0, 1.0)
        closest = start_ball[:, None] + along[..., None] * seg[:, None]
        sep = np.hypot(*(closest - s.pos).transpose(2, 0, 1))
        approaching = (ball_vel[:, None] * (s.pos - start_ball[:, None])).sum(axis=2) > 0
        touch = ~held[:, None] & (sep <= _CONTACT) & approaching
        touch[rows, np.clip(ghost, 0, 3)] &= ghost < 0
        first = np.argmin(np.where(touch, along, np.inf), axis=1)
        hit = touch.any(axis=1)
        outcome[hit & (first == 3)] = Outcome.BLOCK
        hit_att = hit & (first < 2)
        fa = np.clip(first, 0, 1)
        trap = hit_att & (new_speed <= c.receive_max_speed) & (u[rows, _U_RECEIVE + fa] < c.receive_probability)
        holder = np.where(trap, fa, holder)
        end[rows, fa] |= trap & (act[rows, fa] != ACTION_NONE)
        bounce = hit & ~trap & (first != 3)
        fr = np.clip(first, 0, 3)
        normal = closest[rows, fr] - s.pos[rows, fr]
        normal /= np.maximum(np.hypot(normal[:, 0], normal[:, 1]), 1e-12)[:, None]
        vn = (ball_vel * normal).sum(axis=1)
        bounced_vel = ball_vel - ((1 + c.ball_restitution) * np.minimum(vn, 0.0))[:, None] * normal
        new_ball = np.where(bounce[:, None], s.pos[rows, fr] + normal * (_CONTACT + 1e-3), new_ball)
        ball_vel = np.where(bounce[:, None], bounced_vel, ball_vel)
        h = np.clip(holder, 0, 1)
        new_ball = np.where(trap[:, None], s.pos[rows, h] + _unit(s.heading[rows, h]) * _CONTACT, new_ball)
        ball_vel = np.where(trap[:, None], 0.0, ball_vel)

        # -- lines: goal, close, out
        over_x = np.abs(new_ball[:, 0]) > f.half_length + f.ball_radius
        over_y = np.abs(new_ball[:, 1]) > f.half_width + f.ball_radius
        line_x = np.sign(new_ball[:, 0]) * (f.half_length + f.ball_radius)
        dx = new_ball[:, 0] - ball_before[:, 0]
        frac = np.clip((line_x - ball_before[:, 0]) / np.where(np.abs(dx) > 1e-12, dx, 1e-12), 0.0, 1.0)
        cross_y = np.abs(ball_before[:, 1] + frac * (new_ball[:, 1] - ball_before[:, 1]))
        attacked_end = np.sign(new_ball[:, 0]) == d
        exits = (over_x | over_y) & (outcome == Outcome.NONE)
        end_line = over_x & attacked_end & (cross_y <= f.half_width)
        outcome[exits] = Outcome.OUT
        outcome[exits & end_line & (cross_y <= f.goal_half_width + f.close_margin)] = Outcome.CLOSE
        outcome[exits & end_line & (cross_y < f.goal_half_width)] = Outcome.GOAL

        ghost_gap = np.hypot(*(new_ball - s.pos[rows, np.clip(ghost, 0, 3)]).T)
        s.ghost[:] = np.where((ghost >= 0) & (ghost_gap <= _CONTACT) & (holder < 0), ghost, -1)
        s.ball[:] = new_ball
        s.ball_vel[:] = ball_vel
        s.holder[:] = holder
        s.step += 1
        outcome[(outcome == Outcome.NONE) & (s.step * dt >= c.time_limit - 1e-9)] = Outcome.TIMEOUT

        # -- bookkeeping: ended actions ask for a decision; ended trials freeze
        end &= acting
        s.action[end] = ACTION_NONE
        s.must_decide |= end
        s.decision_step[end] = np.broadcast_to(s.step[:, None], end.shape)[end]
        ended = outcome != Outcome.NONE
        s.outcome[:] = outcome
        s.done[:] = ended
        s.must_decide[ended] = False
        s.action[ended] = ACTION_NONE
        return _REWARD[outcome], ended

    def _aim_points(self, s: FieldArrays, goal: np.ndarray, d: np.ndarray, mate: np.ndarray) -> np.ndarray:
        """Where each attacker's kick or pass would go: the goal corner whose line from
        the ball passes farthest from the goalie, or the teammate."""
        inset = FIELD.goal_half_width - self.config.kick_aim_margin
        corners = goal[:, None] + np.array([[0.0, inset], [0.0, -inset]])  # (n, 2, 2)
        line = corners - s.ball[:, None]
        rel = s.pos[:, None, 3] - s.ball[:, None]
        along = np.clip((rel * line).sum(-1) / np.maximum((line**2).sum(-1), 1e-12), 0.0, 1.0)
        clearance = np.hypot(*(rel - along[..., None] * line).transpose(2, 0, 1))
        corner = corners[np.arange(len(goal)), np.argmax(clearance, axis=1)]
        return np.where((s.action == A.PASS)[..., None], mate, corner[:, None])

    def _separate(self, pos: np.ndarray, regions: np.ndarray) -> None:
        """Push overlapping robots apart, keeping each where it may stand.

        Attackers share an overlap between them; an attacker gives way to an
        opponent, and an opponent gives way to an attacker the carpet's edge pins.
        (The defender's and goalie's regions are too far apart for them to meet.)
        """
        f = FIELD
        gap = 2 * f.robot_radius
        carpet = np.array([f.carpet_half_length - f.robot_radius, f.carpet_half_width - f.robot_radius])

        def parting(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            """Unit vector from b to a and the overlap, for arrays of positions."""
            delta = a - b
            dist = np.hypot(delta[..., 0], delta[..., 1])
            # Coincident robots part along x (any fixed direction would do).
            nrm = np.where(dist[..., None] > 1e-9, delta / np.maximum(dist, 1e-9)[..., None], (1.0, 0.0))
            return nrm, np.maximum(gap - dist, 0.0)[..., None]

        for _ in range(3):
            for o in (2, 3):
                nrm, overlap = parting(pos[:, :2], pos[:, o : o + 1])
                pos[:, :2] += nrm * overlap
            pos[:, :2] = np.clip(pos[:, :2], -carpet, carpet)
            for o in (2, 3):
                nrm, overlap = parting(pos[:, o : o + 1], pos[:, :2])
                pos[:, o] += (nrm * overlap).sum(axis=1)
            pos[:, 2:] = np.clip(pos[:, 2:], regions[:, :, 0], regions[:, :, 1])
            # An attacker in contact with an opponent cannot give way to its teammate.
            to_opponents = pos[:, :2, None] - pos[:, None, 2:]
            stuck = (np.hypot(to_opponents[..., 0], to_opponents[..., 1]) < gap + 1e-6).any(axis=2)
            share = np.where(stuck[:, :1] == stuck[:, 1:], 0.5, np.where(stuck[:, :1], 0.0, 1.0))  # attacker1's share
            nrm, overlap = parting(pos[:, 1], pos[:, 0])
            pos[:, 0] -= share * nrm * overlap
            pos[:, 1] += (1.0 - share) * nrm * overlap
            pos[:, :2] = np.clip(pos[:, :2], -carpet, carpet)
