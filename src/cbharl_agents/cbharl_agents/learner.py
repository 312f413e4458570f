"""The learner of every algorithm: tabular Q-learning, Q(lambda) or SARSA(lambda) with an injected heuristic.

The paper's equations as the code computes them, each beside the function that does
it. Macro-actions make the task a semi-MDP (domain notes, decided): the steps are a
robot's decisions, ``R`` is the reward summed since its previous decision (the rules
kernel's ``trial_return`` now minus then) and gamma applies once per decision.
``A(s)`` is the set of actions available in ``s`` (equation 2's "among those available
in state s"; :mod:`cbharl_sim.availability`, a bit mask); every max and argmax ranges
over it and takes the first action on a tie.

* Equation 1, the update (:func:`_q_update`), made at a robot's decision in ``s'`` for
  its previous decision ``(s, a)``::

      Q(s, a) <- Q(s, a) + alpha [R + gamma max_{a' in A(s')} Q(s', a') - Q(s, a)]

  and at the trial's end (:func:`end_one`) without the ``gamma max`` term, but for a
  timeout: a truncation, which bootstraps from the state where it stopped.
* Equation 2, the choice without a heuristic (:func:`_explores`, :func:`_random_available`,
  :func:`_best`): ``argmax_{a in A(s)} Q(s, a)`` if ``u >= exploration``, else a
  uniformly random action of ``A(s)`` (``u`` uniform; with ``exploration_meaning =
  exploitation_threshold``, equation 2 read literally: greedy iff ``u <= exploration``).
* Equation 4, the choice with a heuristic (:func:`_choose`): ``argmax_{a in A(s)} [Q(s, a)
  + xi H(s, a)]`` when not exploring, the same random action otherwise.
* Equation 5, the heuristic (:func:`heuristic_value`), for the action ``pi_H(s)`` the
  heuristic suggests: ``H(s, pi_H(s)) = max_{a in A(s)} Q(s, a) - Q(s, pi_H(s)) + eta``,
  and ``H = 0`` for every other action. No suggestion (-1, Q-learning, or no case) or an
  unavailable one is ``H = 0``: equation 4 is then equation 2.

The paper's algorithms differ only by the heuristic's suggestion (:mod:`cbharl_agents.heuristics`),
which acts in the choice alone: what Q learns is Q-learning's (off-policy).

The paper's future work, its learners with eligibility traces (each table's update rule,
``RULE_*``, from its :class:`~cbharl_agents.algorithms.Algorithm` record; the choice is
equations 2, 4 and 5 as above, the heuristic in the choice only, as in HAQL). With ``R``,
``s'`` and ``A(s')`` as in equation 1 and ``e`` the trial's traces (:func:`_trace_update`,
:func:`_decay_traces`), a decision in ``s'`` for the previous one ``(s, a)``:

* Watkins' Q(lambda): ``delta = R + gamma max_{a' in A(s')} Q(s', a') - Q(s, a)``, then the
  trace of ``(s, a)`` is set to 1 (``traces = replacing``) or raised by 1 (``accumulating``),
  ``Q(x) <- Q(x) + alpha delta e(x)`` for every pair ``x`` with a trace, and the choice
  ``a'`` is made; then ``e <- gamma lambda e`` if ``a'`` is greedy on Q (``Q(s', a') = max``,
  a tie included), else ``e <- 0``: Watkins' cut, after an exploration and after a suggestion
  that equation 4 took against Q's argmax.
* SARSA(lambda): the choice ``a'`` first, then ``delta = R + gamma Q(s', a') - Q(s, a)``, the
  same trace and ``Q`` steps, and ``e <- gamma lambda e`` always (on-policy: no cut).
* At a trial's end, ``delta`` without the ``gamma`` term, but for a timeout: Q(lambda) then
  bootstraps from ``max Q(s', .)``, SARSA(lambda), which has no next action, from the value of
  equation 2's policy on Q, ``(1 - e) max_{A(s')} Q(s', .) + e mean_{A(s')} Q(s', .)`` (``e`` the
  probability of a random action; :func:`_epsilon_greedy_value`). The traces then end.

gamma and the trace decay apply once per decision (the semi-MDP above); ``lambda = 0`` is the
one-step learner (for Q(lambda), bit for bit Q-learning). The default ``trace_lambda = 0.9``,
decided before any run: with gamma = 0.9 a trace falls to ``0.81^k`` after ``k`` decisions, so
the credit of a goal reaches back the few macro-actions of a typical attack (half of it after
3 to 4 decisions) rather than one, which is what traces are for here, while the 20 % of
exploring choices (a Watkins cut, unless the random action is the greedy one) keep Q(lambda)'s
traces short anyway; it is also a common choice (Sutton and Barto's SARSA(lambda) gridworld
illustration uses 0.9). Replacing traces by default: Singh and Sutton (1996, "Reinforcement learning with replacing eligibility
traces") show accumulating traces inflating the credit of states revisited within a trial,
which the macro-actions do here (a robot that waits or supports stays in its state), and
replacing ones learning faster and more reliably in such tabular tasks.

Two readings of the paper are settings (:class:`LearnerConfig`), each with its
ablation (``make ablations``):

* ``heuristic_update``: when H is computed. ``every_decision`` (default): equation 5
  from the current Q at each decision where the heuristic suggests an action, as the
  paper's Table 3 writes it ("Compute H_t(s,a) using Equation 5 with the actions
  suggested by the case selected", inside the per-step loop; Table 2: "Update the
  values of H_t(s,a) as desired" at each step). With xi = eta = 1 the suggested
  action then wins every choice that does not explore. ``once`` (ablation ``h-once``):
  H(s, a) computed the first time a training choice uses the suggestion ``a`` in ``s``
  and kept (:func:`decide_one` keeps it), so that learning can overrule it once
  Q(s, a) falls by more than eta. A frozen table keeps nothing.
* ``exploration_meaning``: ``random_probability`` (default, the domain notes): a random
  action with probability ``exploration`` (0.2); ``exploitation_threshold``: equation 2
  literally, greedy if q <= p, so with p = 0.2 a random action with probability 0.8.

How the code is laid out. A decision is one compiled function, :func:`decide_one`, on
any state index and action mask: the update of the robot's pending decision, then the
choice, which becomes the pending decision. :func:`end_one` is a trial's end. The soccer
robots reach them through :func:`decide_robot` and :func:`end_robot`, compiled loops over
the fields where a robot decides that encode its state (:func:`cbharl_agents.encoder.encode_one`)
and its available actions first. Everything calls these: :meth:`RobotLearner.decide` and
:meth:`RobotLearner.end_trial` (the in-process teams, :mod:`cbharl_agents.teams`, and the
learner nodes, :mod:`cbharl_agents.agent`), the experiment engine's compiled loop
(:mod:`cbharl_agents.engine`), and the tests, which drive :func:`decide_one` and
:func:`end_one` on small MDPs (``tests/test_learner_convergence.py``). A :class:`QTables`
holds ``n_tables`` independent tables (one per field), each drawing its initial values and
its exploration from its own seeded generator (streams ``Q_INIT`` and ``EXPLORATION`` of
:mod:`cbharl_sim.seeding`), two draws per decision whatever is chosen, so that a run is
reproducible from its seed whatever the batch. Rewards are never passed around: a
decision's reward is the difference of the observation's ``trial_return`` between it and
the robot's next decision or the trial's end.

Pure Python + numpy + numba.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Sequence

import numpy as np

from cbharl_agents import encoder
from cbharl_sim import availability
from cbharl_framework.compiled import njit
from cbharl_framework.settings import setting, validate
from cbharl_sim.vocabulary import Outcome

_BLOCK = 256  # decisions of draws made ahead per table
_TIMEOUT = int(Outcome.TIMEOUT)  # the one ending a terminal update bootstraps from

# The values of the two choice settings, as the compiled code reads them.
H_EVERY_DECISION, H_ONCE = 1.0, 2.0
HEURISTIC_UPDATE = {"every_decision": H_EVERY_DECISION, "once": H_ONCE}
EXPLORE_RANDOM_PROBABILITY, EXPLORE_EXPLOITATION_THRESHOLD = 1.0, 2.0
EXPLORATION_MEANING = {"random_probability": EXPLORE_RANDOM_PROBABILITY, "exploitation_threshold": EXPLORE_EXPLOITATION_THRESHOLD}
TRACES_REPLACING, TRACES_ACCUMULATING = 1.0, 2.0
TRACES = {"replacing": TRACES_REPLACING, "accumulating": TRACES_ACCUMULATING}

#: The update rules, by the name an :class:`~cbharl_agents.algorithms.Algorithm` record gives (a table's
#: ``rule``): one-step Q-learning (equation 1), Watkins' Q(lambda), SARSA(lambda).
RULE_Q, RULE_WATKINS, RULE_SARSA = 0, 1, 2
UPDATE_RULES = {"q_learning": RULE_Q, "watkins_q_lambda": RULE_WATKINS, "sarsa_lambda": RULE_SARSA}


@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """The learning parameters (paper, section 6; xi decided, domain notes)."""

    alpha: float = setting(0.9, "Learning rate of equation 1", low=0.0, high=1.0)
    gamma: float = setting(0.9, "Discount factor, applied once per decision", low=0.0, high=0.999)
    exploration: float = setting(0.2, "Probability of a uniformly random action (equations 2 and 4)", low=0.0, high=1.0)
    eta: float = setting(1.0, "Margin of the heuristic action over the best Q value (equation 5)", low=0.0, high=100.0)
    xi: float = setting(1.0, "Weight of the heuristic in the choice (equation 4)", low=0.0, high=100.0)
    q_init_high: float = setting(1.0, "Q values start uniformly in [0, q_init_high]", low=0.0, high=100.0)
    heuristic_update: str = setting(
        "every_decision", "every_decision: H of equation 5 from the current Q at each decision (Table 3; with xi = eta = 1 "
        "the suggestion wins the choice); once: computed the first time the heuristic suggests a in s, then kept",
        choices=tuple(HEURISTIC_UPDATE),
    )
    exploration_meaning: str = setting(
        "random_probability", "random_probability: exploration is the probability of a random action; "
        "exploitation_threshold: equation 2 literally, greedy if q <= exploration (random with 1 - exploration)",
        choices=tuple(EXPLORATION_MEANING),
    )
    trace_lambda: float = setting(
        0.9, "lambda of SARSA(lambda) and Q(lambda): a pair's eligibility trace falls by gamma * lambda per decision "
        "(0: the one-step learners); the one-step Q-learners ignore it", low=0.0, high=1.0,
    )  # fmt: skip
    traces: str = setting(
        "replacing", "SARSA(lambda) and Q(lambda): replacing: a visited pair's trace is set to 1 (Singh and Sutton 1996); "
        "accumulating: 1 is added to it", choices=tuple(TRACES),
    )  # fmt: skip


#: The config as numba reads it (a namedtuple of floats, one per LearnerConfig field; a
#: choice setting as its value's code in :data:`CHOICE_CODES`).
Params = collections.namedtuple("Params", [f.name for f in dataclasses.fields(LearnerConfig)])
#: The code of each value of each choice setting, by name (so the order of a setting's choices means nothing).
CHOICE_CODES = {"heuristic_update": HEURISTIC_UPDATE, "exploration_meaning": EXPLORATION_MEANING, "traces": TRACES}

#: How a decision chooses: training and the three evaluation readings of Table 4.
POLICY_EQUATION_4 = 0  # equation 4 with exploration (training; reading B, "as trained")
POLICY_GREEDY = 1  # greedy on Q: no heuristic, no exploration, no draws (reading A)
POLICY_EXPLOIT = 2  # equation 4 without exploration, no draws (reading C)


def params(config: LearnerConfig) -> Params:
    """``config`` as the compiled code reads it (:attr:`QTables.params` holds it for the tables' config)."""
    value = lambda name: getattr(config, name)  # noqa: E731
    return Params(*(CHOICE_CODES[n][value(n)] if n in CHOICE_CODES else float(value(n)) for n in Params._fields))


#: What a decision reads and writes of a :class:`RobotLearner` (its own arrays, not copies), for numba:
#: the Q-tables, the kept heuristic values (NaN: not computed yet), the updates per (state, action),
#: the exploration draws, each table's update rule (``RULE_*``), its eligibility traces (a table of them,
#: and the list of the pairs whose trace is not zero, ``trace_count`` of them, as flat indices
#: ``state * n_actions + action``), and the semi-MDP bookkeeping (the pending decision, and the trial's
#: return when it was made: its reward is the return at the next decision minus this).
LearnerArrays = collections.namedtuple(
    "LearnerArrays",
    "q h updates draws draw_cursor rule trace trace_pairs trace_count pending_state pending_action return_at_decision "
    "last_td",
)


# The equations, compiled (a decision is a few rows of a table, where numpy's per-call overhead would dominate).
@njit
def _best(row, mask):
    """The available action with the highest value in ``row`` (the first on a tie), and that value: equation 2's argmax."""
    best, best_value = -1, -np.inf
    for a in range(len(row)):
        if (mask >> a) & 1 and row[a] > best_value:
            best, best_value = a, row[a]
    return best, best_value


@njit
def heuristic_value(q, h, t, state, a, mask, eta, once):
    """H(s, a) of equation 5 for the suggested, available action ``a`` on table ``t``, from the current Q;
    with ``once``, the value kept in ``h`` if there is one. A query: it writes nothing (:func:`decide_one` keeps H)."""
    if once and not np.isnan(h[t, state, a]):
        return h[t, state, a]
    return _best(q[t, state], mask)[1] - q[t, state, a] + eta


@njit
def _explores(draws, cursor, t, p):
    """Whether table ``t``'s choice explores (equation 2's test on its next draw ``u``), and the second draw, which
    picks the random action; a choice that may explore takes both draws of its decision, whatever it chooses."""
    u_explore, u_action = draws[t, cursor[t], 0], draws[t, cursor[t], 1]
    cursor[t] += 1
    if p.exploration_meaning == EXPLORE_EXPLOITATION_THRESHOLD:
        return u_explore > p.exploration, u_action
    return u_explore < p.exploration, u_action


@njit
def _random_available(mask, u, n_actions):
    """The action of ``mask`` that the uniform draw ``u`` picks: equation 2's random action."""
    n_available = 0
    for a in range(n_actions):
        n_available += (mask >> a) & 1
    k = min(int(u * n_available), n_available - 1)
    for a in range(n_actions):
        if (mask >> a) & 1:
            if k == 0:
                return a
            k -= 1
    return -1


@njit
def _choose(row, mask, suggested, bonus):
    """Equation 4's argmax over the actions of ``mask``: ``row[a]``, plus ``bonus`` (xi H) for ``suggested``."""
    best, best_value = -1, -np.inf
    for a in range(len(row)):
        if (mask >> a) & 1:
            value = row[a] + bonus if a == suggested else row[a]
            if value > best_value:
                best, best_value = a, value
    return best


@njit
def _q_update(q, updates, t, s, a, reward, next_state, next_mask, bootstrap, alpha, gamma):
    """Equation 1 on table ``t``, the max over the actions ``next_mask`` allows in ``next_state``; the TD error."""
    future = _best(q[t, next_state], next_mask)[1] if bootstrap else 0.0
    td = reward + gamma * future - q[t, s, a]
    q[t, s, a] += alpha * td
    updates[t, s, a] += 1
    return td


@njit
def _epsilon_greedy_value(row, mask, p):
    """The value of a state under equation 2's policy on its Q ``row``: ``(1 - e) max + e mean`` over the actions
    of ``mask``, ``e`` the probability of a random action (SARSA(lambda)'s bootstrap at a timeout)."""
    total, n = 0.0, 0
    for a in range(len(row)):
        if (mask >> a) & 1:
            total += row[a]
            n += 1
    e = 1.0 - p.exploration if p.exploration_meaning == EXPLORE_EXPLOITATION_THRESHOLD else p.exploration
    return (1.0 - e) * _best(row, mask)[1] + e * total / n


@njit
def _trace_update(learner, p, t, s, a, reward, future):
    """The TD error of (s, a), ``reward + gamma future - Q(s, a)``, spread along table ``t``'s traces: the trace of
    (s, a) set to 1 (replacing) or raised by 1 (accumulating), then ``Q(x) += alpha td e(x)`` for every pair x with
    a trace; the TD error."""
    td = reward + p.gamma * future - learner.q[t, s, a]
    trace, pairs, n_actions = learner.trace, learner.trace_pairs, learner.q.shape[2]
    e = trace[t, s, a]
    if e == 0.0:
        pairs[t, learner.trace_count[t]] = s * n_actions + a
        learner.trace_count[t] += 1
    trace[t, s, a] = 1.0 if p.traces == TRACES_REPLACING else e + 1.0
    for k in range(learner.trace_count[t]):
        x = pairs[t, k]
        learner.q[t, x // n_actions, x % n_actions] += p.alpha * td * trace[t, x // n_actions, x % n_actions]
    learner.updates[t, s, a] += 1
    return td


@njit
def _decay_traces(learner, t, factor):
    """Every trace of table ``t`` times ``factor`` (gamma lambda once per decision; 0: Watkins' cut); the pairs
    whose trace is then zero leave the list."""
    trace, pairs, n_actions = learner.trace, learner.trace_pairs, learner.q.shape[2]
    kept = 0
    for k in range(learner.trace_count[t]):
        x = pairs[t, k]
        e = trace[t, x // n_actions, x % n_actions] * factor
        trace[t, x // n_actions, x % n_actions] = e
        if e != 0.0:
            pairs[t, kept] = x
            kept += 1
    learner.trace_count[t] = kept


@njit
def decide_one(learner, p, t, state, mask, trial_return, suggested, learning, policy):
    """One decision of a :class:`RobotLearner` on table ``t`` (field ``t``), in ``state``; the action.

    With ``learning``, the pending decision's update on the reward since it was
    made (the field's ``trial_return`` now minus then), by the table's rule:
    equation 1 or Q(lambda)'s before the choice, SARSA(lambda)'s after it (its
    target is the action chosen). The choice is among the actions of ``mask``
    by ``policy`` (``POLICY_*``): equation 4 with the heuristic's ``suggested``
    action or -1, with exploration (two draws) or without; or greedy on Q (no
    draws). Then, for the lambda rules, the traces decay by gamma lambda (or, for
    Q(lambda) after a choice not greedy on Q, are cut), and the decision becomes
    the pending one. ``learner`` is :class:`LearnerArrays`, ``p`` :class:`Params`.
    A table whose draws this uses up needs :meth:`QTables.refill_used_up` before
    its next decision.
    """
    q, rule = learner.q, learner.rule[t]
    s, a = learner.pending_state[t], learner.pending_action[t]
    pending = learning and s >= 0
    reward = trial_return - learner.return_at_decision[t]
    if pending and rule == RULE_Q:
        learner.last_td[t] = _q_update(q, learner.updates, t, s, a, reward, state, mask, True, p.alpha, p.gamma)
    elif pending and rule == RULE_WATKINS:
        learner.last_td[t] = _trace_update(learner, p, t, s, a, reward, _best(q[t, state], mask)[1])
    explore, u_action = False, 0.0
    if policy == POLICY_EQUATION_4:
        explore, u_action = _explores(learner.draws, learner.draw_cursor, t, p)
    if explore:
        action = _random_available(mask, u_action, q.shape[2])
    elif policy == POLICY_GREEDY or not availability.is_available(mask, suggested):
        action = _best(q[t, state], mask)[0]
    else:
        once = p.heuristic_update == H_ONCE
        h = heuristic_value(q, learner.h, t, state, suggested, mask, p.eta, once)
        if once and learning and np.isnan(learner.h[t, state, suggested]):
            learner.h[t, state, suggested] = h  # kept from its first use in training
        action = _choose(q[t, state], mask, suggested, p.xi * h)
    if pending and rule == RULE_SARSA:
        learner.last_td[t] = _trace_update(learner, p, t, s, a, reward, q[t, state, action])
    if learning and rule != RULE_Q:
        # Watkins' cut: after a choice that is not greedy on Q (an exploration, or a suggestion equation 4 took),
        # the earlier pairs are no longer on the greedy path whose return Q(lambda) learns.
        greedy = rule == RULE_SARSA or action < 0 or q[t, state, action] == _best(q[t, state], mask)[1]
        _decay_traces(learner, t, p.gamma * p.trace_lambda if greedy else 0.0)
    learner.pending_state[t] = state
    learner.pending_action[t] = action
    learner.return_at_decision[t] = trial_return
    return action


@njit
def end_one(learner, p, t, state, mask, trial_return, bootstrap, learning):
    """The end of the trial on table ``t``, reached in ``state``: none pending after, no traces.

    With ``learning``, the pending decision's update by the table's rule on the
    reward since it was made (``trial_return`` now minus then), from ``state`` and
    its available actions ``mask`` only if ``bootstrap`` (a timeout: a truncation,
    not an end; SARSA(lambda) then bootstraps from the value of equation 2's policy).
    """
    q, rule = learner.q, learner.rule[t]
    s, a = learner.pending_state[t], learner.pending_action[t]
    reward = trial_return - learner.return_at_decision[t]
    if learning and s >= 0 and rule == RULE_Q:
        learner.last_td[t] = _q_update(q, learner.updates, t, s, a, reward, state, mask, bootstrap, p.alpha, p.gamma)
    elif learning and s >= 0:
        future = 0.0
        if bootstrap:
            future = _best(q[t, state], mask)[1] if rule == RULE_WATKINS else _epsilon_greedy_value(q[t, state], mask, p)
        learner.last_td[t] = _trace_update(learner, p, t, s, a, reward, future)
    _decay_traces(learner, t, 0.0)  # a trial's traces end with it
    learner.pending_state[t] = -1


@njit
def decide_robot(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, robot, fields, suggested,
                 learning, policy, actions):  # fmt: skip
    """The decisions of attacker ``robot`` on ``fields`` (table ``i`` learns on field ``i``) of an observation's arrays.

    On each field, the robot's state (:func:`cbharl_agents.encoder.encode_one`) and
    available actions (:func:`cbharl_sim.availability.available_mask`), then
    :func:`decide_one` with the heuristic's ``suggested[k]``; the action goes to ``actions[k]``.
    """
    for k in range(len(fields)):
        i = fields[k]
        state = encoder.encode_one(ball, ball_vel, pos, holder, attack_direction, i, robot)
        mask = availability.available_mask(ball, ball_vel, pos, holder, i, robot)
        actions[k] = decide_one(learner, p, i, state, mask, trial_return[i], suggested[k], learning, policy)


@njit
def end_robot(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, outcome, robot, fields, learning):
    """The trial's end for attacker ``robot`` on each of ``fields``: :func:`end_one` in the robot's state then,
    bootstrapping only after a timeout."""
    for k in range(len(fields)):
        i = fields[k]
        state = encoder.encode_one(ball, ball_vel, pos, holder, attack_direction, i, robot)
        mask = availability.available_mask(ball, ball_vel, pos, holder, i, robot)
        end_one(learner, p, i, state, mask, trial_return[i], outcome[i] == _TIMEOUT, learning)


class QTables:
    """``n_tables`` Q-tables of shape (n_states, n_actions), with their kept heuristic values and exploration draws.

    ``rules``: each table's update rule (``RULE_*``, default one-step Q-learning).
    """

    def __init__(
        self,
        config: LearnerConfig,
        n_states: int,
        n_actions: int,
        q_init: Sequence[np.random.Generator],
        exploration: Sequence[np.random.Generator],
        rules: Sequence[int] | None = None,
    ) -> None:
        if len(q_init) != len(exploration) or not q_init:
            raise ValueError("one q_init and one exploration generator per table")
        rules = [RULE_Q] * len(q_init) if rules is None else list(rules)
        if len(rules) != len(q_init) or not set(rules) <= set(UPDATE_RULES.values()):
            raise ValueError(f"rules = {rules}: expected one of {sorted(UPDATE_RULES.values())} (RULE_*) per table")
        self.config = config
        self.rule = np.array(rules, dtype=np.int64)  # each table's update rule, RULE_*
        self.n_actions = n_actions
        self.q = np.stack([gen.uniform(0.0, config.q_init_high, (n_states, n_actions)) for gen in q_init])
        self.h = np.full_like(self.q, np.nan)  # H(s, a) kept by heuristic_update = once; NaN: not computed yet
        self.updates = np.zeros(self.q.shape, dtype=np.int64)  # equation-1 updates per (state, action)
        self._explore = list(exploration)
        self.draws = np.empty((len(q_init), _BLOCK, 2))
        self.draw_cursor = np.zeros(len(q_init), dtype=np.int64)
        for t in range(len(q_init)):
            self._refill(t)

    @property
    def config(self) -> LearnerConfig:
        return self._config

    @config.setter
    def config(self, config: LearnerConfig) -> None:
        """A new config (the learner node's parameters may change at run time): checked, and its :attr:`params` made once."""
        validate(config, "learner config: ")
        self._config = config
        self.params = params(config)

    @property
    def draw_block(self) -> int:
        """Decisions of exploration draws made ahead per table."""
        return _BLOCK

    def _refill(self, t: int) -> None:
        self.draws[t] = self._explore[t].random((_BLOCK, 2))
        self.draw_cursor[t] = 0

    def refill_used_up(self, tables: np.ndarray) -> None:
        """New draws for each of ``tables`` whose block of draws is used up (after its decisions)."""
        for t in np.unique(tables[self.draw_cursor[tables] == _BLOCK]):
            self._refill(int(t))

    def draw_state(self) -> dict:
        """What resumes the exploration draws exactly (for checkpoints)."""
        return {
            "generators": [g.bit_generator.state for g in self._explore],
            "draws": self.draws.copy(),
            "cursor": self.draw_cursor.copy(),
        }

    def set_draw_state(self, state: dict) -> None:
        for gen, st in zip(self._explore, state["generators"]):
            gen.bit_generator.state = st
        self.draws[:] = state["draws"]
        self.draw_cursor[:] = state["cursor"]


class RobotLearner:
    """One attacker's learning on ``B`` fields (table ``i`` learns on field ``i``).

    The semi-MDP bookkeeping of the domain notes: :meth:`decide` first updates the
    robot's previous decision on each deciding field with the reward since it was
    made (the observation's ``trial_return`` now minus then), then chooses;
    :meth:`end_trial` gives the terminal update. The state is
    :mod:`cbharl_agents.encoder`'s, the available actions come from the
    observation (:mod:`cbharl_sim.availability`).
    """

    def __init__(self, tables: QTables, robot: int) -> None:
        self.tables = tables
        self.robot = robot
        n = tables.q.shape[0]
        self.pending_state = np.full(n, -1, dtype=np.int64)
        self.pending_action = np.zeros(n, dtype=np.int64)
        self.return_at_decision = np.zeros(n)
        self.last_td = np.zeros(n)
        # The eligibility traces of the current trial (SARSA(lambda), Q(lambda)): a table of them per field and
        # the pairs that have one, at most every pair once, so bounded by the table's size; emptied at its end.
        self.trace = np.zeros(tables.q.shape)
        self.trace_pairs = np.zeros((n, tables.q.shape[1] * tables.q.shape[2]), dtype=np.int64)
        self.trace_count = np.zeros(n, dtype=np.int64)

    def arrays(self) -> LearnerArrays:
        """The arrays a compiled decision (:func:`decide_one`) reads and writes: this learner's own."""
        t = self.tables
        return LearnerArrays(t.q, t.h, t.updates, t.draws, t.draw_cursor, t.rule, self.trace, self.trace_pairs,
                             self.trace_count, self.pending_state, self.pending_action, self.return_at_decision,
                             self.last_td)  # fmt: skip

    def forget_trial(self) -> None:
        """Forget the current trial without an update: no decision pending, no traces (its end was never seen)."""
        self.pending_state[:] = -1
        self.trace[:] = 0.0
        self.trace_count[:] = 0

    def decide(
        self, obs, fields: np.ndarray, suggested: np.ndarray, learning: bool = True, policy: int = POLICY_EQUATION_4
    ) -> np.ndarray:
        """The actions on ``fields`` (where this robot must decide), given the heuristic's suggestions.

        ``learning=False`` freezes the table (evaluation); ``policy`` (``POLICY_*``)
        chooses how: equation 4 with or without exploration, or greedy on Q.
        """
        fields = np.asarray(fields, dtype=np.int64)
        actions = np.empty(len(fields), dtype=np.int64)
        decide_robot(self.arrays(), self.tables.params, obs.ball, obs.ball_vel, obs.pos, obs.holder, obs.attack_direction,
                     obs.trial_return, self.robot, fields, np.asarray(suggested, np.int64), bool(learning), int(policy),
                     actions)  # fmt: skip
        self.tables.refill_used_up(fields)
        return actions

    def end_trial(self, obs, fields: np.ndarray, learning: bool = True) -> None:
        """The terminal update on ``fields`` whose trial ended (bootstrap after a timeout only)."""
        end_robot(self.arrays(), self.tables.params, obs.ball, obs.ball_vel, obs.pos, obs.holder, obs.attack_direction,
                  obs.trial_return, obs.outcome, self.robot, np.asarray(fields, dtype=np.int64), bool(learning))  # fmt: skip


def visit_statistics(updates: np.ndarray, masks_of_states: np.ndarray) -> dict:
    """How much of a set of tables learning reached: ``updates`` is ``(tables, states, actions)``.

    ``masks_of_states[s]`` is the bit mask of the actions available in state ``s``.
    Per table: the states visited (updated at least once), updates per visited
    state, and updates per visited (state, available action) pair; means over
    the tables, and the median pair's updates over all of them.
    """
    updates = np.asarray(updates)
    available = (np.asarray(masks_of_states)[:, None] >> np.arange(updates.shape[2])) & 1 == 1
    per_state = updates.sum(axis=2)
    visited = per_state > 0
    pairs = updates[:, available] if updates.size else updates
    visited_pairs = np.broadcast_to(visited[:, :, None], updates.shape)[:, available]
    reached = pairs[visited_pairs]
    n_visited = visited.sum(axis=1)
    return {
        "tables": int(updates.shape[0]),
        "states": int(updates.shape[1]),
        "visited_states": float(n_visited.mean()),
        "updates_per_visited_state": float(per_state.sum() / max(n_visited.sum(), 1)),
        "updates_per_visited_pair": float(reached.sum() / max(reached.size, 1)),
        "median_updates_per_visited_pair": float(np.median(reached)) if reached.size else 0.0,
        "visited_pairs_never_updated": float((reached == 0).mean()) if reached.size else 0.0,
    }
