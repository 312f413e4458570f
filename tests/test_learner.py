"""The learners' core: equation 1, equations 4-5, the semi-MDP bookkeeping, the state encoder."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cbharl_agents import encoder
from cbharl_agents.heuristics import NoHeuristic, RuleHeuristic
from cbharl_agents.learner import LearnerConfig, QTables, RobotLearner
from cbharl_sim.config import SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import HAQL_RULE_ACTION, N_ACTIONS


def tables(config=LearnerConfig(), n=1, n_states=4, seed=0):
    return QTables(
        config,
        n_states,
        N_ACTIONS,
        [np.random.default_rng([seed, 0, t]) for t in range(n)],
        [np.random.default_rng([seed, 1, t]) for t in range(n)],
    )


def test_q_update_matches_equation_1_by_hand():
    q = tables()
    q.q[0] = 0.0
    q.q[0, 2, 3] = 0.5  # Q(s, a)
    q.q[0, 1, :] = [0.1, 0.7, 0.2, 0, 0, 0, 0, 0.3]  # max_a' Q(s', a') = 0.7
    td = q.update(np.array([0]), np.array([2]), np.array([3]), np.array([10.0]), np.array([1]), np.array([True]))
    # 0.5 + 0.9 * (10 + 0.9 * 0.7 - 0.5) = 0.5 + 0.9 * 10.13 = 9.617
    assert q.q[0, 2, 3] == pytest.approx(9.617)
    assert td[0] == pytest.approx(10.13)
    q.update(np.array([0]), np.array([1]), np.array([0]), np.array([-100.0]), np.array([2]), np.array([False]))
    assert q.q[0, 1, 0] == pytest.approx(0.1 + 0.9 * (-100.0 - 0.1))  # terminal: no bootstrap


def test_heuristic_makes_the_suggested_action_greedy():
    config = dataclasses.replace(LearnerConfig(), exploration=0.0)
    q = tables(config, n=1, n_states=50)
    states = np.arange(50)
    table = np.zeros(50, dtype=np.int64)
    plain = q.choose(table, states, np.full(50, -1))
    assert np.array_equal(plain, np.argmax(q.q[0], axis=1))
    suggested = (plain + 3) % N_ACTIONS  # never the greedy action
    h = q.heuristic(table, states, suggested)
    assert np.allclose(h[states, suggested], q.q[0].max(axis=1) - q.q[0, states, suggested] + config.eta)
    assert np.array_equal(q.choose(table, states, suggested), suggested)


def test_exploration_rate_and_reproducible_draws():
    a, b = tables(n=2, n_states=10), tables(n=2, n_states=10)
    greedy = np.argmax(a.q[0, 3])
    picks = np.array([a.choose(np.array([0]), np.array([3]), np.array([-1]))[0] for _ in range(4000)])
    assert (picks != greedy).mean() == pytest.approx(0.2 * 7 / 8, abs=0.03)
    again = np.array([b.choose(np.array([0]), np.array([3]), np.array([-1]))[0] for _ in range(4000)])
    assert np.array_equal(picks, again)


def test_semi_mdp_update_uses_the_reward_summed_over_the_macro_action():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n_states=encoder.N_STATES), 0, encoder.encode)
    first = learner.decide(obs, np.array([0]), np.array([-1]))[0]
    s0 = learner.pending_state[0]
    before = learner.tables.q[0, s0, first]
    for reward in (0.0, 1.5, -0.5, 2.0):  # rewards of the ticks the macro-action lasted
        learner.add_reward(np.array([reward]))
    s1 = encoder.encode(obs, 0)[0]
    expected = before + 0.9 * (3.0 + 0.9 * learner.tables.q[0, s1].max() - before)
    learner.decide(obs, np.array([0]), np.array([-1]))
    assert learner.tables.q[0, s0, first] == pytest.approx(expected)
    assert learner.reward_sum[0] == 0.0


def test_terminal_update_bootstraps_only_after_timeout():
    batch = SoccerBatch(SimConfig(), 0, [0, 1])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n=2, n_states=encoder.N_STATES), 0, encoder.encode)
    actions = learner.decide(obs, np.array([0, 1]), np.array([-1, -1]))
    s = learner.pending_state.copy()
    q_before = learner.tables.q[[0, 1], s, actions].copy()
    learner.add_reward(np.array([100.0, 0.0]))
    s_end = encoder.encode(obs, 0)
    best_next = learner.tables.q[1, s_end[1]].max()
    learner.end_trial(obs, np.array([0, 1]), np.array([False, True]))  # a goal; a timeout
    q = learner.tables.q
    assert q[0, s[0], actions[0]] == pytest.approx(q_before[0] + 0.9 * (100.0 - q_before[0]))
    assert q[1, s[1], actions[1]] == pytest.approx(q_before[1] + 0.9 * (0.9 * best_next - q_before[1]))
    assert np.all(learner.pending_state == -1)


def test_evaluation_decisions_leave_the_table_and_greedy_ones_the_draws():
    batch = SoccerBatch(SimConfig(), 0, [0, 1])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n=2, n_states=encoder.N_STATES), 0, encoder.encode)
    fields = np.array([0, 1])
    learner.decide(obs, fields, np.array([-1, -1]))  # a pending decision, which learning would update
    learner.add_reward(np.array([50.0, -50.0]))
    q, cursor, states = learner.tables.q.copy(), learner.tables._cursor.copy(), encoder.encode(obs, 0)
    greedy = learner.decide(obs, fields, np.array([-1, -1]), learning=False, greedy=True)
    assert np.array_equal(greedy, np.argmax(q[fields, states], axis=1))
    assert np.array_equal(learner.tables.q, q) and np.array_equal(learner.tables._cursor, cursor)
    assert np.array_equal(learner.pending_state, states) and np.array_equal(learner.pending_action, greedy)
    assert np.all(learner.reward_sum == 0.0)
    learner.decide(obs, fields, np.array([HAQL_RULE_ACTION, -1]), learning=False)  # as trained: draws, no update
    assert np.array_equal(learner.tables.q, q) and np.array_equal(learner.tables._cursor, cursor + 1)


def test_decisions_draw_the_tables_stream_across_blocks():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    obs = batch.s.observation()
    learner = RobotLearner(tables(n_states=encoder.N_STATES), 0, encoder.encode)
    twin = tables(n_states=encoder.N_STATES)
    field, state, none = np.array([0]), encoder.encode(obs, 0), np.array([-1])
    decided = [learner.decide(obs, field, none, learning=False)[0] for _ in range(600)]  # over two blocks of draws
    assert decided == [twin.choose(field, state, none)[0] for _ in range(600)]
    assert len(set(decided)) > 1  # explorations among them


def test_rule_heuristic_suggests_dribbling_only_with_the_ball():
    batch = SoccerBatch(SimConfig(), 0, [0, 1, 2])
    batch.reset()
    batch.s.holder[:] = [0, 1, -1]
    fields = np.arange(3)
    assert RuleHeuristic().suggest(batch.s, 0, fields).tolist() == [HAQL_RULE_ACTION, -1, -1]
    assert NoHeuristic().suggest(batch.s, 0, fields).tolist() == [-1, -1, -1]


def test_encoder_is_the_same_in_the_attack_frame():
    east = SoccerBatch(SimConfig(), 4, range(300), attack_direction=1)
    west = SoccerBatch(SimConfig(), 4, range(300), attack_direction=-1)
    east.reset()
    west.reset()
    for robot in (0, 1):
        states = encoder.encode(east.s, robot)
        assert np.array_equal(states, encoder.encode(west.s, robot))
        assert states.min() >= 0 and states.max() < encoder.N_STATES
    assert len(np.unique(encoder.encode(east.s, 0))) > 20  # the start positions spread over states


def test_encoder_features():
    batch = SoccerBatch(SimConfig(), 0, [0])
    batch.reset()
    s = batch.s
    s.ball[0] = (0.5, 0.0)
    s.pos[0, 2] = (1.2, 0.1)  # defender in the way
    s.holder[0] = 0
    mine, mate = encoder.encode(s, 0)[0], encoder.encode(s, 1)[0]
    sizes = encoder._SIZES
    assert np.unravel_index(mine, sizes)[3:] == (0, 0)  # I hold it; the defender is in the way
    assert np.unravel_index(mate, sizes)[3] == 1  # my teammate holds it
    s.pos[0, 2] = (0.2, 0.1)
    assert np.unravel_index(encoder.encode(s, 0)[0], sizes)[4] == 2  # the defender is behind the ball
