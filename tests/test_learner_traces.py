"""Watkins' Q(lambda) and SARSA(lambda) proven on small problems, through the learner's real compiled step.

The chain MDP and its driver are :mod:`test_learner_convergence`'s (states 0, 1, 2; actions
ADVANCE, SHOOT, WAIT; gamma = 0.9; trials of at most CAP decisions, a timeout bootstrapping);
every test drives :func:`cbharl_agents.learner.decide_one` and
:func:`~cbharl_agents.learner.end_one`, which the soccer robots, the experiment engine and the
learner nodes call too.

Q^pi by hand, for the fixed policy pi of a SARSA learner that follows the optimal heuristic
(xi = eta = 1, H recomputed: the suggestion wins every choice that does not explore), with
exploration 0.2: pi(a | s) = 0.8 [a = pi*(s)] + 0.2 / |A(s)|, so in state 0 ADVANCE 9/10, WAIT
1/10; in 1 ADVANCE 13/15, SHOOT and WAIT 1/15 each; in 2 SHOOT 9/10, WAIT 1/10. With
V(s) = sum_a pi(a | s) Q(s, a), the Bellman equations of pi:

* Q(0, ADV) = -1 + 0.9 (4/5 V1 + 1/5 V0),  Q(0, WAIT) = -1/2 + 0.9 V0
* Q(1, ADV) = -1 + 0.9 (3/4 V2 + 1/4 V0),  Q(1, SHOOT) = -2,  Q(1, WAIT) = -1/2 + 0.9 V1
* Q(2, SHOOT) = 9,  Q(2, WAIT) = -1/2 + 0.9 (1/2 V2 + 1/2 V1)

Substituted into V0, V1, V2 they are three linear equations, solved exactly (fractions) by
:func:`_q_pi`: V = (2.9830, 4.9094, 8.6607), and Q^pi (by state: ADVANCE, SHOOT, WAIT) = (3.0717, -, 2.1847),
(5.5171, -2, 3.9185), (-, 9, 5.6065): :data:`Q_PI`.
:func:`test_the_hand_computed_q_pi_solves_the_bellman_equations_of_pi` checks them, and that
pi* is greedy on Q^pi, so that the epsilon-greedy policy on Q^pi is pi itself: plain
SARSA's policy converges to it too, and SARSA(lambda)'s bootstrap at a timeout (the value of
equation 2's policy on Q) is then V^pi.
"""

from __future__ import annotations

import dataclasses
from fractions import Fraction

import numpy as np
import pytest

import test_learner_convergence as chain
from cbharl_agents import learner
from cbharl_agents.learner import POLICY_EQUATION_4, LearnerConfig, QTables, RobotLearner

pytestmark = pytest.mark.unit

ADVANCE, SHOOT, WAIT, TRAP = chain.ADVANCE, chain.SHOOT, chain.WAIT, chain.TRAP
AVAILABLE, MASKS, PI_STAR = chain.AVAILABLE, chain.MASKS, chain.PI_STAR
EPSILON = Fraction(1, 5)


def _q_pi() -> np.ndarray:
    """Q^pi of the chain for pi = 0.8 pi* + 0.2 uniform over A(s), exactly (fractions), as the docstring derives it."""
    g = Fraction(9, 10)
    pi = [{a: (1 - EPSILON) * (a == PI_STAR[s]) + EPSILON / int(AVAILABLE[s].sum()) for a in np.flatnonzero(AVAILABLE[s])}
          for s in range(3)]  # fmt: skip

    def q_of(v):  # the Bellman equations of pi, Q in terms of V
        return {
            (0, ADVANCE): -1 + g * (Fraction(4, 5) * v[1] + Fraction(1, 5) * v[0]), (0, WAIT): Fraction(-1, 2) + g * v[0],
            (1, ADVANCE): -1 + g * (Fraction(3, 4) * v[2] + Fraction(1, 4) * v[0]), (1, SHOOT): Fraction(-2),
            (1, WAIT): Fraction(-1, 2) + g * v[1],
            (2, SHOOT): Fraction(9), (2, WAIT): Fraction(-1, 2) + g * (Fraction(1, 2) * v[2] + Fraction(1, 2) * v[1]),
        }  # fmt: skip

    # V(s) = sum_a pi(a|s) Q(s, a) is affine in V: its coefficients from q_of at V = 0 and the unit vectors.
    unit = [[Fraction(int(i == j)) for j in range(3)] for i in range(3)]
    base = {k: v for k, v in q_of([Fraction(0)] * 3).items()}
    rows, rhs = [], []
    for s in range(3):
        constant = sum(pi[s][a] * base[(s, a)] for a in pi[s])
        coefficients = [sum(pi[s][a] * (q_of(unit[j])[(s, a)] - base[(s, a)]) for a in pi[s]) for j in range(3)]
        rows.append([int(s == j) - coefficients[j] for j in range(3)])
        rhs.append(constant)
    for col in range(3):  # Gauss-Jordan elimination, exact
        pivot = next(r for r in range(col, 3) if rows[r][col] != 0)
        rows[col], rows[pivot], rhs[col], rhs[pivot] = rows[pivot], rows[col], rhs[pivot], rhs[col]
        for r in range(3):
            if r != col and rows[r][col] != 0:
                f = rows[r][col] / rows[col][col]
                rows[r] = [x - f * y for x, y in zip(rows[r], rows[col])]
                rhs[r] -= f * rhs[col]
    v = [rhs[s] / rows[s][s] for s in range(3)]
    q = np.full((3, 3), np.nan)
    for (s, a), value in q_of(v).items():
        q[s, a] = float(value)
    return q


Q_PI = _q_pi()


def test_the_hand_computed_q_pi_solves_the_bellman_equations_of_pi():
    pi = np.where(AVAILABLE, 0.2 / AVAILABLE.sum(axis=1, keepdims=True), 0.0)
    pi[np.arange(3), PI_STAR] += 0.8
    v = np.nansum(pi * np.nan_to_num(Q_PI), axis=1)
    assert v == pytest.approx([2.9830, 4.9094, 8.6607], abs=1e-4)
    expected = np.array([
        [-1 + 0.9 * (0.8 * v[1] + 0.2 * v[0]), np.nan, -0.5 + 0.9 * v[0]],
        [-1 + 0.9 * (0.75 * v[2] + 0.25 * v[0]), -2.0, -0.5 + 0.9 * v[1]],
        [np.nan, 9.0, -0.5 + 0.9 * (0.5 * v[2] + 0.5 * v[1])],
    ])  # fmt: skip
    assert np.allclose(Q_PI, expected, equal_nan=True, rtol=0, atol=1e-12)
    assert np.array_equal(np.nanargmax(Q_PI, axis=1), PI_STAR)  # pi is epsilon-greedy on its own Q
    assert not np.allclose(Q_PI[AVAILABLE], chain.Q_STAR[AVAILABLE], atol=0.5)  # on-policy values, not Q*


def _assert_converged_to(tables: QTables, target: np.ndarray) -> None:
    q, updates = tables.q[0], tables.updates[0]
    assert updates[AVAILABLE].min() >= chain.MIN_UPDATES, updates
    assert np.all(q[~AVAILABLE] == TRAP)
    error = np.abs(q - target)[AVAILABLE]
    assert error.max() < chain.TOLERANCE, f"|Q - target| = {error.round(3)}\nQ = {q.round(3)}\ntarget = {target.round(3)}"


def test_one_step_sarsa_converges_to_q_pi_of_the_fixed_policy_it_follows():
    """SARSA(0) following the optimal heuristic (a fixed policy: pi = 0.8 pi* + 0.2 uniform) learns Q^pi, not Q*."""
    _assert_converged_to(chain._learn("optimal", update="sarsa_lambda", trace_lambda=0.0), Q_PI)


@pytest.mark.parametrize("heuristic", [None, "optimal"])
def test_sarsa_lambda_with_or_without_the_heuristic_converges_to_the_same_values(heuristic):
    """SARSA(0.9) plain (its epsilon-greedy policy settles on pi*, so it follows pi) and HA-SARSA(0.9) with the
    optimal heuristic (pi throughout) learn the same Q^pi."""
    _assert_converged_to(chain._learn(heuristic, update="sarsa_lambda", trace_lambda=0.9), Q_PI)


@pytest.mark.parametrize("heuristic", list(chain.HEURISTICS))
def test_ha_sarsa_lambda_with_a_kept_h_converges_to_the_values_of_plain_sarsa_lambda(heuristic):
    """With heuristic_update = once, learning overrules a wrong suggestion once its Q falls by more than eta
    below the best (the kept H does not follow it), so HA-SARSA(0.9)'s policy settles on pi as plain SARSA's does."""
    _assert_converged_to(chain._learn(heuristic, "once", update="sarsa_lambda"), Q_PI)


def test_ha_sarsa_lambda_with_a_recomputed_wrong_h_learns_the_values_of_the_policy_it_follows():
    """On-policy, what SARSA learns depends on the behaviour: H recomputed at every decision (xi = eta = 1) makes
    the always-wait suggestion win every choice that does not explore, and the values learned are that policy's."""
    q = chain._learn("always wait (wrong everywhere)", update="sarsa_lambda").q[0]
    assert np.abs(q - Q_PI)[AVAILABLE].max() > 1.0
    assert q[1, ADVANCE] < Q_PI[1, ADVANCE] - 3  # advancing is worth little to a learner made to wait after it


@pytest.mark.parametrize(("heuristic", "heuristic_update"), [(None, "every_decision")] + [
    (h, update) for h in chain.HEURISTICS for update in ("every_decision", "once")])  # without a heuristic nothing is kept
def test_q_lambda_converges_to_q_star_whatever_the_heuristic(heuristic, heuristic_update):
    """Watkins' Q(0.9) is off-policy like Q-learning: plain and with every heuristic (in the choice only) it learns Q*."""
    _assert_converged_to(chain._learn(heuristic, heuristic_update, update="watkins_q_lambda", trace_lambda=0.9),
                         chain.Q_STAR)  # fmt: skip


@pytest.mark.parametrize("heuristic", [None, "always wait (wrong everywhere)", "a wrong case for two decisions"])
def test_q_lambda_with_lambda_zero_is_q_learning_bit_for_bit(heuristic):
    steps = 60_000
    one_step = chain._learn(heuristic, decisions=steps)
    watkins = chain._learn(heuristic, update="watkins_q_lambda", trace_lambda=0.0, decisions=steps)
    assert np.array_equal(watkins.q, one_step.q) and np.array_equal(watkins.updates, one_step.updates)
    assert not np.array_equal(chain._learn(heuristic, update="watkins_q_lambda", trace_lambda=0.5, decisions=steps).q,
                              one_step.q)  # fmt: skip  (traces change what is learned)


def test_sarsa_lambda_with_lambda_zero_is_one_step_sarsa_bit_for_bit():
    """SARSA(0) on the chain against one-step SARSA written out here, on the actions the learner took:
    ``Q(s, a) += alpha (R + gamma Q(s', a') - Q(s, a))``, at a timeout ``Q(s', a')`` replaced by the value of
    equation 2's policy ``(1 - 0.2) max Q(s') + 0.2 mean Q(s')``, at an end by nothing."""
    config = dataclasses.replace(LearnerConfig(), trace_lambda=0.0)
    tables = QTables(config, 3, 3, [np.random.default_rng(5)], [np.random.default_rng(6)], [learner.RULE_SARSA])
    tables.q[0, ~AVAILABLE] = TRAP
    robot, ref = RobotLearner(tables, 0), tables.q[0].copy()
    env, alpha, gamma = np.random.default_rng(7), config.alpha, config.gamma
    value = lambda s: (1 - 0.2) * max(ref[s][AVAILABLE[s]]) + 0.2 * sum(ref[s][AVAILABLE[s]]) / AVAILABLE[s].sum()  # noqa: E731
    decisions = 0
    while decisions < 3000:
        state, total, k, previous = int(env.integers(3)), 0.0, 0, None
        while True:
            if k == chain.CAP:  # a timeout
                learner.end_one(robot.arrays(), tables.params, 0, state, int(MASKS[state]), total, True, True)
                s, a, r = previous
                ref[s, a] += alpha * (r + gamma * value(state) - ref[s, a])
                break
            action = int(learner.decide_one(robot.arrays(), tables.params, 0, state, int(MASKS[state]), total, -1, True,
                                            POLICY_EQUATION_4))  # fmt: skip
            tables.refill_used_up(np.array([0]))
            if previous is not None:
                s, a, r = previous
                ref[s, a] += alpha * (r + gamma * ref[state, action] - ref[s, a])
            reward, next_state, ended = chain._step(state, action, env.random())
            total += reward
            decisions, k, previous = decisions + 1, k + 1, (state, action, reward)
            if ended:
                learner.end_one(robot.arrays(), tables.params, 0, state, int(MASKS[state]), total, False, True)
                ref[state, action] += alpha * (reward - ref[state, action])
                break
            state = next_state
        assert np.array_equal(tables.q[0], ref), decisions
    assert len(np.unique(tables.q[0][AVAILABLE])) == AVAILABLE.sum()  # every pair learned something


# The start table of the hand-computed episodes: by state, ADVANCE, SHOOT, WAIT (TRAP: unavailable).
Q_EPISODE = np.array([[1.0, TRAP, 0.5], [2.0, 0.0, 1.0], [TRAP, 4.0, 3.0]])
NEVER_EXPLORES = 0.99  # every exploration draw: above exploration = 0.2, so no choice explores (and none is random)


def _robot(rule: int, **config) -> RobotLearner:
    config = dataclasses.replace(LearnerConfig(), alpha=0.5, trace_lambda=0.5, **config)
    tables = QTables(config, 3, 3, [np.random.default_rng(0)], [np.random.default_rng(1)], [rule])
    tables.q[0] = Q_EPISODE
    tables.draws[0, :, 0] = NEVER_EXPLORES
    return RobotLearner(tables, 0)


def _decide(robot: RobotLearner, state: int, trial_return: float, suggested: int = -1) -> int:
    return int(learner.decide_one(robot.arrays(), robot.tables.params, 0, state, int(MASKS[state]), trial_return,
                                  suggested, True, POLICY_EQUATION_4))  # fmt: skip


def _traces(robot: RobotLearner) -> dict[tuple[int, int], float]:
    listed = robot.trace_pairs[0, : robot.trace_count[0]]
    assert np.count_nonzero(robot.trace[0]) == len(listed)  # the list holds exactly the pairs with a trace
    return {(int(x) // 3, int(x) % 3): float(robot.trace[0].flat[x]) for x in listed}


def test_watkins_q_lambda_traces_and_updates_by_hand_with_a_cut():
    """alpha = 1/2, gamma = 0.9, lambda = 1/2 (gamma lambda = 0.45), replacing traces, no exploration.

    d1 state 0 (return 0): ADVANCE (Q 1 > 0.5), nothing pending.
    d2 state 0 (return -1): delta = -1 + 0.9 * 1 - 1 = -1.1; e(0, ADV) = 1; Q(0, ADV) = 1 - 0.55 = 0.45;
       greedy WAIT (0.5 > 0.45): e(0, ADV) = 0.45.
    d3 state 0 (return -1.5), WAIT suggested: delta = -0.5 + 0.9 * 0.5 - 0.5 = -0.55; e(0, WAIT) = 1;
       Q(0, WAIT) = 0.5 - 0.275 = 0.225, Q(0, ADV) = 0.45 - 0.275 * 0.45 = 0.32625; equation 4 takes WAIT
       (0.225 + H, H = 0.32625 - 0.225 + 1) against Q's argmax ADV: Watkins' cut, no trace left.
    d4 state 0 (return -2): delta = -0.5 + 0.9 * 0.32625 - 0.225 = -0.431375, only (0, WAIT) traced:
       Q(0, WAIT) = 0.225 - 0.2156875 = 0.0093125, Q(0, ADV) stays 0.32625; greedy ADV: e(0, WAIT) = 0.45.
    d5 state 1 (return -3): delta = -1 + 0.9 * 2 - 0.32625 = 0.47375; e(0, ADV) = 1:
       Q(0, ADV) = 0.32625 + 0.236875 = 0.563125, Q(0, WAIT) = 0.0093125 + 0.236875 * 0.45 = 0.11590625;
       greedy ADV: e(0, ADV) = 0.45, e(0, WAIT) = 0.2025.
    End, timeout in state 2 (return -4): delta = -1 + 0.9 * max(4, 3) - 2 = 0.6; e(1, ADV) = 1:
       Q(1, ADV) = 2.3, Q(0, ADV) = 0.563125 + 0.3 * 0.45 = 0.698125, Q(0, WAIT) = 0.11590625 + 0.3 * 0.2025 =
       0.17665625; the traces end.
    """
    robot = _robot(learner.RULE_WATKINS)
    q = robot.tables.q[0]
    assert _decide(robot, 0, 0.0) == ADVANCE and _traces(robot) == {}
    assert _decide(robot, 0, -1.0) == WAIT
    assert q[0, ADVANCE] == pytest.approx(0.45) and robot.last_td[0] == pytest.approx(-1.1)
    assert _traces(robot) == pytest.approx({(0, ADVANCE): 0.45})
    assert _decide(robot, 0, -1.5, suggested=WAIT) == WAIT
    assert q[0, WAIT] == pytest.approx(0.225) and q[0, ADVANCE] == pytest.approx(0.32625)
    assert _traces(robot) == {}  # the cut
    assert _decide(robot, 0, -2.0) == ADVANCE
    assert q[0, WAIT] == pytest.approx(0.0093125) and q[0, ADVANCE] == pytest.approx(0.32625)
    assert _traces(robot) == pytest.approx({(0, WAIT): 0.45})
    assert _decide(robot, 1, -3.0) == ADVANCE
    assert q[0, ADVANCE] == pytest.approx(0.563125) and q[0, WAIT] == pytest.approx(0.11590625)
    assert _traces(robot) == pytest.approx({(0, ADVANCE): 0.45, (0, WAIT): 0.2025})
    learner.end_one(robot.arrays(), robot.tables.params, 0, 2, int(MASKS[2]), -4.0, True, True)
    assert q[1, ADVANCE] == pytest.approx(2.3)
    assert q[0, ADVANCE] == pytest.approx(0.698125) and q[0, WAIT] == pytest.approx(0.17665625)
    assert _traces(robot) == {} and robot.pending_state[0] == -1
    assert robot.tables.updates[0].sum() == 5  # one per decision with a predecessor, and the end
    untouched = np.ones((3, 3), dtype=bool)
    untouched[[0, 0, 1], [ADVANCE, WAIT, ADVANCE]] = False
    assert np.array_equal(q[untouched], Q_EPISODE[untouched])


@pytest.mark.parametrize("traces", ["replacing", "accumulating"])
def test_sarsa_lambda_traces_and_updates_by_hand(traces):
    """alpha = 1/2, gamma = 0.9, lambda = 1/2, exploration 0.2 (its draws never explore), no heuristic. SARSA
    chooses first, then updates with Q(s', a'); no cut. Replacing (accumulating) traces where they differ:

    d1 state 0 (return 0): ADVANCE.
    d2 state 0 (return -1): ADVANCE (Q 1 > 0.5); delta = -1 + 0.9 * 1 - 1 = -1.1; Q(0, ADV) = 0.45; e(0, ADV) = 0.45.
    d3 state 0 (return -2): WAIT (0.5 > 0.45); delta = -1 + 0.9 * 0.5 - 0.45 = -1; e(0, ADV) = 1 (1.45):
       Q(0, ADV) = 0.45 - 0.5 = -0.05 (0.45 - 0.725 = -0.275); e(0, ADV) = 0.45 (0.6525).
    d4 state 0 (return -2.5): WAIT; delta = -0.5 + 0.9 * 0.5 - 0.5 = -0.55; e(0, WAIT) = 1:
       Q(0, WAIT) = 0.225, Q(0, ADV) = -0.05 - 0.275 * 0.45 = -0.17375 (-0.275 - 0.275 * 0.6525 = -0.4544375);
       e(0, WAIT) = 0.45, e(0, ADV) = 0.2025 (0.293625).
    End, timeout in state 1 (return -3): no next action, so the value of equation 2's policy on Q(1):
       0.8 * 2 + 0.2 * (2 + 0 + 1) / 3 = 1.8; delta = -0.5 + 0.9 * 1.8 - 0.225 = 0.895; e(0, WAIT) = 1 (1.45):
       Q(0, WAIT) = 0.225 + 0.4475 = 0.6725 (0.225 + 0.4475 * 1.45 = 0.873875),
       Q(0, ADV) = -0.17375 + 0.4475 * 0.2025 = -0.08313125 (-0.4544375 + 0.4475 * 0.293625 = -0.3230403125).
    """
    replacing = traces == "replacing"
    robot = _robot(learner.RULE_SARSA, traces=traces)
    q = robot.tables.q[0]
    assert _decide(robot, 0, 0.0) == ADVANCE
    assert _decide(robot, 0, -1.0) == ADVANCE
    assert q[0, ADVANCE] == pytest.approx(0.45) and _traces(robot) == pytest.approx({(0, ADVANCE): 0.45})
    assert _decide(robot, 0, -2.0) == WAIT
    assert robot.last_td[0] == pytest.approx(-1.0)
    assert q[0, ADVANCE] == pytest.approx(-0.05 if replacing else -0.275)
    assert _traces(robot) == pytest.approx({(0, ADVANCE): 0.45 if replacing else 0.6525})
    assert _decide(robot, 0, -2.5) == WAIT
    assert q[0, WAIT] == pytest.approx(0.225) and q[0, ADVANCE] == pytest.approx(-0.17375 if replacing else -0.4544375)
    assert _traces(robot) == pytest.approx({(0, ADVANCE): 0.2025 if replacing else 0.293625, (0, WAIT): 0.45})
    learner.end_one(robot.arrays(), robot.tables.params, 0, 1, int(MASKS[1]), -3.0, True, True)
    assert robot.last_td[0] == pytest.approx(0.895)
    assert q[0, WAIT] == pytest.approx(0.6725 if replacing else 0.873875)
    assert q[0, ADVANCE] == pytest.approx(-0.08313125 if replacing else -0.3230403125)
    assert _traces(robot) == {} and robot.tables.updates[0].sum() == 4
    assert robot.tables.draw_cursor[0] == 4  # each choice took its draws, none explored


def test_frozen_decisions_leave_the_traces_and_the_table():
    robot = _robot(learner.RULE_SARSA)
    _decide(robot, 0, 0.0)
    _decide(robot, 0, -1.0)
    q, trace = robot.tables.q.copy(), robot.trace.copy()
    learner.decide_one(robot.arrays(), robot.tables.params, 0, 1, int(MASKS[1]), -2.0, -1, False, POLICY_EQUATION_4)
    assert np.array_equal(robot.tables.q, q) and np.array_equal(robot.trace, trace)
