"""Tabular Q-learning with an injected heuristic: Q-learning, HAQL and CB-HAQL.

One learner for all three algorithms of the paper; they differ only by the
heuristic action passed to :meth:`QTables.choose` (see :mod:`cbharl_agents.heuristics`):

* the update is Q-learning's (equation 1):
  ``Q(s,a) <- Q(s,a) + alpha [r + gamma max_a' Q(s',a') - Q(s,a)]``;
* the choice is equation 4, ``argmax_a [Q(s,a) + xi H(s,a)]`` with probability
  ``1 - exploration``, a uniformly random action otherwise, where H is equation 5:
  ``H(s,a) = max_i Q(s,i) - Q(s,a) + eta`` for the heuristic's action, 0 for the
  others. Without a heuristic action (Q-learning, or no case) H = 0 and the rule
  is plain epsilon-greedy (equation 2).

Macro-actions make the task a semi-MDP (domain notes, decided): one update per
decision of a robot, on the reward summed since its previous decision, with
gamma applied once per decision; at the end of a trial each robot gets its
terminal update, bootstrapping only after a timeout (a truncation).

Everything is batched: ``L`` independent tables updated in one numpy call. Every
table draws its initial values and its exploration from its own seeded
generator (streams ``Q_INIT`` and ``EXPLORATION`` of :mod:`cbharl_sim.seeding`),
two draws per decision whatever is chosen, so a run is reproducible from its
seed whatever the batch.

A decision's bookkeeping is one compiled function, :func:`decide_one`:
:meth:`RobotLearner.decide` calls it for each deciding field, and so does the
experiment engine's compiled loop (:mod:`cbharl_agents.experiment`).

Pure Python + numpy + numba.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Sequence

import numba
import numpy as np

from cbharl_sim.settings import setting, validate

_BLOCK = 256  # decisions of draws made ahead per table


@dataclasses.dataclass(frozen=True)
class LearnerConfig:
    """The learning parameters (paper, section 6; xi decided, domain notes)."""

    alpha: float = setting(0.9, "Learning rate of equation 1", low=0.0, high=1.0)
    gamma: float = setting(0.9, "Discount factor, applied once per decision", low=0.0, high=0.999)
    exploration: float = setting(0.2, "Probability of a uniformly random action (equations 2 and 4)", low=0.0, high=1.0)
    eta: float = setting(1.0, "Margin of the heuristic action over the best Q value (equation 5)", low=0.0, high=100.0)
    xi: float = setting(1.0, "Weight of the heuristic in the choice (equation 4)", low=0.0, high=100.0)
    q_init_high: float = setting(1.0, "Q values start uniformly in [0, q_init_high]", low=0.0, high=100.0)


#: The config as numba reads it (a namedtuple of floats, one per LearnerConfig field).
Params = collections.namedtuple("Params", [f.name for f in dataclasses.fields(LearnerConfig)])


def params(config: LearnerConfig) -> Params:
    return Params(*(float(getattr(config, name)) for name in Params._fields))


#: What a decision reads and writes of a :class:`RobotLearner` (its own arrays, not copies), for numba.
LearnerArrays = collections.namedtuple("LearnerArrays", "q draws draw_cursor pending_state pending_action reward_sum last_td")


# The equations, compiled (called for a few rows per tick, where numpy's per-call overhead would
# dominate), one table at a time: the batched loops, the decisions and the engine's loop call them.
@numba.njit(cache=True)
def _heuristic(q, tables, states, suggested, eta, h):
    for k in range(len(tables)):
        a = suggested[k]
        if a >= 0:
            row = q[tables[k], states[k]]
            h[k, a] = row.max() - row[a] + eta


@numba.njit(cache=True)
def _choose_one(q, t, state, suggested, draws, cursor, exploration, eta, xi):
    """Equation 4 on table ``t`` (equation 2 if ``suggested`` is -1); uses the table's next two draws."""
    n_actions = q.shape[2]
    u_explore, u_action = draws[t, cursor[t], 0], draws[t, cursor[t], 1]
    cursor[t] += 1
    if u_explore < exploration:
        return min(int(u_action * n_actions), n_actions - 1)
    row = q[t, state]
    best, best_value = 0, -np.inf
    h_margin = row.max() + eta  # Q(s,a) + H(s,a) of the suggested action when xi = 1
    for a in range(n_actions):
        value = row[a]
        if a == suggested:
            value += xi * (h_margin - row[a])
        if value > best_value:
            best, best_value = a, value
    return best


@numba.njit(cache=True)
def _choose(q, tables, states, suggested, draws, cursor, exploration, eta, xi, out):
    for k in range(len(tables)):
        out[k] = _choose_one(q, tables[k], states[k], suggested[k], draws, cursor, exploration, eta, xi)


@numba.njit(cache=True)
def _update_one(q, t, s, a, reward, next_state, bootstrap, alpha, gamma):
    """Equation 1 on table ``t``; returns the TD error."""
    future = q[t, next_state].max() if bootstrap else 0.0
    td = reward + gamma * future - q[t, s, a]
    q[t, s, a] += alpha * td
    return td


@numba.njit(cache=True)
def _update(q, tables, states, actions, rewards, next_states, bootstrap, alpha, gamma, td):
    for k in range(len(tables)):
        td[k] = _update_one(q, tables[k], states[k], actions[k], rewards[k], next_states[k], bootstrap[k], alpha, gamma)


@numba.njit(cache=True)
def decide_one(learner, p, t, state, suggested, learning, greedy):
    """One decision of a :class:`RobotLearner` on table ``t`` (field ``t``), in ``state``; the action.

    The semi-MDP bookkeeping (see :class:`RobotLearner`): with ``learning``,
    the update of the previous decision on the reward summed since; then the
    choice (equation 4 with the heuristic's ``suggested`` action or -1;
    ``greedy``: the best Q value, no draws); the decision becomes the pending
    one. ``learner`` is :class:`LearnerArrays`, ``p`` :class:`Params`. A table
    whose draws this uses up needs :meth:`QTables.refill_used_up` before its
    next decision.
    """
    if learning and learner.pending_state[t] >= 0:
        learner.last_td[t] = _update_one(
            learner.q, t, learner.pending_state[t], learner.pending_action[t], learner.reward_sum[t], state, True,
            p.alpha, p.gamma,
        )  # fmt: skip
    if greedy:
        action = np.argmax(learner.q[t, state])
    else:
        action = _choose_one(learner.q, t, state, suggested, learner.draws, learner.draw_cursor, p.exploration, p.eta, p.xi)
    learner.pending_state[t] = state
    learner.pending_action[t] = action
    learner.reward_sum[t] = 0.0
    return action


@numba.njit(cache=True)
def _decide(learner, p, tables, states, suggested, learning, greedy, actions):
    for k in range(len(tables)):
        actions[k] = decide_one(learner, p, tables[k], states[k], suggested[k], learning, greedy)


class QTables:
    """``n_tables`` Q-tables of shape (n_states, n_actions), with their exploration draws."""

    def __init__(
        self,
        config: LearnerConfig,
        n_states: int,
        n_actions: int,
        q_init: Sequence[np.random.Generator],
        exploration: Sequence[np.random.Generator],
    ) -> None:
        validate(config, "learner config: ")
        if len(q_init) != len(exploration) or not q_init:
            raise ValueError("one q_init and one exploration generator per table")
        self.config = config
        self.n_actions = n_actions
        self.q = np.stack([gen.uniform(0.0, config.q_init_high, (n_states, n_actions)) for gen in q_init])
        self._explore = list(exploration)
        self._draws = np.empty((len(q_init), _BLOCK, 2))
        self._cursor = np.zeros(len(q_init), dtype=np.int64)
        for t in range(len(q_init)):
            self._refill(t)

    def _refill(self, t: int) -> None:
        self._draws[t] = self._explore[t].random((_BLOCK, 2))
        self._cursor[t] = 0

    def refill_used_up(self, tables: np.ndarray) -> None:
        """New draws for each of ``tables`` whose block of draws is used up (after its decisions)."""
        for t in np.unique(tables[self._cursor[tables] == _BLOCK]):
            self._refill(int(t))

    def heuristic(self, tables: np.ndarray, states: np.ndarray, suggested: np.ndarray) -> np.ndarray:
        """H of equation 5, ``(n, n_actions)``: zero but for each suggested action (-1: none)."""
        h = np.zeros((len(tables), self.n_actions))
        _heuristic(self.q, np.asarray(tables, np.int64), np.asarray(states, np.int64), np.asarray(suggested, np.int64),
                   self.config.eta, h)  # fmt: skip
        return h

    def choose(self, tables: np.ndarray, states: np.ndarray, suggested: np.ndarray) -> np.ndarray:
        """Equation 4 for each (table, state), with the heuristic's action or -1 (equation 2)."""
        tables = np.asarray(tables, dtype=np.int64)
        c = self.config
        actions = np.empty(len(tables), dtype=np.int64)
        _choose(self.q, tables, np.asarray(states, np.int64), np.asarray(suggested, np.int64), self._draws, self._cursor,
                c.exploration, c.eta, c.xi, actions)  # fmt: skip
        self.refill_used_up(tables)
        return actions

    def update(
        self,
        tables: np.ndarray,
        states: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_states: np.ndarray,
        bootstrap: np.ndarray,
    ) -> np.ndarray:
        """Equation 1 for each (table, state, action); returns the TD errors."""
        td = np.empty(len(tables))
        _update(self.q, np.asarray(tables, np.int64), np.asarray(states, np.int64), np.asarray(actions, np.int64),
                np.asarray(rewards, np.float64), np.asarray(next_states, np.int64), np.asarray(bootstrap, np.bool_),
                self.config.alpha, self.config.gamma, td)  # fmt: skip
        return td

    def draw_state(self) -> dict:
        """What resumes the exploration draws exactly (for checkpoints)."""
        return {
            "generators": [g.bit_generator.state for g in self._explore],
            "draws": self._draws.copy(),
            "cursor": self._cursor.copy(),
        }

    def set_draw_state(self, state: dict) -> None:
        for gen, st in zip(self._explore, state["generators"]):
            gen.bit_generator.state = st
        self._draws[:] = state["draws"]
        self._cursor[:] = state["cursor"]


class RobotLearner:
    """One attacker's learning on ``B`` fields (table ``i`` learns on field ``i``).

    The semi-MDP bookkeeping of the domain notes: :meth:`decide` first updates the
    robot's previous decision on each deciding field with the reward summed since
    (:meth:`add_reward`), then chooses; :meth:`end_trial` gives the terminal update.
    """

    def __init__(self, tables: QTables, robot: int, encode) -> None:
        self.tables = tables
        self.robot = robot
        self._encode = encode
        n = tables.q.shape[0]
        self.pending_state = np.full(n, -1, dtype=np.int64)
        self.pending_action = np.zeros(n, dtype=np.int64)
        self.reward_sum = np.zeros(n)
        self.last_td = np.zeros(n)

    def arrays(self) -> LearnerArrays:
        """The arrays a compiled decision (:func:`decide_one`) reads and writes: this learner's own."""
        t = self.tables
        return LearnerArrays(t.q, t._draws, t._cursor, self.pending_state, self.pending_action, self.reward_sum, self.last_td)

    def add_reward(self, rewards: np.ndarray) -> None:
        """Add each field's team reward of a tick (or of a trial's end)."""
        self.reward_sum += rewards

    def _update_pending(self, fields: np.ndarray, states: np.ndarray, bootstrap: np.ndarray) -> None:
        has = self.pending_state[fields] >= 0
        f = fields[has]
        if len(f):
            self.last_td[f] = self.tables.update(
                f, self.pending_state[f], self.pending_action[f], self.reward_sum[f], states[has], bootstrap[has]
            )

    def decide(self, obs, fields: np.ndarray, suggested: np.ndarray, learning: bool = True, greedy: bool = False) -> np.ndarray:
        """The actions on ``fields`` (where this robot must decide), given the heuristic's suggestions.

        ``learning=False`` freezes the table (evaluation); ``greedy=True`` chooses
        the best Q value, without heuristic or exploration.
        """
        fields = np.asarray(fields, dtype=np.int64)
        states = self._encode(obs, self.robot)[fields]
        actions = np.empty(len(fields), dtype=np.int64)
        _decide(self.arrays(), params(self.tables.config), fields, states, np.asarray(suggested, np.int64), bool(learning),
                bool(greedy), actions)  # fmt: skip
        self.tables.refill_used_up(fields)
        return actions

    def end_trial(self, obs, fields: np.ndarray, bootstrap: np.ndarray, learning: bool = True) -> None:
        """The terminal update on ``fields`` whose trial ended (bootstrap after a timeout only)."""
        fields = np.asarray(fields, dtype=np.int64)
        if learning:
            self._update_pending(fields, self._encode(obs, self.robot)[fields], np.asarray(bootstrap, dtype=bool))
        self.pending_state[fields] = -1
        self.reward_sum[fields] = 0.0
