"""The tick of the soccer rules, compiled with numba: the one implementation of the rules.

:class:`cbharl_sim.soccer.SoccerBatch` owns the state arrays and calls
:func:`advance` once per tick for the whole batch. The kernel is plain scalar
code, one field at a time, so a field's trajectory cannot depend on the batch
it runs in; it reads its random draws from the per-field blocks the batch
prepares (a fixed number per tick, see ``U_*`` and ``N_*``).

The semantics are documented in :mod:`cbharl_sim.soccer`; this module is pure
Python + numpy + numba (no rclpy).
"""

from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np

from cbharl_framework.compiled import njit
from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.vocabulary import ACTION_NONE, OUTCOME_REWARD, Action, Outcome

# Per-tick draws of one field, by column (+ attacker index where there are two).
U_GRAB, U_MISKICK, U_LOSS, U_RECEIVE, U_SPIN = 0, 2, 4, 6, 8
U_STEAL, U_CLEAR_SIDE = 10, 11
N_UNIFORM = 12
N_KICK_ANGLE, N_KICK_SPEED = 0, 2
N_CLEAR_ANGLE, N_CLEAR_SPEED = 4, 5
N_NORMAL = 6

NONE = ACTION_NONE
WAIT, GET_BALL, DRIBBLE, DODGE_LEFT, DODGE_RIGHT, KICK, PASS, SUPPORT = (int(a) for a in Action)
O_NONE, O_GOAL, O_CLOSE, O_BLOCK, O_OUT, O_TIMEOUT = (int(o) for o in Outcome)
REWARD = np.array([OUTCOME_REWARD[o] for o in Outcome])  # by outcome (a compile-time constant)

HALF_LENGTH, HALF_WIDTH = FIELD.half_length, FIELD.half_width
CARPET_X = FIELD.carpet_half_length - FIELD.robot_radius
CARPET_Y = FIELD.carpet_half_width - FIELD.robot_radius
GOAL_HALF_WIDTH, CLOSE_MARGIN, BALL_RADIUS = FIELD.goal_half_width, FIELD.close_margin, FIELD.ball_radius
PENALTY_DEPTH, PENALTY_HALF_WIDTH = FIELD.penalty_depth, FIELD.penalty_half_width
ROBOT_GAP = 2 * FIELD.robot_radius
CONTACT = FIELD.robot_radius + FIELD.ball_radius
SUPPORT_X_LIMIT = HALF_LENGTH - 0.75  # support spots stay out of the penalty areas
SUPPORT_Y_LIMIT = HALF_WIDTH - 0.2

#: The config as numba reads it (a namedtuple of floats, one per SimConfig field).
Params = collections.namedtuple("Params", [f.name for f in dataclasses.fields(SimConfig)])


def params(config: SimConfig) -> Params:
    return Params(**{k: float(v) for k, v in dataclasses.asdict(config).items()})


#: A batch of fields as the kernel reads and writes it, one argument for numba
#: (:attr:`cbharl_sim.soccer.SoccerBatch.arrays`: the batch's own arrays, not copies):
#: every array of :class:`~cbharl_sim.soccer.FieldArrays` (first axis: the field), and each
#: field's block of noise draws, ``uniform`` ``(B, block, N_UNIFORM)`` and ``normal``
#: ``(B, block, N_NORMAL)``, with ``cursor`` ``(B,)``, its next row.
BatchArrays = collections.namedtuple(
    "BatchArrays",
    "ball ball_vel pos vel heading holder action action_time kicked ghost clearances defender_touches cleared_last start "
    "must_decide decision_step decisions "
    "attack_direction trial step outcome trial_return done uniform normal cursor",
)


@njit
def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


@njit
def home_region(p, d, robot):
    """(x_lo, y_lo, x_hi, y_hi) of the defender's (robot 2) or goalie's (3) region."""
    if robot == 2:
        near, far, half = p.defender_near_x, p.defender_far_x, p.defender_half_width
    else:
        near, far, half = HALF_LENGTH - PENALTY_DEPTH, HALF_LENGTH, PENALTY_HALF_WIDTH
    return min(near * d, far * d), -half, max(near * d, far * d), half


@njit
def first_clear_spot(spots, regions, margin, taken, clearance):
    """The first of ``spots`` (k, 2) outside every region (n, 2 [min, max], 2) by ``margin`` and at least
    ``clearance`` from every point of ``taken``; -1 if none is (a reset's rejection sampling)."""
    for k in range(spots.shape[0]):
        x, y = spots[k, 0], spots[k, 1]
        clear = True
        for r in range(regions.shape[0]):
            lo, hi = regions[r, 0], regions[r, 1]
            if lo[0] - margin <= x <= hi[0] + margin and lo[1] - margin <= y <= hi[1] + margin:
                clear = False
                break
        for t in range(taken.shape[0]):
            if clear and np.hypot(x - taken[t, 0], y - taken[t, 1]) < clearance:
                clear = False
        if clear:
            return k
    return -1


@njit
def _inside(x, y, region, margin):
    return region[0] - margin <= x <= region[2] + margin and region[1] - margin <= y <= region[3] + margin


@njit
def _give_way(pos, i, mover, other):
    """Move robot ``mover`` of field ``i`` straight away from robot ``other`` until they just touch, if they overlap."""
    dx, dy = pos[i, mover, 0] - pos[i, other, 0], pos[i, mover, 1] - pos[i, other, 1]
    dist = math.hypot(dx, dy)
    if dist < ROBOT_GAP:
        nx, ny = (dx / dist, dy / dist) if dist > 1e-9 else (1.0, 0.0)
        pos[i, mover, 0] += nx * (ROBOT_GAP - dist)
        pos[i, mover, 1] += ny * (ROBOT_GAP - dist)


@njit
def _keep_attackers_on_carpet(pos, i):
    for r in (0, 1):
        pos[i, r, 0] = min(max(pos[i, r, 0], -CARPET_X), CARPET_X)
        pos[i, r, 1] = min(max(pos[i, r, 1], -CARPET_Y), CARPET_Y)


@njit
def _separate(pos, i, p, d):
    """Push overlapping robots of field ``i`` apart, keeping each where it may stand.

    Attackers share an overlap between them; an attacker gives way to an
    opponent, and an opponent gives way to an attacker the carpet's edge pins.
    (The defender's and goalie's regions are too far apart for them to meet.)
    Up to three rounds; a round that moves nobody ends them, since the rounds after it would
    start from the same positions and move nobody either (most ticks: no robot touches another).
    """
    first = 2 if p.defender_on_field else 3  # an absent defender touches nothing
    for _ in range(3):
        before = (pos[i, 0, 0], pos[i, 0, 1], pos[i, 1, 0], pos[i, 1, 1], pos[i, 2, 0], pos[i, 2, 1], pos[i, 3, 0], pos[i, 3, 1])
        for o in range(first, 4):
            for r in (0, 1):
                _give_way(pos, i, r, o)
        _keep_attackers_on_carpet(pos, i)
        for o in range(first, 4):
            for r in (0, 1):
                _give_way(pos, i, o, r)
            reg = home_region(p, d, o)
            pos[i, o, 0] = min(max(pos[i, o, 0], reg[0]), reg[2])
            pos[i, o, 1] = min(max(pos[i, o, 1], reg[1]), reg[3])
        # An attacker in contact with an opponent cannot give way to its teammate.
        stuck0 = stuck1 = False
        for o in range(first, 4):
            stuck0 |= math.hypot(pos[i, 0, 0] - pos[i, o, 0], pos[i, 0, 1] - pos[i, o, 1]) < ROBOT_GAP + 1e-6
            stuck1 |= math.hypot(pos[i, 1, 0] - pos[i, o, 0], pos[i, 1, 1] - pos[i, o, 1]) < ROBOT_GAP + 1e-6
        share = 0.5 if stuck0 == stuck1 else (0.0 if stuck0 else 1.0)  # attacker1's share
        dx, dy = pos[i, 1, 0] - pos[i, 0, 0], pos[i, 1, 1] - pos[i, 0, 1]
        dist = math.hypot(dx, dy)
        if dist < ROBOT_GAP:
            nx, ny = (dx / dist, dy / dist) if dist > 1e-9 else (1.0, 0.0)
            overlap = ROBOT_GAP - dist
            pos[i, 0, 0] -= share * nx * overlap
            pos[i, 0, 1] -= share * ny * overlap
            pos[i, 1, 0] += (1 - share) * nx * overlap
            pos[i, 1, 1] += (1 - share) * ny * overlap
        _keep_attackers_on_carpet(pos, i)
        if (pos[i, 0, 0], pos[i, 0, 1], pos[i, 1, 0], pos[i, 1, 1], pos[i, 2, 0], pos[i, 2, 1], pos[i, 3, 0], pos[i, 3, 1]) == before:
            return


@njit
def _aim(pos, i, holder, act, gx):
    """Where the holder's kick goes: the attacked goal's centre (KICK_TO_GOAL), or the teammate (PASS)."""
    if act == PASS:
        return pos[i, 1 - holder, 0], pos[i, 1 - holder, 1]
    return gx, 0.0


@njit
def _kick_direction(ball, pos, heading, i, holder, act, gx):
    """The direction the holder turns the ball to and kicks it in: from the ball to its aim point.

    A robot within CONTACT of the aim point (standing in the goal mouth) has the ball at or beyond
    it: no heading puts the ball behind the point, so the aim counts as reached along the robot's
    heading (else it turned back and forth around the point until the time limit).
    """
    ax, ay = _aim(pos, i, holder, act, gx)
    if math.hypot(ax - pos[i, holder, 0], ay - pos[i, holder, 1]) <= CONTACT:
        return heading[i, holder]
    return math.atan2(ay - ball[i, 1], ax - ball[i, 0])


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _attackers_act(p, b, i, d, gx, end, running, aim_error):
    """Phase 1: each attacker's action for this tick (turning, walking, dribbling); marks the actions that end
    (``end``), the ones that run (``running``) and a kick's remaining aim error."""
    ball, pos, heading, holder = b.ball, b.pos, b.heading, b.holder
    action, action_time, kicked, start = b.action, b.action_time, b.kicked, b.start
    dt = p.dt
    for r in range(2):
        a = action[i, r]
        if a == NONE:
            continue
        action_time[i, r] += dt
        t = action_time[i, r]
        hold = holder[i] == r
        mate_holds = holder[i] == 1 - r
        kick_action = a == KICK or a == PASS
        needs_ball = (a == DRIBBLE or a == DODGE_LEFT or a == DODGE_RIGHT or kick_action) and not kicked[i, r]
        cannot = (needs_ball and not hold) or (a == SUPPORT and hold) or (a == GET_BALL and (hold or mate_holds))
        # (Losing the ball mid-action ends the action at the tick of the loss, below.)
        if cannot and t >= p.fail_duration:
            end[r] = True
        if (a == WAIT and t >= p.wait_duration) or (a == GET_BALL and t >= p.get_ball_timeout):
            end[r] = True
        if (a == SUPPORT and t >= p.support_duration) or (kick_action and kicked[i, r] and t >= p.kick_recovery):
            end[r] = True
        if cannot:
            continue
        running[r] = True
        mx, my = pos[i, r, 0], pos[i, r, 1]
        dribbling = a == DRIBBLE or a == DODGE_LEFT or a == DODGE_RIGHT
        walking = a == GET_BALL or a == SUPPORT
        aiming = kick_action and not kicked[i, r]
        goal_angle = math.atan2(-my, gx - mx)
        walk_dist = 0.0
        if a == DRIBBLE:
            desired = goal_angle
        elif a == DODGE_LEFT:
            desired = goal_angle + p.dodge_angle
        elif a == DODGE_RIGHT:
            desired = goal_angle - p.dodge_angle
        elif aiming:
            desired = _kick_direction(ball, pos, heading, i, r, a, gx)
        elif walking:
            if a == SUPPORT:
                side = 1.0 if my >= ball[i, 1] else -1.0
                tx = min(max(ball[i, 0] + d * p.support_advance, -SUPPORT_X_LIMIT), SUPPORT_X_LIMIT)
                ty = min(max(ball[i, 1] + side * p.support_lateral, -SUPPORT_Y_LIMIT), SUPPORT_Y_LIMIT)
            else:
                tx, ty = ball[i, 0], ball[i, 1]
            walk_dist = math.hypot(tx - mx, ty - my)
            desired = math.atan2(ty - my, tx - mx)
        else:  # WAIT
            continue
        err = _wrap(desired - heading[i, r])
        turn = min(max(err, -p.turn_rate * dt), p.turn_rate * dt)
        heading[i, r] = _wrap(heading[i, r] + turn)
        aim_error[r] = err - turn
        if dribbling or walking:
            speed = (p.dribble_speed if dribbling else p.walk_speed) * max(0.0, math.cos(err))
            if walking:
                approach = max(walk_dist - CONTACT, 0.0) if a == GET_BALL else walk_dist
                speed = min(speed, approach / dt)
            pos[i, r, 0] += math.cos(heading[i, r]) * speed * dt
            pos[i, r, 1] += math.sin(heading[i, r]) * speed * dt
        if dribbling:
            dribbled = math.hypot(pos[i, r, 0] - start[i, r, 0], pos[i, r, 1] - start[i, r, 1])
            to_goal = math.hypot(ball[i, 0] - gx, ball[i, 1])
            if a == DRIBBLE and (dribbled >= p.dribble_distance or to_goal <= p.dribble_stop_distance):
                end[r] = True
            if a != DRIBBLE and dribbled >= p.dodge_distance:
                end[r] = True
            if t >= p.blocked_after and dribbled < 0.25 * p.dribble_speed * t:
                end[r] = True  # blocked by a robot in the way


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _opponents_move(p, b, i, d, gx, old):
    """Phase 2: the opponents react to the ball where it was ``opponent_reaction_time`` ago (its velocity
    extrapolated back): to the ball inside their region; outside, the defender back to its home (the region's
    centre), the goalie on the ball's line to its goal. Then robots are pushed apart and velocities set from
    ``old`` positions."""
    ball, ball_vel, pos, vel, heading = b.ball, b.ball_vel, b.pos, b.vel, b.heading
    dt = p.dt
    seen_x = ball[i, 0] - ball_vel[i, 0] * p.opponent_reaction_time
    seen_y = ball[i, 1] - ball_vel[i, 1] * p.opponent_reaction_time
    for o in range(2 if p.defender_on_field else 3, 4):
        reg = home_region(p, d, o)
        tx, ty = seen_x, seen_y
        if not _inside(seen_x, seen_y, reg, 0.0):
            if o == 2:
                tx, ty = 0.5 * (reg[0] + reg[2]), 0.5 * (reg[1] + reg[3])
            else:
                tx = gx - d * p.goalie_depth
                ty = p.goalie_tracking * seen_y * p.goalie_depth / max(abs(gx - seen_x), p.goalie_depth)
                ty = min(max(ty, -GOAL_HALF_WIDTH), GOAL_HALF_WIDTH)
        dx, dy = tx - pos[i, o, 0], ty - pos[i, o, 1]
        dist = math.hypot(dx, dy)
        reach = (p.defender_speed if o == 2 else p.goalie_speed) * dt
        if dist > reach:
            dx, dy = dx * reach / dist, dy * reach / dist
        pos[i, o, 0] += dx
        pos[i, o, 1] += dy
    _separate(pos, i, p, d)
    for k in range(4):
        vel[i, k, 0] = (pos[i, k, 0] - old[k, 0]) / dt
        vel[i, k, 1] = (pos[i, k, 1] - old[k, 1]) / dt
    for o in (2, 3):
        heading[i, o] = math.atan2(ball[i, 1] - pos[i, o, 1], ball[i, 0] - pos[i, o, 0])


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _grab(p, b, i, u, running, end):
    """Phase 3: an attacker getting a slow free ball grabs it (or pushes it away); the holder and the ball's velocity."""
    ball, ball_vel, pos, heading, action, ghost = b.ball, b.ball_vel, b.pos, b.heading, b.action, b.ghost
    h = b.holder[i]
    vx, vy = ball_vel[i, 0], ball_vel[i, 1]
    if h < 0 and math.hypot(vx, vy) <= p.receive_max_speed:
        for r in range(2):
            ex, ey = ball[i, 0] - pos[i, r, 0], ball[i, 1] - pos[i, r, 1]
            dist = max(math.hypot(ex, ey), 1e-12)
            # A robot cannot grab a ball that is passing through it (it just left it) or running away
            # from it faster than it walks: a robbed attacker does not win back the clearance at its feet.
            escaping = r == ghost[i] or (vx * ex + vy * ey) / dist > p.walk_speed
            if running[r] and action[i, r] == GET_BALL and dist - CONTACT <= p.grab_reach and not escaping:
                end[r] = True
                if u[U_GRAB + r] < p.grab_success:
                    h = r
                    vx = vy = 0.0
                else:  # the grab pushes the ball away
                    spin = heading[i, r] + (u[U_SPIN + r] - 0.5) * math.pi
                    vx, vy = p.loose_ball_speed * math.cos(spin), p.loose_ball_speed * math.sin(spin)
                break  # both at once: attacker1 goes first
    return h, vx, vy


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _release(p, b, i, u, z, gx, h, vx, vy, running, end, aim_error):
    """Phase 4: the holder loses the ball while dribbling, or kicks it (aimed, noisy, maybe a miskick); whether
    the ball left it, and its velocity."""
    ball, pos, heading, action, kicked = b.ball, b.pos, b.heading, b.action, b.kicked
    dt = p.dt
    release = False
    if h >= 0 and running[h]:
        a = action[i, h]
        if (a == DRIBBLE or a == DODGE_LEFT or a == DODGE_RIGHT) and u[U_LOSS + h] < p.dribble_loss_rate * dt:
            vx, vy = p.loose_ball_speed * math.cos(heading[i, h]), p.loose_ball_speed * math.sin(heading[i, h])
            end[h] = True
            release = True
        elif (a == KICK or a == PASS) and not kicked[i, h] and abs(aim_error[h]) < p.aim_tolerance:
            noise = p.pass_angle_noise if a == PASS else p.kick_angle_noise
            direction = _kick_direction(ball, pos, heading, i, h, a, gx) + noise * z[N_KICK_ANGLE + h]
            speed = (p.pass_speed if a == PASS else p.kick_speed) * max(0.1, 1 + p.kick_speed_noise * z[N_KICK_SPEED + h])
            if u[U_MISKICK + h] < p.miskick_probability:
                direction = heading[i, h] + (u[U_SPIN + h] - 0.5) * math.pi
                speed = p.loose_ball_speed
            vx, vy = speed * math.cos(direction), speed * math.sin(direction)
            kicked[i, h] = True
            release = True
    return release, vx, vy


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _opponents_touch(p, b, i, u, z, d, bx0, by0, h, vx, vy, release, end):
    """Phase 5: the defender clears or steals the ball at its feet, the goalie blocks it; the holder, the ball's
    velocity and the outcome so far (``O_BLOCK`` or ``O_NONE``)."""
    pos, action, ghost = b.pos, b.action, b.ghost
    clearances, defender_touches, cleared_last = b.clearances, b.defender_touches, b.cleared_last
    dt = p.dt
    result = O_NONE
    def_gap = math.hypot(bx0 - pos[i, 2, 0], by0 - pos[i, 2, 1]) - CONTACT
    goalie_gap = math.hypot(bx0 - pos[i, 3, 0], by0 - pos[i, 3, 1]) - CONTACT
    holding_now = h >= 0 and not release
    clear = (
        p.defender_on_field
        and def_gap <= p.opponent_reach
        and _inside(bx0, by0, home_region(p, d, 2), CONTACT)
        and (not holding_now or u[U_STEAL] < p.steal_rate * dt)
    )
    stolen = clear and holding_now
    if stolen and action[i, h] != NONE:
        end[h] = True
    if clear:
        # An AIBO kick (the attackers' kick model), aimed as a defender clears: away from its goal, towards
        # the nearer touch line (a ball on the axis: a random side), clear_angle off straight back.
        if by0 != 0.0:
            side = 1.0 if by0 > 0 else -1.0
        else:
            side = (1.0 if u[U_CLEAR_SIDE] < 0.5 else -1.0) * d  # mirrored with the field
        direction = (math.pi if d > 0 else 0.0) - d * side * p.clear_angle + p.kick_angle_noise * z[N_CLEAR_ANGLE]
        speed = p.kick_speed * max(0.1, 1 + p.kick_speed_noise * z[N_CLEAR_SPEED])
        vx, vy = speed * math.cos(direction), speed * math.sin(direction)
        clearances[i] += 1
        defender_touches[i] += 1
    if release or stolen:
        ghost[i] = h  # the ball leaves its holder's front, through its body
    if release or clear:
        h = -1
    cleared_last[i] = clear or (cleared_last[i] and h < 0 and not release)
    if goalie_gap <= p.opponent_reach:
        result = O_BLOCK
    return h, vx, vy, result


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _move_ball(p, b, i, u, holder0, h, vx, vy, end, result):
    """Phase 6: the ball moves: at its holder's front, or rolling with friction until it meets a robot (the
    goalie blocks, an attacker may trap it, others deflect it); its new place and velocity, the holder, the outcome."""
    ball, pos, vel, heading, action, ghost = b.ball, b.pos, b.vel, b.heading, b.action, b.ghost
    defender_touches, cleared_last = b.defender_touches, b.cleared_last
    dt = p.dt
    if h >= 0:
        nbx = pos[i, h, 0] + math.cos(heading[i, h]) * CONTACT
        nby = pos[i, h, 1] + math.sin(heading[i, h]) * CONTACT
        vx, vy = vel[i, h, 0], vel[i, h, 1]
    else:
        if holder0 >= 0:  # released this tick: from the front of the robot that held it
            sx = pos[i, holder0, 0] + math.cos(heading[i, holder0]) * CONTACT
            sy = pos[i, holder0, 1] + math.sin(heading[i, holder0]) * CONTACT
        else:
            sx, sy = ball[i, 0], ball[i, 1]
        speed = math.hypot(vx, vy)
        new_speed = max(speed - p.ball_friction * dt, 0.0)
        if speed > 1e-12:
            mean = 0.5 * (speed + new_speed) / speed * dt
            nbx, nby = sx + vx * mean, sy + vy * mean
            vx, vy = vx * new_speed / speed, vy * new_speed / speed
        else:
            nbx, nby = sx, sy
            vx = vy = 0.0
        # a free ball meets robots: the goalie blocks, an attacker may trap, others deflect
        segx, segy = nbx - sx, nby - sy
        seg2 = max(segx * segx + segy * segy, 1e-12)
        first, first_t, cx, cy = -1, 2.0, 0.0, 0.0
        for k in range(4):
            if k == ghost[i] or (k == 2 and not p.defender_on_field):
                continue
            rx, ry = pos[i, k, 0] - sx, pos[i, k, 1] - sy
            tk = min(max((rx * segx + ry * segy) / seg2, 0.0), 1.0)
            qx, qy = sx + tk * segx, sy + tk * segy
            approaching = vx * rx + vy * ry > 0
            if approaching and math.hypot(qx - pos[i, k, 0], qy - pos[i, k, 1]) <= CONTACT and tk < first_t:
                first, first_t, cx, cy = k, tk, qx, qy
        if first == 3:
            result = O_BLOCK
        elif first >= 0:
            trap = first < 2 and new_speed <= p.receive_max_speed and u[U_RECEIVE + first] < p.receive_probability
            cleared_last[i] = False
            if first == 2:
                defender_touches[i] += 1
            if trap:
                h = first
                if action[i, h] != NONE:
                    end[h] = True
                nbx = pos[i, h, 0] + math.cos(heading[i, h]) * CONTACT
                nby = pos[i, h, 1] + math.sin(heading[i, h]) * CONTACT
                vx = vy = 0.0
            else:
                nx, ny = cx - pos[i, first, 0], cy - pos[i, first, 1]
                norm = max(math.hypot(nx, ny), 1e-12)
                nx, ny = nx / norm, ny / norm
                vn = min(vx * nx + vy * ny, 0.0)
                vx -= (1 + p.ball_restitution) * vn * nx
                vy -= (1 + p.ball_restitution) * vn * ny
                nbx = pos[i, first, 0] + nx * (CONTACT + 1e-3)
                nby = pos[i, first, 1] + ny * (CONTACT + 1e-3)
    return nbx, nby, vx, vy, h, result


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _lines(bx0, by0, nbx, nby, d, result):
    """Phase 7: a ball that crossed a line from ``(bx0, by0)`` to ``(nbx, nby)``: goal, close (beside the attacked
    goal) or out; ``result`` unchanged otherwise."""
    if result == O_NONE and (abs(nbx) > HALF_LENGTH + BALL_RADIUS or abs(nby) > HALF_WIDTH + BALL_RADIUS):
        result = O_OUT
        line_x = math.copysign(HALF_LENGTH + BALL_RADIUS, nbx)
        if abs(nbx) > HALF_LENGTH + BALL_RADIUS and line_x * d > 0:
            dx = nbx - bx0
            frac = min(max((line_x - bx0) / dx, 0.0), 1.0) if abs(dx) > 1e-12 else 1.0
            cross = abs(by0 + frac * (nby - by0))
            if cross < GOAL_HALF_WIDTH:
                result = O_GOAL
            elif cross <= GOAL_HALF_WIDTH + CLOSE_MARGIN:
                result = O_CLOSE
    return result


@njit(inline="always")  # one function for numba: the phases share the field's registers
def _ask_and_end(b, i, end, result, reward):
    """Phase 8: the ended actions ask for a decision; a trial with an outcome ends (its reward, robots frozen)."""
    action, must_decide, decision_step, step = b.action, b.must_decide, b.decision_step, b.step
    outcome, done, trial_return = b.outcome, b.done, b.trial_return
    for r in range(2):
        if end[r] and action[i, r] != NONE:
            action[i, r] = NONE
            must_decide[i, r] = True
            decision_step[i, r] = step[i]
    if result != O_NONE:
        outcome[i] = result
        done[i] = True
        reward[i] = REWARD[result]
        trial_return[i] += reward[i]
        for r in range(2):
            must_decide[i, r] = False
            action[i, r] = NONE


@njit
def advance(p, b, reward):
    """One tick of every running field of ``b`` (:data:`BatchArrays`); finished ones (``done``) are left as they are.

    Writes ``reward`` (team reward of the tick, per field) and returns nothing;
    ``done``/``outcome`` tell which trials ended. Advances each running field's
    draw ``cursor`` by one row. A field's tick is the phases above, in order.
    """
    ball, ball_vel, pos, holder, ghost, step, done = b.ball, b.ball_vel, b.pos, b.holder, b.ghost, b.step, b.done
    uniform, normal, cursor = b.uniform, b.normal, b.cursor
    dt = p.dt
    # A field's scratch, allocated once per tick of the batch (a numba allocation per field was a tenth of the tick).
    end = np.zeros(2, dtype=np.bool_)
    running = np.zeros(2, dtype=np.bool_)
    aim_error = np.zeros(2)
    old = np.zeros(pos.shape[1:])
    for i in range(ball.shape[0]):
        reward[i] = 0.0
        if done[i]:
            continue
        u = uniform[i, cursor[i]]
        z = normal[i, cursor[i]]
        cursor[i] += 1
        d = float(b.attack_direction[i])
        gx = HALF_LENGTH * d  # attacked goal centre (gx, 0)
        bx0, by0 = ball[i, 0], ball[i, 1]
        holder0 = holder[i]
        end[:] = False
        running[:] = False
        aim_error[:] = 0.0
        old[:] = pos[i]
        _attackers_act(p, b, i, d, gx, end, running, aim_error)
        _opponents_move(p, b, i, d, gx, old)
        h, vx, vy = _grab(p, b, i, u, running, end)
        release, vx, vy = _release(p, b, i, u, z, gx, h, vx, vy, running, end, aim_error)
        h, vx, vy, result = _opponents_touch(p, b, i, u, z, d, bx0, by0, h, vx, vy, release, end)
        nbx, nby, vx, vy, h, result = _move_ball(p, b, i, u, holder0, h, vx, vy, end, result)
        result = _lines(bx0, by0, nbx, nby, d, result)
        # A ball that has left its last holder's body (or is held again) can meet that robot again.
        if ghost[i] >= 0 and (h >= 0 or math.hypot(nbx - pos[i, ghost[i], 0], nby - pos[i, ghost[i], 1]) > CONTACT):
            ghost[i] = -1
        ball[i, 0], ball[i, 1] = nbx, nby
        ball_vel[i, 0], ball_vel[i, 1] = vx, vy
        holder[i] = h
        step[i] += 1
        if result == O_NONE and step[i] * dt >= p.time_limit - 1e-9:
            result = O_TIMEOUT
        _ask_and_end(b, i, end, result, reward)


@njit
def decided_or_ended(b, was_done):
    """A robot of a running field of ``b`` must decide, a field's trial ended since ``was_done``, or no field runs:
    where a run between two decisions stops (:func:`advance_until_decision`, ``SoccerBatch.step_until_decision``)."""
    running = False
    for i in range(b.done.shape[0]):
        if b.done[i]:
            if not was_done[i]:
                return True
        else:
            running = True
            if b.must_decide[i, 0] or b.must_decide[i, 1]:
                return True
    return not running


@njit
def advance_until_decision(p, b, reward, max_ticks):
    """:func:`advance`, tick after tick (at least one), until :func:`decided_or_ended`, a field's block of draws
    is used up (new draws are Python's), or ``max_ticks``; the number of ticks. ``reward`` is the last tick's."""
    block = b.uniform.shape[1]
    was_done = b.done.copy()
    ticks = 0
    while ticks < max_ticks or ticks == 0:
        advance(p, b, reward)
        ticks += 1
        if decided_or_ended(b, was_done):
            return ticks
        for i in range(b.done.shape[0]):
            if b.cursor[i] == block:
                return ticks
    return ticks


@njit
def apply_command(b, i, robot, a):
    """Attacker ``robot`` of field ``i`` of ``b`` (:data:`BatchArrays`) starts action ``a``: what an accepted command does.

    :meth:`cbharl_sim.soccer.SoccerBatch.command` checks the commands and applies
    them with this before the tick (:func:`apply_commands`); the experiment
    engine's compiled loop calls it for the decisions it makes.
    """
    b.action[i, robot] = a
    b.action_time[i, robot] = 0.0
    b.kicked[i, robot] = False
    b.start[i, robot, 0] = b.pos[i, robot, 0]  # dribble distances count from here
    b.start[i, robot, 1] = b.pos[i, robot, 1]
    b.must_decide[i, robot] = False
    b.decisions[i, robot] += 1


@njit
def apply_commands(b, given, actions):
    """:func:`apply_command` for each (field, attacker) ``given`` a command in ``actions`` (one call per tick)."""
    for i in range(given.shape[0]):
        for robot in range(given.shape[1]):
            if given[i, robot]:
                apply_command(b, i, robot, actions[i, robot])
