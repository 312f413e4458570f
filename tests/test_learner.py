"""The learners' core: equation 1, equations 4-5, the semi-MDP bookkeeping, the state encoder."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cbharl_agents import encoder, learner as learner_core
from cbharl_agents.heuristics import NoHeuristic, RuleHeuristic
from cbharl_agents.learner import (
    H_EVERY_DECISION,
    H_ONCE,
    POLICY_EQUATION_4,
    POLICY_EXPLOIT,
    POLICY_GREEDY,
    LearnerConfig,
    QTables,
    RobotLearner,
    params,
)
from cbharl_sim import availability
from cbharl_sim.config import SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import HAQL_RULE_ACTION, N_ACTIONS, Action, Outcome, Possession

pytestmark = pytest.mark.unit

ALL = (1 << N_ACTIONS) - 1
MINE = int(availability.MASK_OF_POSSESSION[Possession.MINE])
MATE = int(availability.MASK_OF_POSSESSION[Possession.MATE])


def tables(config=LearnerConfig(), n=1, n_states=4, seed=0):
    return QTables(
        config,
        n_states,
        N_ACTIONS,
        [np.random.default_rng([seed, 0, t]) for t in range(n)],
        [np.random.default_rng([seed, 1, t]) for t in range(n)],
    )


def choose(robot: RobotLearner, state: int, mask: int, suggested: int = -1, t: int = 0) -> int:
    """A training choice of the real decision step (:func:`learner.decide_one`) on table ``t`` with nothing pending,
    so no update: its exploration draws, and with ``once`` the H it keeps; nothing is left pending either."""
    robot.pending_state[t] = -1
    action = learner_core.decide_one(robot.arrays(), robot.tables.params, t, state, mask, 0.0, suggested, True,
                                     POLICY_EQUATION_4)  # fmt: skip
    robot.tables.refill_used_up(np.array([t]))
    robot.pending_state[t] = -1
    return int(action)


def update(robot: RobotLearner, s: int, a: int, reward: float, next_state: int, next_mask: int, bootstrap: bool) -> float:
    """Equation 1 for (s, a) through the real steps: (s, a) made pending, then the next decision in ``next_state``
    (``bootstrap``) or the trial's end (not), ``reward`` after it; the TD error."""
    robot.pending_state[0], robot.pending_action[0], robot.return_at_decision[0] = s, a, 0.0
    p = robot.tables.params
    if bootstrap:
        learner_core.decide_one(robot.arrays(), p, 0, next_state, next_mask, reward, -1, True, POLICY_GREEDY)
    else:
        learner_core.end_one(robot.arrays(), p, 0, next_state, next_mask, reward, False, True)
    robot.pending_state[0] = -1
    return float(robot.last_td[0])


def test_q_update_matches_equation_1_by_hand():
    robot = RobotLearner(tables(), 0)
    q = robot.tables
    q.q[0] = 0.0
    q.q[0, 2, 3] = 0.5  # Q(s, a)
    q.q[0, 1, :] = [0.1, 0.7, 0.2, 0, 0, 0, 0, 0.3]  # max_a' Q(s', a') = 0.7
    td = update(robot, 2, 3, 10.0, 1, ALL, True)
    # 0.5 + 0.9 * (10 + 0.9 * 0.7 - 0.5) = 0.5 + 0.9 * 10.13 = 9.617
    assert q.q[0, 2, 3] == pytest.approx(9.617)
    assert td == pytest.approx(10.13)
    update(robot, 1, 0, -100.0, 2, ALL, False)
    assert q.q[0, 1, 0] == pytest.approx(0.1 + 0.9 * (-100.0 - 0.1))  # terminal: no bootstrap
    assert q.updates[0, 2, 3] == 1 and q.updates[0, 1, 0] == 1 and q.updates.sum() == 2


def test_the_update_maxes_over_the_actions_available_in_the_next_state():
    robot = RobotLearner(tables(), 0)
    q = robot.tables
    q.q[0] = 0.0
    q.q[0, 1, :] = [0.1, 0.7, 0.2, 0, 0, 0, 0, 0.3]  # GET_BALL (0.7) is the best, but not the holder's
    update(robot, 2, 3, 10.0, 1, MINE, True)
    best_available = max(q.q[0, 1, a] for a in range(N_ACTIONS) if (MINE >> a) & 1)  # 0.2, DRIBBLE_TO_GOAL
    assert q.q[0, 2, 3] == pytest.approx(0.9 * (10 + 0.9 * best_available))


@pytest.mark.parametrize("heuristic_update", ["once", "every_decision"])
def test_heuristic_makes_the_suggested_action_greedy(heuristic_update):
    config = dataclasses.replace(LearnerConfig(), exploration=0.0, heuristic_update=heuristic_update)
    robot = RobotLearner(tables(config, n=1, n_states=50), 0)
    q = robot.tables
    plain = np.array([choose(robot, s, ALL) for s in range(50)])
    assert np.array_equal(plain, np.argmax(q.q[0], axis=1))
    suggested = (plain + 3) % N_ACTIONS  # never the greedy action
    once = heuristic_update == "once"
    h = [learner_core.heuristic_value(q.q, q.h, 0, s, suggested[s], ALL, config.eta, once) for s in range(50)]
    assert np.allclose(h, q.q[0].max(axis=1) - q.q[0, np.arange(50), suggested] + config.eta)
    assert np.isnan(q.h).all()  # a query keeps nothing
    assert np.array_equal([choose(robot, s, ALL, suggested[s]) for s in range(50)], suggested)
    assert np.isfinite(q.h).sum() == (50 if once else 0)  # a training choice keeps H with once


def test_a_kept_heuristic_can_be_overruled_by_learning_and_a_recomputed_one_cannot():
    """heuristic_update: once keeps H(s, a) from its first use; every_decision follows Q."""
    for heuristic_update, overruled in (("once", True), ("every_decision", False)):
        robot = RobotLearner(tables(dataclasses.replace(LearnerConfig(), exploration=0.0, heuristic_update=heuristic_update)), 0)
        kick = int(Action.KICK_TO_GOAL)
        assert choose(robot, 2, MINE, kick) == kick
        robot.tables.q[0, 2, kick] -= 50.0  # learning found the suggested action bad
        assert (choose(robot, 2, MINE, kick) != kick) == overruled


def test_h_follows_the_current_q_by_default_as_table_3_computes_it():
    assert LearnerConfig().heuristic_update == "every_decision"
    # The compiled code reads each choice by its name's code, not by its position among the choices.
    assert params(LearnerConfig()).heuristic_update == H_EVERY_DECISION
    assert params(dataclasses.replace(LearnerConfig(), heuristic_update="once")).heuristic_update == H_ONCE


def test_frozen_evaluation_keeps_no_heuristic_value():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    obs = batch.s.observation()
    obs.ball[0] = obs.pos[0, 0]
    obs.holder[0] = 0  # I hold the ball: the rule's action is available
    once = dataclasses.replace(LearnerConfig(), heuristic_update="once")
    learner = RobotLearner(tables(once, n_states=encoder.N_STATES), 0)
    suggestion = np.array([HAQL_RULE_ACTION])
    learner.decide(obs, np.array([0]), suggestion, learning=False)
    learner.decide(obs, np.array([0]), suggestion, learning=False, policy=POLICY_EXPLOIT)
    assert np.isnan(learner.tables.h).all()
    learner.decide(obs, np.array([0]), suggestion)  # training keeps it
    assert np.isfinite(learner.tables.h).sum() == 1


def test_unavailable_actions_are_never_chosen_and_an_unavailable_suggestion_counts_as_none():
    robot = RobotLearner(tables(n_states=5), 0)
    robot.tables.q[0, 1, Action.GET_BALL] = 50.0  # the best value, but not available to the holder
    picks = np.array([choose(robot, 1, MINE) for _ in range(3000)])
    assert set(picks.tolist()) == {a for a in range(N_ACTIONS) if (MINE >> a) & 1}  # random picks range over them
    greedy = dataclasses.replace(LearnerConfig(), exploration=0.0)
    g = RobotLearner(tables(greedy, n_states=5), 0)
    g.tables.q[0, 1, Action.GET_BALL] = 50.0
    best = max((a for a in range(N_ACTIONS) if (MINE >> a) & 1), key=lambda a: g.tables.q[0, 1, a])
    assert choose(g, 1, MINE) == best
    assert choose(g, 1, MINE, int(Action.SUPPORT)) == best  # SUPPORT is not the holder's: H = 0
    assert choose(g, 1, MATE) in (Action.WAIT, Action.SUPPORT)


def test_exploration_rate_and_reproducible_draws():
    a, b = RobotLearner(tables(n=2, n_states=10), 0), RobotLearner(tables(n=2, n_states=10), 0)
    greedy = np.argmax(a.tables.q[0, 3])
    picks = np.array([choose(a, 3, ALL) for _ in range(4000)])
    assert (picks != greedy).mean() == pytest.approx(0.2 * 7 / 8, abs=0.03)
    again = np.array([choose(b, 3, ALL) for _ in range(4000)])
    assert np.array_equal(picks, again)


def test_exploration_read_as_the_exploitation_threshold_of_equation_2():
    literal = RobotLearner(tables(dataclasses.replace(LearnerConfig(), exploration_meaning="exploitation_threshold"),
                                  n_states=10), 0)  # fmt: skip
    greedy = np.argmax(literal.tables.q[0, 3])
    picks = np.array([choose(literal, 3, ALL) for _ in range(4000)])
    assert (picks != greedy).mean() == pytest.approx(0.8 * 7 / 8, abs=0.03)  # greedy only if q <= p = 0.2


def test_semi_mdp_update_uses_the_reward_summed_over_the_macro_action():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n_states=encoder.N_STATES), 0)
    obs.trial_return[0] = 4.0  # the return so far when the decision is made
    first = learner.decide(obs, np.array([0]), np.array([-1]))[0]
    s0 = learner.pending_state[0]
    before = learner.tables.q[0, s0, first]
    for reward in (0.0, 1.5, -0.5, 2.0):  # rewards of the ticks the macro-action lasted, summed by the kernel
        obs.trial_return[0] += reward
    s1 = encoder.encode(obs, 0)[0]
    available = availability.action_mask(obs, 0)[0]
    expected = before + 0.9 * (3.0 + 0.9 * learner.tables.q[0, s1][available].max() - before)
    learner.decide(obs, np.array([0]), np.array([-1]))
    assert learner.tables.q[0, s0, first] == pytest.approx(expected)
    assert learner.return_at_decision[0] == 7.0  # the next decision's reward counts from here


def test_terminal_update_bootstraps_only_after_timeout():
    batch = SoccerBatch(SimConfig(), 0, [0, 1])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n=2, n_states=encoder.N_STATES), 0)
    actions = learner.decide(obs, np.array([0, 1]), np.array([-1, -1]))
    s = learner.pending_state.copy()
    q_before = learner.tables.q[[0, 1], s, actions].copy()
    obs.trial_return[:] = (100.0, 0.0)
    obs.outcome[:] = (Outcome.GOAL, Outcome.TIMEOUT)
    s_end = encoder.encode(obs, 0)
    best_next = learner.tables.q[1, s_end[1]][availability.action_mask(obs, 0)[1]].max()
    learner.end_trial(obs, np.array([0, 1]))
    q = learner.tables.q
    assert q[0, s[0], actions[0]] == pytest.approx(q_before[0] + 0.9 * (100.0 - q_before[0]))
    assert q[1, s[1], actions[1]] == pytest.approx(q_before[1] + 0.9 * (0.9 * best_next - q_before[1]))
    assert np.all(learner.pending_state == -1)


def test_evaluation_decisions_leave_the_table_and_greedy_ones_the_draws():
    batch = SoccerBatch(SimConfig(), 0, [0, 1])
    batch.reset()
    obs = batch.s.observation()
    obs.ball[:] = obs.pos[:, 1]  # the ball at my teammate's feet: I may GET_BALL, WAIT or SUPPORT
    learner = RobotLearner(tables(n=2, n_states=encoder.N_STATES), 0)
    fields = np.array([0, 1])
    learner.decide(obs, fields, np.array([-1, -1]))  # a pending decision, which learning would update
    obs.trial_return[:] = (50.0, -50.0)
    q, cursor, states = learner.tables.q.copy(), learner.tables.draw_cursor.copy(), encoder.encode(obs, 0)
    greedy = learner.decide(obs, fields, np.array([-1, -1]), learning=False, policy=POLICY_GREEDY)
    available = availability.action_mask(obs, 0)
    assert np.array_equal(greedy, np.argmax(np.where(available, q[fields, states], -np.inf), axis=1))
    assert np.array_equal(learner.tables.q, q) and np.array_equal(learner.tables.draw_cursor, cursor)
    assert np.array_equal(learner.pending_state, states) and np.array_equal(learner.pending_action, greedy)
    assert np.array_equal(learner.return_at_decision, obs.trial_return)
    # An available action the greedy choice does not take: without exploration the suggestion wins.
    suggestion = next(int(a) for a in np.flatnonzero(available[0]) if a != greedy[0])
    exploit = learner.decide(obs, fields, np.array([suggestion, -1]), learning=False, policy=POLICY_EXPLOIT)
    assert exploit[0] == suggestion and exploit[1] == greedy[1]
    assert np.array_equal(learner.tables.draw_cursor, cursor)  # no exploration: no draws
    learner.decide(obs, fields, np.array([Action.GET_BALL, -1]), learning=False)  # as trained: draws, no update
    assert np.array_equal(learner.tables.q, q) and np.array_equal(learner.tables.draw_cursor, cursor + 1)


def test_decisions_draw_the_tables_stream_across_blocks():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n_states=encoder.N_STATES), 0)
    twin = RobotLearner(tables(n_states=encoder.N_STATES), 0)
    obs.ball[0] = obs.pos[0, 1]  # the ball at my teammate's feet: I may GET_BALL, WAIT or SUPPORT
    field, state, none = np.array([0]), int(encoder.encode(obs, 0)[0]), np.array([-1])
    mask = int(availability.masks(obs, 0)[0])
    decided = [learner.decide(obs, field, none, learning=False)[0] for _ in range(600)]  # over two blocks of draws
    assert decided == [choose(twin, state, mask) for _ in range(600)]
    assert len(set(decided)) > 1  # explorations among them


def test_rule_heuristic_dribbles_with_the_ball_and_shoots_within_range():
    batch = SoccerBatch(SimConfig(), 0, [0, 1, 2, 3, 4])
    batch.reset()
    batch.s.holder[:] = [0, 1, -1, 0, 0]
    batch.s.ball[3] = (1.5, 0.3)  # 1.24 m from the goal's centre
    batch.s.ball[4] = (1.5, 0.3)  # the same spot, attacking -x: 4.2 m from that goal
    batch.s.attack_direction[4] = -1
    batch.s.ball[1] = batch.s.ball[3]
    fields = np.arange(5)
    shot = int(Action.KICK_TO_GOAL)
    assert RuleHeuristic().suggest(batch.s, 0, fields).tolist() == [HAQL_RULE_ACTION, -1, -1, shot, HAQL_RULE_ACTION]
    assert NoHeuristic().suggest(batch.s, 0, fields).tolist() == [-1] * 5


def test_encoder_is_the_same_in_the_attack_frame():
    east = SoccerBatch(SimConfig(), 4, range(300), attack_direction=1)
    west = SoccerBatch(SimConfig(), 4, range(300), attack_direction=-1)
    east.reset()
    west.reset()
    for robot in (0, 1):
        states = encoder.encode(east.s, robot)
        assert np.array_equal(states, encoder.encode(west.s, robot))
        assert states.min() >= 0 and states.max() < encoder.N_STATES
    # Ball on the centre spot, defender at home: the start states differ by who is nearer the ball and
    # whether the teammate is nearer the goal, all four seen over 300 starts.
    starts = {tuple(np.unravel_index(s, encoder.FEATURE_SIZES)) for s in encoder.encode(east.s, 0)}
    assert {(p, ahead) for p, _, _, ahead, _ in starts} == {(p, a) for p in (Possession.FREE_NEAREST, Possession.FREE_FARTHER) for a in (0, 1)}


def test_encoder_features():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    s = batch.s
    s.ball[0] = (0.5, 0.0)  # 2.2 m from the goal, on its axis
    s.pos[0, 1] = (1.5, 1.0)  # my teammate nearer the goal than the ball
    s.pos[0, 2] = (1.2, 0.1)  # defender in the way
    s.holder[0] = 0
    mine, mate = encoder.encode(s, 0)[0], encoder.encode(s, 1)[0]
    sizes = encoder.FEATURE_SIZES
    assert np.unravel_index(mine, sizes) == (Possession.MINE, 1, 1, 1, 0)
    assert np.unravel_index(mate, sizes)[0] == Possession.MATE
    s.pos[0, 2] = (0.2, 0.1)
    s.ball[0] = (2.0, -0.9)  # within the rule's kick range, on the right
    assert np.unravel_index(encoder.encode(s, 0)[0], sizes)[1:] == (0, 0, 0, 2)  # teammate behind, defender behind
    s.holder[0] = -1
    s.pos[0, 0] = s.ball[0] + (0.1, 0.0)  # the ball is free and I am nearer to it
    assert np.unravel_index(encoder.encode(s, 0)[0], sizes)[0] == Possession.FREE_NEAREST
    assert np.unravel_index(encoder.encode(s, 1)[0], sizes)[0] == Possession.FREE_FARTHER
    masks = encoder.state_masks()
    for robot in (0, 1):
        assert masks[encoder.encode(s, robot)[0]] == availability.masks(s, robot)[0]  # availability follows the state
