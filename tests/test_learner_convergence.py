"""The learner proven right on small MDPs whose values are computed by hand, through its real compiled step.

Every test drives :func:`cbharl_agents.learner.decide_one` and
:func:`~cbharl_agents.learner.end_one` (the decision and the trial's end on any state,
which the soccer robots' :func:`~cbharl_agents.learner.decide_robot` and
:func:`~cbharl_agents.learner.end_robot` call) on a :class:`RobotLearner`'s own
arrays: its Q-table, its kept H, its exploration draws (refilled by
:meth:`QTables.refill_used_up`), its semi-MDP bookkeeping, with rewards passed
only as a trial's running return, as the rules kernel passes them.

The chain (actions ADVANCE, SHOOT, WAIT; gamma = 0.9, the project's):

====== ===================== ======================================================
state  available actions     what they do (reward; next)
====== ===================== ======================================================
0 far  ADVANCE, WAIT         ADVANCE: -1; state 1 with prob. 4/5, else stays in 0.
                             WAIT: -1/2; stays in 0.
1 mid  ADVANCE, SHOOT, WAIT  ADVANCE: -1; state 2 with prob. 3/4, else back to 0.
                             SHOOT: -2, the trial ends (always out from there).
                             WAIT: -1/2; stays in 1.
2 near SHOOT, WAIT           SHOOT: the trial ends, +10 (goal) with prob. 9/10, else 0 (out).
                             WAIT: -1/2; state 2 or 1 with prob. 1/2 each.
====== ===================== ======================================================

A trial starts in a uniformly drawn state (Table 1: "Initialize s randomly")
and times out after :data:`CAP` decisions; a timeout is a truncation, so the
terminal update bootstraps from the state reached (the MDP has no clock and its
Q* is the same). SHOOT is unavailable in 0 and ADVANCE in 2; their entries start
at :data:`TRAP` (100), far above every value, where only a max or a choice that
ignored the mask would see them.

Q* by hand. SHOOT ends the trial, so Q*(2, SHOOT) = 9/10 * 10 = 9 and
Q*(1, SHOOT) = -2. Guessing pi* = (ADVANCE, ADVANCE, SHOOT) and writing V0, V1
for V*(0), V*(1) (V*(2) = 9):

* V1 = Q*(1, ADVANCE) = -1 + 0.9 (3/4 * 9 + 1/4 V0) = 5.075 + 0.225 V0
* V0 = Q*(0, ADVANCE) = -1 + 0.9 (4/5 V1 + 1/5 V0), i.e. 0.82 V0 = -1 + 0.72 V1

so 0.82 V0 = -1 + 0.72 * 5.075 + 0.162 V0, V0 = 2.654 / 0.658 = 1327/329
(4.0334) and V1 = 7873/1316 (5.9825). The other actions follow:
Q*(0, WAIT) = -1/2 + 0.9 V0 = 5149/1645 (3.1301), Q*(1, WAIT) = -1/2 + 0.9 V1 =
64277/13160 (4.8843), Q*(2, WAIT) = -1/2 + 0.9 (9/2 + V1/2) = 164293/26320
(6.2421). Every one is below the guessed best of its state (by 0.90, 1.10 and
2.76), so the guess is optimal; :func:`test_the_hand_computed_q_star_is_the_fixed_point_of_the_bellman_equation`
checks the numbers against the Bellman optimality equation.
"""

from __future__ import annotations

import dataclasses
import functools
from fractions import Fraction

import numpy as np
import pytest

from cbharl_agents import learner
from cbharl_agents.learner import POLICY_EQUATION_4, POLICY_EXPLOIT, LearnerConfig, QTables, RobotLearner
# The cores' decorator: cached in the folder of the cores' sources' fingerprint, so an edit of the learner recompiles
# these loops too (numba alone would key them by this file and load a copy compiled with the old learner).
from cbharl_framework.compiled import njit

pytestmark = pytest.mark.unit

ADVANCE, SHOOT, WAIT = 0, 1, 2
N_STATES, N_ACTIONS = 3, 3
GAMMA = 0.9
MASKS = np.array([1 << ADVANCE | 1 << WAIT, 1 << ADVANCE | 1 << SHOOT | 1 << WAIT, 1 << SHOOT | 1 << WAIT])
AVAILABLE = (MASKS[:, None] >> np.arange(N_ACTIONS)) & 1 == 1
CAP = 4  # decisions in a trial before it times out (short: timeouts are frequent, their bootstrap counts)
TRAP = 100.0  # the start value of the unavailable actions' entries
NO_SUGGESTION = -1

_V0, _V1 = Fraction(1327, 329), Fraction(7873, 1316)
Q_STAR = np.array([
    [_V0, np.nan, Fraction(-1, 2) + Fraction(9, 10) * _V0],
    [_V1, -2, Fraction(-1, 2) + Fraction(9, 10) * _V1],
    [np.nan, 9, Fraction(-1, 2) + Fraction(9, 10) * (Fraction(9, 2) + _V1 / 2)],
], dtype=float)  # fmt: skip
PI_STAR = np.array([ADVANCE, ADVANCE, SHOOT])

# The step size: alpha = 1 / n(s, a)^OMEGA, n counting the updates of (s, a) (this one included), as Watkins and
# Dayan's convergence theorem asks (per pair, sum alpha = inf, sum alpha^2 < inf: OMEGA in (1/2, 1]). Not 1/n: each
# Q(s, a) would be the plain mean of all its targets, the early ones made of still-wrong successor values, and
# at gamma = 0.9 that start forgets slowly (Even-Dar and Mansour, "Learning rates for Q-learning", JMLR 2003: a
# linear rate needs a time exponential in 1/(1 - gamma), a polynomial one does not). Measured at 200,000
# decisions, the worst |Q - Q*| of the "always wait" heuristic was 0.50 with 1/n (seeds 0-3) and 0.17 with
# OMEGA = 0.85 (seeds 0-9).
OMEGA = 0.85
# DECISIONS decisions per run; every available pair then gets at least MIN_UPDATES updates (checked). TOLERANCE on
# |Q - Q*|: over seeds 0-19 at this length the worst error of any heuristic below was 0.091 (the "always wait"
# one, whose trials seldom reach state 2), and 0.15 is under a sixth of the smallest gap between a state's best
# action and its next (0.90: the learned greedy policy must be pi*). Each broken update tried was off by 0.49
# or more (a timeout that does not bootstrap, the smallest; most by several units).
DECISIONS = 400_000
MIN_UPDATES = 4000
TOLERANCE = 0.15


def test_the_hand_computed_q_star_is_the_fixed_point_of_the_bellman_equation():
    v = np.nanmax(Q_STAR, axis=1)
    expected = np.array([
        [-1 + GAMMA * (0.8 * v[1] + 0.2 * v[0]), np.nan, -0.5 + GAMMA * v[0]],
        [-1 + GAMMA * (0.75 * v[2] + 0.25 * v[0]), -2.0, -0.5 + GAMMA * v[1]],
        [np.nan, 0.9 * 10.0, -0.5 + GAMMA * (0.5 * v[2] + 0.5 * v[1])],
    ])  # fmt: skip
    assert np.allclose(Q_STAR, expected, equal_nan=True, rtol=0, atol=1e-12)
    assert np.array_equal(np.isnan(Q_STAR), ~AVAILABLE)
    assert np.array_equal(np.nanargmax(Q_STAR, axis=1), PI_STAR)


@njit
def _step(state, action, u):
    """The chain's transition from ``state`` by ``action`` on the uniform draw ``u``: (reward, next state, ended)."""
    if action == SHOOT:
        if state == 2:
            return (10.0 if u < 0.9 else 0.0), state, True
        return -2.0, state, True
    if action == WAIT:
        if state == 2:
            return -0.5, (2 if u < 0.5 else 1), False
        return -0.5, state, False
    if state == 0:
        return -1.0, (1 if u < 0.8 else 0), False
    return -1.0, (2 if u < 0.75 else 0), False


@njit
def _with_alpha_of_pending(arrays, p):
    """``p`` with alpha = 1/n^OMEGA for the update of the pending decision's (state, action) about to be made."""
    n = arrays.updates[0, arrays.pending_state[0], arrays.pending_action[0]] if arrays.pending_state[0] >= 0 else 0
    return learner.Params(1.0 / (n + 1.0) ** OMEGA, *p[1:])  # alpha is Params' first field (checked in _learn)


@njit
def _play(arrays, p, suggestions, env_draws, trial, trial_return, n_decisions):
    """Trials of the chain on table 0 with ``decide_one`` and ``end_one`` until ``n_decisions`` or the table's
    block of exploration draws is used up (the caller refills it and calls again: ``trial`` and
    ``trial_return`` keep where the trial is). ``trial``: the state (-1: start a trial), decisions made in
    this trial, decisions made in all, the next of ``env_draws``. ``suggestions[k, s]``: the heuristic's
    action at the k-th decision of a trial in state ``s`` (-1: none)."""
    block = arrays.draws.shape[1]
    while trial[2] < n_decisions and arrays.draw_cursor[0] < block:
        if trial[0] < 0:
            trial[0], trial[1], trial_return[0] = int(env_draws[trial[3]] * N_STATES), 0, 0.0
            trial[3] += 1
        state, k = trial[0], trial[1]
        if k == CAP:  # a timeout: bootstrap from the state reached
            learner.end_one(arrays, _with_alpha_of_pending(arrays, p), 0, state, MASKS[state], trial_return[0], True,
                            True)  # fmt: skip
            trial[0] = -1
            continue
        action = learner.decide_one(arrays, _with_alpha_of_pending(arrays, p), 0, state, MASKS[state],
                                    trial_return[0], suggestions[k, state], True, POLICY_EQUATION_4)  # fmt: skip
        reward, next_state, ended = _step(state, action, env_draws[trial[3]])
        trial[1], trial[2], trial[3] = k + 1, trial[2] + 1, trial[3] + 1
        trial_return[0] += reward
        if ended:  # a real end: no bootstrap (the state passed is not read)
            learner.end_one(arrays, _with_alpha_of_pending(arrays, p), 0, state, MASKS[state], trial_return[0], False,
                            True)  # fmt: skip
            trial[0] = -1
        else:
            trial[0] = next_state


@functools.cache
def _learn(heuristic: str | None, heuristic_update: str = "every_decision", seed: int = 2009, update: str = "q_learning",
           trace_lambda: float = 0.9, decisions: int = DECISIONS) -> QTables:  # fmt: skip
    """A table learned on the chain over ``decisions`` decisions with the :data:`HEURISTICS` one (None: no heuristic)
    and the update rule ``update`` (``learner.UPDATE_RULES``), the default config otherwise; its QTables (one run
    per argument, shared by the tests: read only)."""
    config = dataclasses.replace(LearnerConfig(), heuristic_update=heuristic_update, trace_lambda=trace_lambda)
    suggestions = _fixed([NO_SUGGESTION] * N_STATES) if heuristic is None else HEURISTICS[heuristic]
    assert learner.Params._fields[0] == "alpha"
    tables = QTables(config, N_STATES, N_ACTIONS, [np.random.default_rng([seed, 0])], [np.random.default_rng([seed, 1])],
                     [learner.UPDATE_RULES[update]])  # fmt: skip
    tables.q[0, ~AVAILABLE] = TRAP
    arrays, p = RobotLearner(tables, 0).arrays(), tables.params
    env_draws = np.random.default_rng([seed, 2]).random(2 * decisions)  # one per decision, one per trial's start
    trial, trial_return, table = np.array([-1, 0, 0, 0]), np.zeros(1), np.array([0])
    while trial[2] < decisions:
        _play(arrays, p, suggestions, env_draws, trial, trial_return, decisions)
        tables.refill_used_up(table)
    return tables


def _fixed(policy) -> np.ndarray:
    """A fixed heuristic: the suggestion in each state, whatever the decision of the trial."""
    return np.tile(np.asarray(policy, dtype=np.int64), (CAP, 1))


HEURISTICS = {
    "optimal": _fixed(PI_STAR),
    "always wait (wrong everywhere)": _fixed([WAIT, WAIT, WAIT]),
    "always shoot (unavailable in 0, wrong in 1)": _fixed([SHOOT, SHOOT, SHOOT]),
    # As a retrieved case does: a sequence of actions for the trial's first decisions, none after.
    "a wrong case for two decisions": np.array([[WAIT, SHOOT, WAIT]] * 2 + [[NO_SUGGESTION] * N_STATES] * (CAP - 2)),
}


def _assert_converged_to_q_star(tables: QTables) -> None:
    q, updates = tables.q[0], tables.updates[0]
    assert updates[AVAILABLE].min() >= MIN_UPDATES, updates
    assert np.all(q[~AVAILABLE] == TRAP) and np.all(updates[~AVAILABLE] == 0)  # never updated, never chosen
    error = np.abs(q - Q_STAR)[AVAILABLE]
    assert error.max() < TOLERANCE, f"|Q - Q*| = {error.round(3)}\nQ = {q.round(3)}\nQ* = {Q_STAR.round(3)}"
    assert np.array_equal(np.argmax(np.where(AVAILABLE, q, -np.inf), axis=1), PI_STAR)


def test_q_learning_converges_to_q_star():
    _assert_converged_to_q_star(_learn(None))


@pytest.mark.parametrize("heuristic_update", ["every_decision", "once"])
@pytest.mark.parametrize("heuristic", list(HEURISTICS))
def test_haql_converges_to_the_same_q_star_whatever_the_heuristic(heuristic, heuristic_update):
    """The HAQL convergence result the paper cites (section 3): H acts in the choice only, so Q-learning's
    off-policy update converges to Q* whatever H, as long as exploration visits every pair."""
    _assert_converged_to_q_star(_learn(heuristic, heuristic_update))


def test_the_heuristic_steers_the_behaviour_not_what_is_learned():
    """The wrong heuristic is followed (so the tests above are not Q-learning in disguise): with xi = eta = 1
    and H recomputed, WAIT wins every non-exploring choice, and the trials time out far more often."""
    plain, waiting = _learn(None), _learn("always wait (wrong everywhere)")
    waits = lambda t: t.updates[0, :, WAIT].sum() / t.updates[0].sum()  # noqa: E731
    assert waits(plain) < 0.15 and waits(waiting) > 0.8  # exploration alone: 0.2 * 1/3 to 1/2 of the choices


def _robot(q0: np.ndarray, **config) -> RobotLearner:
    config = dataclasses.replace(LearnerConfig(), **config)
    tables = QTables(config, N_STATES, N_ACTIONS, [np.random.default_rng(0)], [np.random.default_rng(1)])
    tables.q[0] = q0
    return RobotLearner(tables, 0)


def _decide(robot: RobotLearner, state: int, trial_return: float, suggested: int = NO_SUGGESTION,
            policy: int = POLICY_EQUATION_4, learning: bool = True) -> int:  # fmt: skip
    """One decision of ``robot`` in ``state``; ``learning=False``: a choice alone (no update, no kept H)."""
    p = robot.tables.params
    action = learner.decide_one(robot.arrays(), p, 0, state, int(MASKS[state]), trial_return, suggested, learning,
                                policy)  # fmt: skip
    robot.tables.refill_used_up(np.array([0]))
    return int(action)


def _end(robot: RobotLearner, state: int, trial_return: float, timeout: bool) -> None:
    p = robot.tables.params
    learner.end_one(robot.arrays(), p, 0, state, int(MASKS[state]), trial_return, timeout, True)


# The start table of the semi-MDP episode: by state, ADVANCE, SHOOT, WAIT (TRAP: unavailable).
Q_EPISODE = np.array([[1.0, TRAP, 0.5], [2.0, 0.0, 1.0], [TRAP, 4.0, 3.0]])
# The field's trial return after each tick 0..9 (tick rewards -1, 0, +1/2, -1, -1, -1, 0, 0, then 0 or +10).
RETURNS = np.array([0.0, -1.0, -1.0, -0.5, -1.5, -2.5, -3.5, -3.5, -3.5])


@pytest.mark.parametrize("timeout", [False, True])
def test_semi_mdp_updates_of_a_multi_decision_trial_by_hand(timeout):
    """Two robots on one field, alpha = 1/2, greedy choices (no exploration), each robot's own table.

    Robot A decides at ticks 0 (state 0), 3 (1), 5 (0), 7 (2); robot B at ticks 2 (1) and 6 (2). The trial ends
    at tick 9, a goal (+10 at tick 9) or a timeout (no reward) with both robots in state 0. Each update is
    ``Q += 1/2 (R + 0.9 max_available Q(s') - Q)``, R the return at the decision minus at the previous one
    (the ticks between: gamma once per decision, not per tick), the max over the next state's available
    actions (never the TRAP), read after the earlier updates:

    A, tick 3: Q(0, ADV) = 1 + 1/2 (-0.5 + 0.9 * 2 - 1) = 1.15 (s' = 1, max Q(1) = Q(1, ADV) = 2)
    A, tick 5: Q(1, ADV) = 2 + 1/2 (-2 + 0.9 * 1.15 - 2) = 0.5175 (s' = 0: Q(0, ADV) just updated)
    A, tick 7: Q(0, ADV) = 1.15 + 1/2 (-1 + 0.9 * 4 - 1.15) = 1.875 (s' = 2, max Q(2) = Q(2, SHOOT) = 4)
    B, tick 6: Q(1, ADV) = 2 + 1/2 (-2.5 + 0.9 * 4 - 2) = 1.55 (B's own table: Q(1, ADV) still 2)
    End, goal (R = 10 for both, no bootstrap): Q(2, SHOOT) = 4 + 1/2 (10 - 4) = 7 for A and for B.
    End, timeout (R = 0, bootstrap from state 0, max over ADV and WAIT): A: 4 + 1/2 (0.9 * 1.875 - 4) =
    2.84375; B: 4 + 1/2 (0.9 * 1 - 4) = 2.45.
    """
    a, b = _robot(Q_EPISODE.copy(), alpha=0.5, exploration=0.0), _robot(Q_EPISODE.copy(), alpha=0.5, exploration=0.0)
    assert _decide(a, 0, RETURNS[0]) == ADVANCE
    assert _decide(b, 1, RETURNS[2]) == ADVANCE
    assert _decide(a, 1, RETURNS[3]) == ADVANCE
    assert a.tables.q[0, 0, ADVANCE] == pytest.approx(1.15)
    assert _decide(a, 0, RETURNS[5]) == ADVANCE
    assert a.tables.q[0, 1, ADVANCE] == pytest.approx(0.5175)
    assert _decide(b, 2, RETURNS[6]) == SHOOT
    assert b.tables.q[0, 1, ADVANCE] == pytest.approx(1.55)
    assert _decide(a, 2, RETURNS[7]) == SHOOT
    assert a.tables.q[0, 0, ADVANCE] == pytest.approx(1.875)
    end_return = RETURNS[8] + (0.0 if timeout else 10.0)
    for robot in (a, b):
        _end(robot, 0, end_return, timeout)
        assert robot.pending_state[0] == -1
    assert a.tables.q[0, 2, SHOOT] == pytest.approx(2.84375 if timeout else 7.0)
    assert b.tables.q[0, 2, SHOOT] == pytest.approx(2.45 if timeout else 7.0)
    assert a.tables.updates[0].sum() == 4 and b.tables.updates[0].sum() == 2
    untouched = np.ones_like(Q_EPISODE, dtype=bool)
    untouched[[0, 1, 2], [ADVANCE, ADVANCE, SHOOT]] = False
    assert np.array_equal(a.tables.q[0][untouched], Q_EPISODE[untouched])


# Equations 4 and 5 on state 1 (all available), Q = 2 (ADVANCE), 1 (SHOOT), 1/2 (WAIT): the suggestion a = WAIT
# wins iff Q(s, a) + xi H(s, a) > max Q, H = max Q - Q(s, a) + eta, i.e. xi (3/2 + eta) > 3/2. Every value
# is a binary fraction, so the sums are exact and "just enough" is decided by the smallest step.
Q_CHOICE = np.array([[TRAP, TRAP, TRAP], [2.0, 1.0, 0.5], [TRAP, TRAP, TRAP]])


@pytest.mark.parametrize("heuristic_update", ["every_decision", "once"])
@pytest.mark.parametrize(
    ("xi", "eta", "chosen"),
    [
        (0.5, 0.5, ADVANCE),  # xi H = 1 < 3/2: too small to overturn the greedy action
        (0.75, 0.5, ADVANCE),  # xi H = 3/2: a tie, the first action (equation 4's argmax, the first on a tie)
        (0.8125, 0.5, WAIT),  # xi H = 13/8 > 3/2: just enough
        (0.5, 2.0, WAIT),  # the same xi with a larger margin eta: xi H = 7/4 > 3/2
        (0.375, 2.0, ADVANCE),  # xi H = 21/16 < 3/2
        (1.0, 0.0, ADVANCE),  # xi = 1, eta = 0: H only ties the suggestion with the best
        (1.0, 2.0**-10, WAIT),  # any margin eta > 0 with xi = 1 makes it win (the paper's eta = 1 by far)
        (3.0, 0.0, WAIT),  # a weight over 1 needs no margin
    ],
)
def test_xi_and_eta_choose_as_equations_4_and_5(xi, eta, chosen, heuristic_update):
    robot = _robot(Q_CHOICE, xi=xi, eta=eta, exploration=0.0, heuristic_update=heuristic_update)
    assert _decide(robot, 1, 0.0, suggested=WAIT, policy=POLICY_EXPLOIT, learning=False) == chosen
    assert _decide(robot, 1, 0.0, suggested=WAIT, learning=False) == chosen  # with the draws (none explores)
    assert np.isnan(robot.tables.h).all()  # frozen choices keep no H, even with once
    h = learner.heuristic_value(robot.tables.q, robot.tables.h, 0, 1, WAIT, int(MASKS[1]), eta, heuristic_update == "once")
    assert h == 2.0 - 0.5 + eta  # equation 5 for the suggestion (the others' H is 0: they get no bonus)


def test_equation_5_takes_the_best_over_the_available_actions_only():
    """In state 0 (SHOOT unavailable, its entry TRAP) H(0, WAIT) = Q(0, ADVANCE) - Q(0, WAIT) + eta."""
    q0 = np.array([[2.0, TRAP, 0.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    robot = _robot(q0, xi=0.5, eta=1.0, exploration=0.0)
    assert learner.heuristic_value(robot.tables.q, robot.tables.h, 0, 0, WAIT, int(MASKS[0]), 1.0, False) == 2.5
    assert _decide(robot, 0, 0.0, suggested=WAIT, policy=POLICY_EXPLOIT, learning=False) == ADVANCE  # 0.5 + 1.25 < 2


@pytest.mark.parametrize("eta", [0.25, 2.0])
def test_a_kept_h_holds_the_suggestion_while_its_value_falls_by_less_than_eta(eta):
    """heuristic_update = once, xi = 1: H(s, a) = max Q - Q(s, a) + eta kept from its first use, so after Q(s, a)
    falls by d (the best unchanged) Q(s, a) + H = max Q + eta - d: the suggestion holds iff d < eta. Recomputed
    (every_decision), H follows Q and the suggestion wins whatever d."""
    for update, held_beyond_eta in (("once", False), ("every_decision", True)):
        for d, held in ((eta - 2.0**-6, True), (eta + 2.0**-6, held_beyond_eta)):
            robot = _robot(Q_CHOICE, eta=eta, exploration=0.0, heuristic_update=update)
            assert _decide(robot, 1, 0.0, suggested=WAIT) == WAIT  # training's first use: once keeps H
            robot.tables.q[0, 1, WAIT] -= d
            assert (_decide(robot, 1, 0.0, suggested=WAIT, learning=False) == WAIT) == held, (update, d)


def test_a_weight_below_one_lets_a_recomputed_h_be_overruled_by_a_large_enough_gap():
    """every_decision with xi < 1: Q(s, a) + xi (max Q - Q(s, a) + eta) > max Q iff the gap max Q - Q(s, a) is
    below xi eta / (1 - xi); with xi = 1/2, eta = 1: below 1."""
    for gap, chosen in ((0.75, WAIT), (1.25, ADVANCE)):
        q0 = Q_CHOICE.copy()
        q0[1, WAIT] = 2.0 - gap
        robot = _robot(q0, xi=0.5, eta=1.0, exploration=0.0)
        assert _decide(robot, 1, 0.0, suggested=WAIT, policy=POLICY_EXPLOIT, learning=False) == chosen
