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

    Available actions (the action mask): each action's precondition is declared
    once, ``vocabulary.ACTION_PRECONDITION``, over the attacker's
    :class:`~cbharl_sim.vocabulary.Possession`, and applied by
    :mod:`cbharl_sim.availability`:

    ============== ==========================================================
    MINE           DRIBBLE_TO_GOAL, DODGE_LEFT, DODGE_RIGHT, KICK_TO_GOAL, PASS
    MATE           WAIT, SUPPORT
    FREE_NEAREST   GET_BALL
    FREE_COMING    GET_BALL, WAIT
    FREE_FARTHER   GET_BALL, WAIT, SUPPORT
    ============== ==========================================================

    What the idle actions mean (decided from soccer sense): WAIT and
    SUPPORT are the moves of the attacker *off* the ball. The holder must play
    the ball (the 2005 rules forbid holding it without playing it). A free ball
    is the business of the attacker nearer to where it will be in 1 s: that one
    must go for it, unless the ball is rolling to it (a pass), when it may wait
    for it. Only the farther attacker may support or wait. So no state lets both
    attackers idle while the ball lies still, and no trial stalls for lack of
    play. Learners choose only among these (random, greedy, heuristic, the max
    of the update); the simulator node refuses a command outside them, with its
    reason, and has the robot decide again (:meth:`SoccerBatch.decide_again`).
    The kernel below still makes an action whose precondition lapses mid-action
    (say the teammate traps the ball during a GET_BALL) fail after
    ``fail_duration``.

    ============== ======================================================================
    WAIT (0)       stand still for ``wait_duration`` (keeps the ball if holding it)
    GET_BALL (1)   walk to the ball; on reaching it one grab, which succeeds with
                   ``grab_success`` (else the ball is nudged away and the action fails).
                   A ball running away from the robot faster than it walks, or passing
                   through it (it has just left it), is not reached: the robot follows it;
                   gives up after ``get_ball_timeout``; if the teammate or the robot
                   itself holds the ball, it does nothing and ends after
                   ``fail_duration``. A ball that gets away (failed grab, dribble
                   loss, miskick) rolls off at ``loose_ball_speed``
    DRIBBLE_TO_GOAL (2)  needs the ball: walk with it towards the attacked goal at
                   ``dribble_speed`` for ``dribble_distance`` or until the ball is within
                   ``dribble_stop_distance`` of the goal; loses the ball at
                   ``dribble_loss_rate``; fails as blocked if after ``blocked_after``
                   it made less than a quarter of its expected progress (a robot in
                   the way). The HAQL rule's action (``HAQL_RULE_ACTION``)
    DODGE_LEFT (3), DODGE_RIGHT (4)  needs the ball: dribble ``dodge_distance`` at
                   ``dodge_angle`` to the left/right of the line to the goal
    KICK_TO_GOAL (5)  needs the ball: turn with it to aim at the attacked goal's
                   centre (a robot standing within reach of that point, in the goal
                   mouth, has the ball at or past it and kicks along its heading),
                   then kick at ``kick_speed``; direction noise
                   ``kick_angle_noise``, relative speed noise ``kick_speed_noise``
                   (an ERS-7 power kick: 2.15 m mean roll, about 10 degrees to the
                   side; Hausknecht 2009, see the settings), a miskick with
                   ``miskick_probability``; ends ``kick_recovery`` later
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
    ball when it is inside their region. Otherwise the defender walks back to
    its home, the centre of its region, and the goalie guards its goal
    ``goalie_depth`` in front of the goal line, ``goalie_tracking`` of the way
    from the goal's centre to the line from the ball to the goal centre (a
    goalie on the front edge of its area, as the paper's literal rule puts it,
    leaves no shot at the goal; decided and measured). Both act on
    the ball as they saw it ``opponent_reaction_time`` ago (its position minus
    its velocity times that time): the latency of an AIBO's vision, world model
    and walk. A defender that reaches a free ball in its region clears it; a
    ball held within its reach is taken at ``steal_rate`` and cleared. Any
    goalie touch ends the trial as ``BLOCK``.

    The clearance (rules v5) is an AIBO kick, the attackers' kick model with
    its ERS-7 figures (``kick_speed``, ``kick_speed_noise``,
    ``kick_angle_noise``), aimed as a defender clears: away from its goal and
    towards the nearer touch line, ``clear_angle`` (45 degrees) off straight
    back; a ball exactly on the field's axis goes to a random side. The rules
    count each trial's clearances and defender touches
    (``FieldArrays.clearances``, ``defender_touches``, ``cleared_last``) for
    ``tools/diagnose.py defender``.
    ``defender_on_field = false`` (tests and baselines only) parks the defender
    beyond the carpet (``DEFENDER_OFF_FIELD``), where it touches nothing.
    Why the opponents play so (the clearance, the zone defender, the goalie's
    calibrated tracking) and the rules' versions: ``docs/simulator.md``.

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
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np

from cbharl_sim import seeding
from cbharl_sim import soccer_kernel as kernel
from cbharl_sim.config import FIELD, SimConfig
from cbharl_framework.settings import validate
from cbharl_sim.vocabulary import ACTION_NONE, N_ACTIONS, Outcome

_BLOCK_TICKS = 128  # ticks of draws made ahead per field
#: Where an absent defender (``defender_on_field = false``) stands: beyond the carpet, touching nothing.
DEFENDER_OFF_FIELD = (0.0, -(FIELD.carpet_half_width + 1.0))
_START_CLEARANCE = 0.4


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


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
    clearances: np.ndarray  # (B,) the defender's clearances in this trial
    defender_touches: np.ndarray  # (B,) the defender's touches of the ball in this trial (clearances, deflections)
    cleared_last: np.ndarray  # (B,) bool: the ball's last touch was the defender's clearance
    start: np.ndarray  # (B, 2, 2) where the current action started (dribble distance)
    must_decide: np.ndarray  # (B, 2) bool
    decision_step: np.ndarray  # (B, 2) step at which the robot started waiting
    decisions: np.ndarray  # (B, 2) commands accepted in this trial
    attack_direction: np.ndarray  # (B,) +1 or -1
    trial: np.ndarray  # (B,) trials started on this field, minus one
    step: np.ndarray  # (B,) ticks since the trial started
    outcome: np.ndarray  # (B,) Outcome
    trial_return: np.ndarray  # (B,) team reward summed since the trial started
    done: np.ndarray  # (B,) bool

    def observation(self) -> Observation:
        """The public part of the state (the same arrays, not copies)."""
        return Observation(**{f.name: getattr(self, f.name) for f in dataclasses.fields(Observation)})

    def take(self, idx: np.ndarray) -> "FieldArrays":
        return FieldArrays(**{f.name: getattr(self, f.name)[idx] for f in dataclasses.fields(self)})

    def put(self, idx: np.ndarray, part: "FieldArrays") -> None:
        for f in dataclasses.fields(self):
            getattr(self, f.name)[idx] = getattr(part, f.name)


@dataclasses.dataclass
class Observation:
    """What a player sees of ``B`` fields (noiseless): the public part of :class:`FieldArrays`.

    Cores that decide (cases, learners) read only these attributes, so they take
    a :class:`FieldArrays` or an observation built from a FieldState message alike.
    """

    ball: np.ndarray  # (B, 2)
    ball_vel: np.ndarray  # (B, 2)
    pos: np.ndarray  # (B, 4, 2)
    heading: np.ndarray  # (B, 4)
    holder: np.ndarray  # (B,)
    action: np.ndarray  # (B, 2)
    must_decide: np.ndarray  # (B, 2)
    decision_step: np.ndarray  # (B, 2)
    attack_direction: np.ndarray  # (B,)
    trial: np.ndarray  # (B,)
    step: np.ndarray  # (B,)
    outcome: np.ndarray  # (B,)
    trial_return: np.ndarray  # (B,) team reward summed since the trial started (learners take differences)
    done: np.ndarray  # (B,)

    def field(self, i: int) -> "Observation":
        """The observation of field ``i`` alone (copies, B = 1)."""
        return Observation(**{f.name: getattr(self, f.name)[i : i + 1].copy() for f in dataclasses.fields(self)})

    @classmethod
    def still(cls) -> "Observation":
        """A made-up observation of one field, everything at the centre spot, both attackers deciding.

        With the dtypes of a FieldState's observation, so that a node can load its compiled code
        with it before the first real state (a warm-up).
        """
        zeros = np.zeros(1, dtype=np.int64)
        return cls(
            ball=np.zeros((1, 2)), ball_vel=np.zeros((1, 2)), pos=np.zeros((1, 4, 2)), heading=np.zeros((1, 4)),
            holder=np.full(1, -1, dtype=np.int64), action=np.zeros((1, 2), dtype=np.int64),
            must_decide=np.ones((1, 2), dtype=bool), decision_step=np.zeros((1, 2), dtype=np.int64),
            attack_direction=np.ones(1, dtype=np.int64), trial=zeros.copy(), step=zeros.copy(), outcome=zeros.copy(),
            trial_return=np.zeros(1), done=np.zeros(1, dtype=bool),
        )  # fmt: skip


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

    For compiled loops that tick the batch themselves (the experiment engine):
    ``arrays`` (:data:`~cbharl_sim.soccer_kernel.BatchArrays`, the batch's own
    arrays) and ``params`` (the config as the kernel reads it) are the arguments
    of :func:`~cbharl_sim.soccer_kernel.advance` and
    :func:`~cbharl_sim.soccer_kernel.apply_command`; a field whose ``cursor``
    reaches the end of its block of draws needs :meth:`refill_used_up` before
    its next tick.
    """

    def __init__(
        self,
        config: SimConfig,
        run_seed: int,
        sessions: Sequence[int],
        attack_direction: int | Sequence[int] = 1,
    ) -> None:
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
        self._uniform = np.zeros((n, _BLOCK_TICKS, kernel.N_UNIFORM))
        self._normal = np.zeros((n, _BLOCK_TICKS, kernel.N_NORMAL))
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
            clearances=np.zeros(n, dtype=np.int64),
            defender_touches=np.zeros(n, dtype=np.int64),
            cleared_last=np.zeros(n, dtype=bool),
            start=np.zeros((n, 2, 2)),
            must_decide=np.zeros((n, 2), dtype=bool),
            decision_step=np.zeros((n, 2), dtype=np.int64),
            decisions=np.zeros((n, 2), dtype=np.int64),
            attack_direction=directions,
            trial=np.full(n, -1, dtype=np.int64),
            step=np.zeros(n, dtype=np.int64),
            outcome=np.zeros(n, dtype=np.int64),
            trial_return=np.zeros(n),
            done=np.ones(n, dtype=bool),
        )
        self.arrays = kernel.BatchArrays(
            **{f.name: getattr(self.s, f.name) for f in dataclasses.fields(FieldArrays)},
            uniform=self._uniform, normal=self._normal, cursor=self._cursor,
        )  # fmt: skip

    # ------------------------------------------------------------------ seeding
    def _seed_field(self, i: int, run_seed: int) -> None:
        self.run_seeds[i] = run_seed
        session = int(self.sessions[i])
        self._noise[i] = seeding.generator(run_seed, session, seeding.Stream.FIELD_NOISE)
        self._start[i] = seeding.generator(run_seed, session, seeding.Stream.START_POSITIONS)
        self._refill(i)

    def _refill(self, i: int) -> None:
        gen = self._noise[i]
        self._uniform[i] = gen.random((_BLOCK_TICKS, kernel.N_UNIFORM))
        self._normal[i] = gen.standard_normal((_BLOCK_TICKS, kernel.N_NORMAL))
        self._cursor[i] = 0

    def refill_used_up(self) -> None:
        """New draws for every field whose block of draws the last tick used up."""
        for i in np.flatnonzero(self._cursor == _BLOCK_TICKS):
            self._refill(int(i))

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

    @property
    def config(self) -> SimConfig:
        return self._config

    @config.setter
    def config(self, config: SimConfig) -> None:
        """Replace the tunables (checked); the next tick uses them."""
        validate(config, "simulator config: ")
        self._config = config
        self.params = kernel.params(config)  # the config as the kernel reads it
        # The opponents' home regions of each attack direction: what every reset places robots by.
        self._regions = {
            side: np.array([np.reshape(kernel.home_region(self.params, float(side), robot), (2, 2)) for robot in (2, 3)])
            for side in (1, -1)
        }

    # ---------------------------------------------------------------- geometry
    def home_regions(self, attack_direction: np.ndarray | int = 1) -> np.ndarray:
        """Opponents' home regions as ``(..., 2 [defender, goalie], 2 [min, max], 2 [x, y])``."""
        d = np.asarray(attack_direction)
        return np.where((d > 0)[..., None, None, None], self._regions[1], self._regions[-1])

    # ------------------------------------------------------------------ resets
    def reset(self, fields: Sequence[int] | np.ndarray | None = None) -> None:
        """Start a new trial on ``fields`` (default: all)."""
        idx = np.arange(self.n_fields) if fields is None else np.asarray(fields, dtype=np.int64).reshape(-1)
        s = self.s
        for i in idx:
            d = int(s.attack_direction[i])
            centres = self._regions[d].mean(axis=1)  # (2, 2)
            s.ball[i] = 0.0
            s.ball_vel[i] = 0.0
            s.pos[i, 2:] = centres
            s.vel[i] = 0.0
            s.heading[i, 2:] = np.arctan2(-centres[:, 1], -centres[:, 0])
            if not self._config.defender_on_field:
                s.pos[i, 2] = DEFENDER_OFF_FIELD
            s.pos[i, :2], s.heading[i, :2] = self._start_poses(i, d, centres)
        s.holder[idx] = -1
        s.ghost[idx] = -1
        s.clearances[idx] = 0
        s.defender_touches[idx] = 0
        s.cleared_last[idx] = False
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
        s.trial_return[idx] = 0.0
        s.done[idx] = False

    def _start_poses(self, i: int, d: int, opp_centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rejection-sample the attackers' start poses of field ``i`` (its START stream)."""
        gen = self._start[i]
        f = FIELD
        regions = np.concatenate([self._regions[d], self._regions[-d][1:]])  # defender, both penalty areas
        lim = np.array([f.half_length - f.robot_radius, f.half_width - f.robot_radius])
        taken = np.zeros((5, 2))  # the ball's spot, the opponents, then each attacker placed
        taken[1:3] = opp_centres
        placed = 0
        while placed < 2:
            # Drawn in the attack frame: a field attacking -x starts as the same field turned by 180 degrees.
            cand = (gen.random((64, 2)) * 2 - 1) * lim * d
            k = kernel.first_clear_spot(cand, regions, f.robot_radius, taken[: 3 + placed], _START_CLEARANCE)
            if k >= 0:
                taken[3 + placed] = cand[k]
                placed += 1
        heading = gen.uniform(-np.pi, np.pi, size=2)
        return taken[3:].copy(), heading if d > 0 else _wrap(heading + np.pi)

    # -------------------------------------------------------------------- step
    def step(self, actions: np.ndarray | None = None) -> StepResult:
        """Apply commands, then advance every running field by one tick.

        ``actions`` is ``(B, 2)``: an action id for an attacker that must decide,
        ``-1`` (or :data:`ACTION_NONE`) for no command. A command to a robot that
        is not deciding, or an unknown action id, raises ``ValueError``.
        Finished fields are left as they are.
        """
        s = self.s
        if actions is not None:
            self.command(actions)
        reward = np.zeros(self.n_fields)
        was_done = s.done.copy()
        kernel.advance(self.params, self.arrays, reward)
        self.refill_used_up()
        return StepResult(reward=reward, ended=s.done & ~was_done, decide=s.must_decide.copy())

    def step_until_decision(self, actions: np.ndarray | None = None, max_ticks: int = 1) -> int:
        """:meth:`step`, then more ticks in compiled code while nothing happens; the number of ticks.

        It stops after the tick at which an attacker of a running field must
        decide or a field's trial ends, or after ``max_ticks`` ticks (at least
        one): the same trajectory as calling :meth:`step` (``actions`` on the
        first tick only) until one of these, one call instead of one per tick
        (the lockstep simulator's run between two decisions).
        """
        if max_ticks < 1:
            raise ValueError(f"max_ticks must be at least 1, got {max_ticks}")
        s = self.s
        if actions is not None:
            self.command(actions)
        was_done = s.done.copy()
        reward = np.zeros(self.n_fields)
        ticks = 0
        while True:  # the compiled loop stops for new draws too; those are drawn here, as step draws them
            ticks += kernel.advance_until_decision(self.params, self.arrays, reward, max_ticks - ticks)
            self.refill_used_up()
            if ticks >= max_ticks or kernel.decided_or_ended(self.arrays, was_done):
                return ticks

    def decide_again(self, field: int, robot: int) -> None:
        """Attacker ``robot`` of field ``field``, deciding, decides anew from this step (its ``decision_step``
        becomes ``step``): its command was refused, and whoever decides for it must see a new decision."""
        s = self.s
        if s.done[field] or not s.must_decide[field, robot]:
            raise ValueError(f"field {field}, attacker {robot} is not deciding: it cannot decide again")
        s.decision_step[field, robot] = s.step[field]

    def command(self, actions: np.ndarray) -> None:
        """Apply commands without ticking: ``actions`` as in :meth:`step` (checked the same way)."""
        s = self.s
        actions = np.asarray(actions)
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
        kernel.apply_commands(self.arrays, given, actions.astype(np.int64))
