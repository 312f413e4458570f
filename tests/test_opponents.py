"""The opponents' reactive behaviours: the defender's home, the goalie's guard, their reaction time."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cbharl_sim import soccer_kernel as kernel
from cbharl_sim.config import SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import Action

pytestmark = pytest.mark.unit

DEFENDER, GOALIE = 2, 3


def field(config: SimConfig, ball, velocity=(0.0, 0.0), defender=None) -> SoccerBatch:
    """One field with the attackers out of the way, a free ball as given."""
    batch = SoccerBatch(config, 0, [0])
    batch.reset()
    batch.s.pos[0, :2] = [[-2.5, -1.5], [-2.5, 1.5]]
    batch.s.ball[0] = ball
    batch.s.ball_vel[0] = velocity
    if defender is not None:
        batch.s.pos[0, DEFENDER] = defender
    return batch


def wait(batch: SoccerBatch, ticks: int) -> None:
    for _ in range(ticks):
        batch.step(np.where(batch.s.must_decide, int(Action.WAIT), -1))


def test_the_defender_goes_home_while_the_ball_is_outside_its_region():
    config = SimConfig()
    x_lo, y_lo, x_hi, y_hi = kernel.home_region(kernel.params(config), 1.0, DEFENDER)
    home = np.array([(x_lo + x_hi) / 2, (y_lo + y_hi) / 2])
    # A still ball on the wing in front of the region; the defender starts in the region's near corner.
    batch = field(config, ball=(0.3, 1.5), defender=(x_lo, y_hi))
    wait(batch, int(10.0 / config.dt))
    assert np.linalg.norm(batch.s.pos[0, DEFENDER] - home) < 1e-6
    assert not batch.s.done[0]


def test_the_defender_goes_to_a_ball_inside_its_region():
    config = SimConfig()
    x_lo, y_lo, x_hi, y_hi = kernel.home_region(kernel.params(config), 1.0, DEFENDER)
    ball = np.array([x_lo + 0.2, y_hi - 0.2])
    batch = field(config, ball=ball)
    start = np.linalg.norm(batch.s.pos[0, DEFENDER] - ball)
    wait(batch, 20)
    assert np.linalg.norm(batch.s.pos[0, DEFENDER] - ball) < start - 15 * config.defender_speed * config.dt


@pytest.mark.parametrize("reaction_time", [0.0, 0.5])
def test_the_goalie_reacts_to_the_ball_as_it_was_reaction_time_ago(reaction_time):
    """A ball rolling across the penalty area: the goalie walks to where it saw it."""
    config = dataclasses.replace(SimConfig(), opponent_reaction_time=reaction_time)
    ball, velocity = np.array([2.3, 0.2]), np.array([0.0, 1.0])
    batch = field(config, ball=ball, velocity=velocity)
    batch.s.pos[0, GOALIE] = (2.55, 0.2)
    before = batch.s.pos[0, GOALIE].copy()
    wait(batch, 1)
    step = batch.s.pos[0, GOALIE] - before
    seen = ball - velocity * reaction_time
    towards = (seen - before) / np.linalg.norm(seen - before)
    assert np.linalg.norm(step) == pytest.approx(config.goalie_speed * config.dt)
    assert step @ towards == pytest.approx(np.linalg.norm(step))


@pytest.mark.parametrize("seed", range(5))
def test_a_robbed_attacker_does_not_win_the_clearance_back_at_its_feet(seed):
    """The defender takes the ball from a dribbler and clears it: the ball gets away before anyone holds it again.

    (It used to pass through the robbed attacker, which grabbed it on its next tick: a scrum to the time limit.)
    """
    config = dataclasses.replace(SimConfig(), steal_rate=50.0, grab_success=1.0, receive_probability=1.0)
    batch = SoccerBatch(config, seed, [0])
    batch.reset()
    s = batch.s
    s.pos[0, :2] = [[1.0, 0.0], [-2.5, 1.5]]
    s.heading[0, 0] = 0.0
    s.holder[0] = 0
    s.ball[0] = [1.0 + kernel.CONTACT, 0.0]
    s.pos[0, DEFENDER] = [1.0 + 2 * kernel.CONTACT + 0.01, 0.0]
    commands = np.array([[int(Action.DRIBBLE_TO_GOAL), int(Action.WAIT)]])
    farthest = 0.0
    for _ in range(int(3.0 / config.dt)):
        batch.step(commands)
        commands = np.where(s.must_decide, [[int(Action.GET_BALL), int(Action.WAIT)]], -1)
        if s.done[0] or s.holder[0] >= 0 and farthest > 0:
            break
        farthest = max(farthest, float(np.linalg.norm(s.ball[0] - s.pos[0, 0]) - kernel.CONTACT))
    assert farthest > 2 * 0.12  # the fault's signature is a gap of about 0 (grabbed on the next tick); a weak clearance rolls < 1 m


def test_the_rules_count_the_defenders_clearances_and_know_a_cleared_ball():
    """FieldArrays.clearances / defender_touches / cleared_last, the counters behind tools/diagnose.py defender."""
    config = SimConfig()
    batch = field(config, ball=(1.4, 0.5), defender=(1.4 + kernel.CONTACT + 0.01, 0.5))
    s = batch.s
    for _ in range(40):
        wait(batch, 1)
        if s.clearances[0]:
            break
    assert s.clearances[0] == 1 and s.defender_touches[0] == 1 and s.cleared_last[0]
    assert np.linalg.norm(s.ball_vel[0]) > 0.5  # the ball was cleared, not nudged
    s.holder[0] = 0  # someone has the ball now: its last touch is no longer the clearance
    s.pos[0, 0] = s.ball[0] - (kernel.CONTACT, 0.0)
    wait(batch, 1)
    assert not s.cleared_last[0] and s.clearances[0] == 1
    batch.reset()
    assert s.clearances[0] == 0 and s.defender_touches[0] == 0 and not s.cleared_last[0]


@pytest.mark.parametrize("attack_direction", [1, -1])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_defender_clears_with_an_aibo_kick_away_from_its_goal_towards_the_nearer_touch_line(attack_direction, side):
    """Rules v5: the clearance is the attackers' kick (speed and its noises), clear_angle off straight back."""
    config = SimConfig()
    velocities = []
    for seed in range(40):
        batch = SoccerBatch(config, seed, [0], attack_direction=attack_direction)
        batch.reset()
        s = batch.s
        s.pos[0, :2] = [[-2.5 * attack_direction, -1.5], [-2.5 * attack_direction, 1.5]]
        ball = np.array([1.4 * attack_direction, 0.5 * side])
        s.ball[0] = ball
        s.pos[0, DEFENDER] = ball + (attack_direction * (kernel.CONTACT + 0.01), 0.0)  # between the ball and its goal
        for _ in range(40):
            wait(batch, 1)
            if s.clearances[0]:
                break
        assert s.clearances[0] == 1
        velocities.append(s.ball_vel[0].copy())
    v = np.array(velocities)
    speed = np.linalg.norm(v, axis=1) + config.ball_friction * config.dt  # as kicked, before this tick's roll
    angle_off_back = np.arctan2(v[:, 1] * side, -v[:, 0] * attack_direction)  # + towards the nearer touch line
    assert np.all(-v[:, 0] * attack_direction > 0)  # away from its goal
    assert np.median(angle_off_back) == pytest.approx(config.clear_angle, abs=2.5 * config.kick_angle_noise / np.sqrt(40) + 0.02)
    assert np.std(angle_off_back) == pytest.approx(config.kick_angle_noise, rel=0.4)
    assert np.mean(speed) == pytest.approx(config.kick_speed, rel=3 * config.kick_speed_noise / np.sqrt(40))
