"""The soccer rules core: determinism, batching, symmetry, outcomes, opponents, contacts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.scripted import scripted_actions
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import ACTION_NONE, N_ACTIONS, Action, Outcome

pytestmark = pytest.mark.unit

CONTACT = FIELD.robot_radius + FIELD.ball_radius


def random_commands(batch: SoccerBatch, rng: np.random.Generator) -> np.ndarray:
    return np.where(batch.s.must_decide, rng.integers(0, N_ACTIONS, (batch.n_fields, 2)), -1)


def play(batch: SoccerBatch, ticks: int, policy_seed: int = 0) -> list[np.ndarray]:
    """Step a batch with random commands, auto-resetting; return every tick's full state."""
    rng = np.random.default_rng(policy_seed)
    batch.reset()
    history = []
    for _ in range(ticks):
        batch.step(random_commands(batch, rng))
        history.append(np.concatenate([batch.s.pos.ravel(), batch.s.ball.ravel(), batch.s.outcome, batch.s.holder]))
        batch.reset(np.flatnonzero(batch.s.done))
    return history


def test_same_seed_same_trajectory():
    a = play(SoccerBatch(SimConfig(), 11, range(3)), 400)
    b = play(SoccerBatch(SimConfig(), 11, range(3)), 400)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    c = play(SoccerBatch(SimConfig(), 12, range(3)), 400)
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_batch_equals_single_fields():
    """A field's trajectory depends on its seed and commands only, not on the batch."""
    sessions = [0, 1, 2, 3, 4]
    batch = SoccerBatch(SimConfig(), 7, sessions)
    singles = [SoccerBatch(SimConfig(), 7, [k]) for k in sessions]
    commands = np.random.default_rng(3)
    batch.reset()
    for single in singles:
        single.reset()
    for _ in range(600):
        acts = random_commands(batch, commands)
        batch.step(acts)
        for k, single in enumerate(singles):
            single.step(acts[k : k + 1])
            assert np.array_equal(single.s.pos[0], batch.s.pos[k])
            assert np.array_equal(single.s.ball[0], batch.s.ball[k])
            assert single.s.outcome[0] == batch.s.outcome[k]
        done = np.flatnonzero(batch.s.done)
        batch.reset(done)
        for k in done:
            singles[k].reset()


def test_attacking_minus_x_is_the_half_turned_game():
    """Same seed, same commands: the half-turned trajectory, until a float knife-edge parts the two copies.

    The half-turn is exact in the rules but not in floating point (cos(h + pi) is not exactly -cos(h)),
    so a threshold met to the last bit on one side can be missed on the other: a decision taken on one
    side only, or a step taken on one side only (a robot turned exactly across its path walks at
    max(0, cos(err)) of its speed). A field whose decisions or state part is compared no further; a rule
    that breaks the symmetry parts every field at once, so most trials must end as mirror images.
    """
    n = 12
    east = SoccerBatch(SimConfig(), 5, range(n), attack_direction=1)
    west = SoccerBatch(SimConfig(), 5, range(n), attack_direction=-1)
    east.reset()
    west.reset()
    together = np.ones(n, dtype=bool)
    finished_together = np.zeros(n, dtype=bool)
    for _ in range(1500):
        together &= (east.s.must_decide == west.s.must_decide).all(axis=1)
        acts = np.where(east.s.must_decide, scripted_actions(east.s.ball, east.s.holder, east.s.attack_direction), -1)
        east.step(acts)
        west.step(np.where(west.s.must_decide & together[:, None], acts, -1))
        together &= (np.abs(west.s.pos + east.s.pos) <= 1e-6).all(axis=(1, 2))
        together &= (np.abs(west.s.ball + east.s.ball) <= 1e-6).all(axis=1)
        together &= west.s.outcome == east.s.outcome
        finished_together |= together & east.s.done
        if east.s.done.all():
            break
    assert finished_together.sum() >= n // 2, f"only {finished_together.sum()} of {n} trials ended as mirror images"


def free_ball(ball, velocity, attack_direction=1):
    """A field where a free ball rolls as given, attackers far away, the goalie aside."""
    batch = SoccerBatch(SimConfig(), 0, [0], attack_direction=attack_direction)
    batch.reset()
    batch.s.pos[0, :2] = [[-0.5, -1.5], [-0.5, 1.5]]
    batch.s.pos[0, 3] = (2.375 * attack_direction, -0.6 * np.sign(ball[1]))
    batch.s.ball[0] = ball
    batch.s.ball_vel[0] = velocity
    waits = np.full((1, 2), int(Action.WAIT))
    rewards = []
    for _ in range(200):
        rewards.append(batch.step(np.where(batch.s.must_decide, waits, -1)).reward[0])
        if batch.s.done[0]:
            break
    return batch, rewards


@pytest.mark.parametrize(
    "ball, velocity, attack_direction, outcome",
    [
        ((2.45, 0.1), (2.0, 0.0), 1, Outcome.GOAL),
        ((-2.45, 0.1), (-2.0, 0.0), -1, Outcome.GOAL),
        ((2.45, 0.55), (2.0, 0.0), 1, Outcome.CLOSE),
        ((2.45, -0.6), (2.0, 0.0), 1, Outcome.CLOSE),
        ((2.45, 0.75), (2.0, 0.0), 1, Outcome.OUT),
        ((-2.45, 0.1), (-2.0, 0.0), 1, Outcome.OUT),  # our own goal is not a goal
        ((0.0, 1.6), (0.0, 2.0), 1, Outcome.OUT),  # side line
    ],
)
def test_line_outcomes_and_rewards(ball, velocity, attack_direction, outcome):
    batch, rewards = free_ball(ball, velocity, attack_direction)
    assert Outcome(batch.s.outcome[0]) == outcome
    assert sum(rewards) == (100.0 if outcome == Outcome.GOAL else -100.0)
    assert rewards[-1] == sum(rewards)  # only the last tick is rewarded


def test_goalie_touch_is_block():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    goalie = batch.s.pos[0, 3].copy()
    batch.s.pos[0, :2] = [[-2.5, -1.5], [-2.5, 1.5]]
    batch.s.ball[0] = goalie - (0.6, 0.0)
    batch.s.ball_vel[0] = (1.5, 0.0)
    for _ in range(40):
        batch.step(np.where(batch.s.must_decide, int(Action.WAIT), -1))
        if batch.s.done[0]:
            break
    assert batch.s.outcome[0] == Outcome.BLOCK


def test_timeout_truncates_with_zero_reward():
    config = dataclasses.replace(SimConfig(), time_limit=5.0)
    batch = SoccerBatch(config, 0, [0])
    batch.reset()
    batch.s.pos[0, :2] = [[-2.5, -1.5], [-2.5, 1.5]]
    rewards = []
    while not batch.s.done[0]:
        rewards.append(batch.step(np.where(batch.s.must_decide, int(Action.WAIT), -1)).reward[0])
    assert batch.s.outcome[0] == Outcome.TIMEOUT
    assert len(rewards) == round(5.0 / config.dt) and not any(rewards)


def in_regions(batch: SoccerBatch) -> np.ndarray:
    regions = batch.home_regions(batch.s.attack_direction)  # (B, 2, 2, 2)
    opp = batch.s.pos[:, 2:]
    return np.all((opp >= regions[:, :, 0] - 1e-9) & (opp <= regions[:, :, 1] + 1e-9), axis=-1)


def test_opponents_stay_home_and_robots_never_overlap():
    """1,000 random trials: no opponent leaves its region; no two robots overlap."""
    batch = SoccerBatch(SimConfig(), 21, range(50), attack_direction=[1, -1] * 25)
    rng = np.random.default_rng(0)
    batch.reset()
    trials = 0
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    min_gap = np.inf
    while trials < 1000:
        batch.step(random_commands(batch, rng))
        assert in_regions(batch).all()
        for i, j in pairs:
            gap = np.hypot(*(batch.s.pos[:, i] - batch.s.pos[:, j]).T)
            min_gap = min(min_gap, gap.min())
        done = np.flatnonzero(batch.s.done)
        trials += len(done)
        batch.reset(done)
    assert min_gap >= 2 * FIELD.robot_radius - 1e-6


def test_start_positions_follow_the_rules():
    batch = SoccerBatch(SimConfig(), 4, range(200))
    batch.reset()
    s = batch.s
    assert np.all(s.ball == 0.0)
    regions = batch.home_regions(1)
    np.testing.assert_allclose(s.pos[:, 2:], np.broadcast_to(regions.mean(axis=1), (200, 2, 2)))
    att = s.pos[:, :2]
    assert np.all(np.abs(att[..., 0]) <= FIELD.half_length) and np.all(np.abs(att[..., 1]) <= FIELD.half_width)
    others = np.concatenate([np.zeros((200, 1, 2)), s.pos[:, 2:]], axis=1)
    for k in range(2):
        assert np.all(np.hypot(*(att[:, k, None] - others).transpose(2, 0, 1)) >= 0.4)
    assert np.all(np.hypot(*(att[:, 0] - att[:, 1]).T) >= 0.4)
    assert s.must_decide.all() and not s.done.any()


def test_finished_fields_are_masked_until_reset():
    batch = SoccerBatch(SimConfig(), 0, [0, 1])
    batch.reset()
    batch.s.pos[0, :2] = [[-2.5, -1.5], [-2.5, 1.5]]
    batch.s.ball[0], batch.s.ball_vel[0] = (2.45, 0.75), (2.0, 0.0)
    while not batch.s.done[0]:
        batch.step(np.where(batch.s.must_decide, int(Action.WAIT), -1))
    frozen = batch.s.take(np.array([0]))
    for _ in range(20):
        batch.step(np.where(batch.s.must_decide, int(Action.WAIT), -1))
    assert np.array_equal(batch.s.pos[0], frozen.pos[0]) and batch.s.step[0] == frozen.step[0]
    assert not batch.s.must_decide[0].any()
    batch.reset([0])
    assert not batch.s.done[0] and batch.s.trial[0] == 1 and batch.s.step[0] == 0


def test_a_command_starts_the_action_where_the_robot_stands():
    config = SimConfig()
    batch = SoccerBatch(config, 0, [0, 1])
    batch.reset()
    s = batch.s
    s.pos[:, :2] += 0.3  # away from where the trial started
    s.kicked[:], s.action_time[:] = True, 5.0  # left over from a previous action
    where = s.pos[:, :2].copy()
    batch.step(np.array([[int(Action.DRIBBLE_TO_GOAL), -1], [ACTION_NONE, int(Action.SUPPORT)]]))
    commanded = np.array([[True, False], [False, True]])
    assert s.action.tolist() == [[Action.DRIBBLE_TO_GOAL, ACTION_NONE], [ACTION_NONE, Action.SUPPORT]]
    assert np.array_equal(s.must_decide, ~commanded) and np.array_equal(s.decisions, commanded.astype(int))
    assert np.array_equal(s.start[commanded], where[commanded]) and not s.kicked[commanded].any()
    assert np.allclose(s.action_time[commanded], config.dt)  # restarted, then one tick


def test_bad_commands_are_refused_with_the_reason():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    with pytest.raises(ValueError, match="not a known action"):
        batch.step(np.array([[N_ACTIONS, -1]]))
    batch.step(np.array([[int(Action.WAIT), int(Action.WAIT)]]))
    with pytest.raises(ValueError, match="not deciding"):
        batch.step(np.array([[int(Action.WAIT), -1]]))
    with pytest.raises(ValueError, match="shape"):
        batch.step(np.zeros((2, 2), dtype=int))


def test_robot_asks_for_a_decision_when_its_action_ends():
    config = SimConfig()
    batch = SoccerBatch(config, 0, [0])
    batch.reset()
    batch.step(np.array([[int(Action.WAIT), int(Action.DRIBBLE_TO_GOAL)]]))  # attacker2 has no ball: fails
    ticks = {0: None, 1: None}
    for tick in range(1, 60):
        batch.step(None)
        for robot in (0, 1):
            if ticks[robot] is None and batch.s.must_decide[0, robot]:
                ticks[robot] = tick + 1
                assert batch.s.action[0, robot] == ACTION_NONE
                assert batch.s.decision_step[0, robot] == batch.s.step[0]
    assert ticks[0] == round(config.wait_duration / config.dt)
    assert ticks[1] == round(config.fail_duration / config.dt)


def test_get_ball_then_hold_and_kick():
    batch = SoccerBatch(SimConfig(), 2, [0])
    batch.reset()
    held = False
    for _ in range(400):
        s = batch.s
        acts = np.where(s.must_decide, scripted_actions(s.ball, s.holder, s.attack_direction), -1)
        batch.step(acts)
        if s.holder[0] >= 0:
            held = True
            holder = s.holder[0]
            front = s.pos[0, holder] + CONTACT * np.array([np.cos(s.heading[0, holder]), np.sin(s.heading[0, holder])])
            np.testing.assert_allclose(s.ball[0], front, atol=1e-9)
        if s.done[0]:
            break
    assert held


def test_generator_states_resume_exactly():
    a = SoccerBatch(SimConfig(), 9, range(3))
    rng = np.random.default_rng(1)
    a.reset()
    for _ in range(150):
        a.step(random_commands(a, rng))
        a.reset(np.flatnonzero(a.s.done))
    saved_rng, saved_states, saved_fields = (
        np.random.default_rng(1),
        a.generator_states(),
        a.s.take(np.arange(3)),
    )
    saved_rng.bit_generator.state = rng.bit_generator.state
    b = SoccerBatch(SimConfig(), 0, range(3))
    b.set_generator_states(saved_states)
    b.s.put(np.arange(3), saved_fields)
    for _ in range(300):
        a.step(random_commands(a, rng))
        b.step(random_commands(b, saved_rng))
        assert np.array_equal(a.s.pos, b.s.pos) and np.array_equal(a.s.ball, b.s.ball)
        for batch in (a, b):
            batch.reset(np.flatnonzero(batch.s.done))


def run_between_decisions(batch: SoccerBatch, commands: int, fast: bool, max_ticks: int) -> list[np.ndarray]:
    """Random commands at each decision; between decisions either one step_until_decision call or step() per tick."""
    rng = np.random.default_rng(5)
    batch.reset()
    s, history = batch.s, []
    for _ in range(commands):
        batch.reset(np.flatnonzero(s.done))
        actions = random_commands(batch, rng)
        if fast:
            ticks = batch.step_until_decision(actions, max_ticks)
        else:
            batch.step(actions)
            ticks = 1
            while ticks < max_ticks and not (s.done.any() or (s.must_decide & ~s.done[:, None]).any()):
                batch.step()
                ticks += 1
        history.append(np.concatenate([[ticks], s.pos.ravel(), s.ball.ravel(), s.outcome, s.holder, s.step, batch.arrays.cursor]))
    return history


@pytest.mark.parametrize("max_ticks", [1, 7, 10**6])
def test_the_run_between_decisions_is_the_same_ticks_in_one_call(max_ticks):
    # Three fields (one decides while the others play on), over many blocks of random draws.
    slow = run_between_decisions(SoccerBatch(SimConfig(), 3, range(3)), 2500, False, max_ticks)
    fast = run_between_decisions(SoccerBatch(SimConfig(), 3, range(3)), 2500, True, max_ticks)
    assert all(np.array_equal(a, b) for a, b in zip(slow, fast))
    ticks = np.array([h[0] for h in fast])
    assert ticks.max() <= max_ticks and (max_ticks == 1 or ticks.max() > 1)
    with pytest.raises(ValueError, match="max_ticks must be at least 1, got 0"):
        SoccerBatch(SimConfig(), 3, [0]).step_until_decision(max_ticks=0)
    finished = SoccerBatch(SimConfig(), 3, [0])  # a batch whose every field is done stops at once, whatever the limit
    assert finished.s.done.all() and finished.step_until_decision(max_ticks=10**9) == 1


def test_a_deciding_robot_can_be_made_to_decide_again_from_this_step():
    batch = SoccerBatch(SimConfig(), 3, [0])
    batch.reset()
    for _ in range(4):
        batch.step()  # nobody commands: both stand, deciding since step 0
    assert batch.s.decision_step[0].tolist() == [0, 0] and batch.s.step[0] == 4
    batch.decide_again(0, 1)
    assert batch.s.decision_step[0].tolist() == [0, 4] and batch.s.must_decide[0].all()
    batch.step(np.array([[int(Action.GET_BALL), -1]]))
    with pytest.raises(ValueError, match="field 0, attacker 0 is not deciding: it cannot decide again"):
        batch.decide_again(0, 0)


@pytest.mark.parametrize(
    "away_speed, grabbed",
    [(-1.0, True), (0.0, True), (0.9 * SimConfig().walk_speed, True), (1.1 * SimConfig().walk_speed, False), (1.2, False)],
)
def test_a_ball_running_away_faster_than_the_robot_walks_is_not_grabbed(away_speed, grabbed):
    """GET_BALL grabs a ball in reach unless it runs away from the robot faster than the robot walks."""
    config = dataclasses.replace(SimConfig(), grab_success=1.0)
    batch = SoccerBatch(config, 0, [0])
    batch.reset()
    s = batch.s
    s.pos[0, :2] = [[-1.0, 0.0], [-2.5, 1.5]]
    s.heading[0, 0] = 0.0
    s.ball[0] = [-1.0 + CONTACT + 0.5 * config.grab_reach, 0.0]
    s.ball_vel[0] = [away_speed, 0.0]
    batch.step(np.array([[int(Action.GET_BALL), int(Action.WAIT)]]))
    assert (s.holder[0] == 0) == grabbed


@pytest.mark.parametrize("seed", range(3))
def test_a_holder_standing_in_the_goal_mouth_kicks_at_once(seed):
    """Within CONTACT of the goal's centre no heading puts the ball behind the aim point: the kick goes.

    (The robot used to turn back and forth around the point, holding the ball, until the time limit.)
    """
    batch = SoccerBatch(SimConfig(), seed, [0])
    batch.reset()
    s = batch.s
    robot = np.array([FIELD.half_length - 0.14, -0.078])
    s.pos[0, :2] = [robot, [-2.5, 1.5]]
    s.pos[0, 3] = [FIELD.half_length - 0.45, 0.3]  # the goalie clear of the robot
    s.heading[0, 0] = 0.578
    s.holder[0] = 0
    s.ball[0] = robot + CONTACT * np.array([np.cos(0.578), np.sin(0.578)])
    commands = np.array([[int(Action.KICK_TO_GOAL), int(Action.WAIT)]])
    for _ in range(5):
        batch.step(commands)
        commands = np.where(s.must_decide, int(Action.WAIT), -1)
        assert np.linalg.norm(s.pos[0, 0] - robot) < 1e-9  # nothing pushed the robot: it aims standing
        if s.holder[0] < 0:
            break
    assert s.holder[0] < 0
