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
* every choice, every max and the heuristic's action range over the actions
  *available* in the state (equation 2: "among those available in state s";
  :mod:`cbharl_sim.availability`, passed as a bit mask): an unavailable
  suggestion counts as none (H = 0).

Two readings of the paper are settings (:class:`LearnerConfig`), each with its
ablation (``make ablations``):

* ``heuristic_update``: when H is computed. ``every_decision`` (default): H is
  equation 5 from the current Q at each decision where the heuristic suggests an
  action, as the paper's Table 3 writes it ("Compute H_t(s,a) using Equation 5
  with the actions suggested by the case selected", inside the per-step loop;
  Table 2: "Update the values of H_t(s,a) as desired" at each step; equation 5
  is written in the current Q). With xi = eta = 1 the suggested action then
  wins the choice; what Q learns is still Q-learning's (off-policy), which the
  greedy reading of Table 4 shows. ``once`` (ablation ``h-once``): H(s, a)
  computed the first time the heuristic suggests ``a`` in ``s`` and kept, so
  that learning can overrule it once Q(s, a) falls by more than eta. Frozen
  evaluation never writes a kept H.
* ``exploration_meaning``: ``random_probability`` (default, the domain notes):
  a random action with probability ``exploration`` (0.2);
  ``exploitation_threshold``: equation 2 read literally, greedy if q <= p, so
  with p = 0.2 a random action with probability 0.8.

Macro-actions make the task a semi-MDP (domain notes, decided): one update per
decision of a robot, on the reward summed since its previous decision, with
gamma applied once per decision; at the end of a trial each robot gets its
terminal update, bootstrapping only after a timeout (a truncation).

Everything is batched: ``L`` independent tables updated in one numpy call. Every
table draws its initial values and its exploration from its own seeded
generator (streams ``Q_INIT`` and ``EXPLORATION`` of :mod:`cbharl_sim.seeding`),
two draws per decision whatever is chosen, so a run is reproducible from its
seed whatever the batch.

A decision step is one compiled function, :func:`decide_robot` (state, available
actions, update of the previous decision, choice), and a trial's end another,
:func:`end_robot`: :meth:`RobotLearner.decide` and :meth:`RobotLearner.end_trial`
call them for each field (the in-process teams, :mod:`cbharl_agents.teams`, and
the learner nodes, :mod:`cbharl_agents.agent`), and the experiment engine's
compiled loop (:mod:`cbharl_agents.engine`) calls :func:`decide_robot` itself.
Both encode the robot's state and hand it to :func:`decide_one` and
:func:`end_one`, which work on any state index and action mask (the tests drive
them on small MDPs, ``tests/test_learner_convergence.py``).
Rewards are never passed around: a decision's reward is the difference of the
observation's ``trial_return`` (summed by the rules kernel) between it and the
robot's next decision or the trial's end.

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


#: The config as numba reads it (a namedtuple of floats, one per LearnerConfig field; a
#: choice setting as its value's code in :data:`CHOICE_CODES`).
Params = collections.namedtuple("Params", [f.name for f in dataclasses.fields(LearnerConfig)])
#: The code of each value of each choice setting, by name (so the order of a setting's choices means nothing).
CHOICE_CODES = {"heuristic_update": HEURISTIC_UPDATE, "exploration_meaning": EXPLORATION_MEANING}

#: How a decision chooses: training and the three evaluation readings of Table 4.
POLICY_EQUATION_4 = 0  # equation 4 with exploration (training; reading B, "as trained")
POLICY_GREEDY = 1  # greedy on Q: no heuristic, no exploration, no draws (reading A)
POLICY_EXPLOIT = 2  # equation 4 without exploration, no draws (reading C)


def params(config: LearnerConfig) -> Params:
    value = lambda name: getattr(config, name)  # noqa: E731
    return Params(*(CHOICE_CODES[n][value(n)] if n in CHOICE_CODES else float(value(n)) for n in Params._fields))


#: What a decision reads and writes of a :class:`RobotLearner` (its own arrays, not copies), for numba:
#: the Q-tables, the kept heuristic values (NaN: not computed yet), the updates per (state, action),
#: the exploration draws, and the semi-MDP bookkeeping (the pending decision, and the trial's
#: return when it was made: its reward is the return at the next decision minus this).
LearnerArrays = collections.namedtuple(
    "LearnerArrays", "q h updates draws draw_cursor pending_state pending_action return_at_decision last_td"
)


# The equations, compiled (called for a few rows per tick, where numpy's per-call overhead would
# dominate), one table at a time: the batched loops, the decisions and the engine's loop call them.
@njit
def _best(row, mask):
    """The available action with the highest value in ``row`` (the first on a tie), and that value."""
    best, best_value = -1, -np.inf
    for a in range(len(row)):
        if (mask >> a) & 1 and row[a] > best_value:
            best, best_value = a, row[a]
    return best, best_value


@njit
def _h_value(q, h, t, state, a, mask, eta, once, learning):
    """H(s, a) of equation 5 for the suggested (available) action ``a``, from the current Q; with ``once``, the
    value kept in ``h`` (computed and kept at its first use while ``learning``: a frozen table keeps nothing)."""
    if once and not np.isnan(h[t, state, a]):
        return h[t, state, a]
    value = _best(q[t, state], mask)[1] - q[t, state, a] + eta
    if once and learning:
        h[t, state, a] = value
    return value


@njit
def _choose_one(q, h, t, state, suggested, mask, draws, cursor, p, exploring, learning):
    """Equation 4 on table ``t`` over the actions of ``mask`` (equation 2 if ``suggested`` is -1 or
    unavailable); ``exploring``: with its random actions, from the table's next two draws (else none);
    ``learning``: the table is not frozen (a kept H may be written)."""
    explore = False
    if exploring:
        u_explore, u_action = draws[t, cursor[t], 0], draws[t, cursor[t], 1]
        cursor[t] += 1
        if p.exploration_meaning == EXPLORE_EXPLOITATION_THRESHOLD:
            explore = u_explore > p.exploration
        else:
            explore = u_explore < p.exploration
    if explore:
        n_available = 0
        for a in range(q.shape[2]):
            n_available += (mask >> a) & 1
        k = min(int(u_action * n_available), n_available - 1)
        for a in range(q.shape[2]):
            if (mask >> a) & 1:
                if k == 0:
                    return a
                k -= 1
    row = q[t, state]
    if suggested < 0 or not (mask >> suggested) & 1:
        return _best(row, mask)[0]
    bonus = p.xi * _h_value(q, h, t, state, suggested, mask, p.eta, p.heuristic_update == H_ONCE, learning)
    best, best_value = -1, -np.inf
    for a in range(len(row)):
        if (mask >> a) & 1:
            value = row[a] + bonus if a == suggested else row[a]
            if value > best_value:
                best, best_value = a, value
    return best


@njit
def _update_one(q, updates, t, s, a, reward, next_state, next_mask, bootstrap, alpha, gamma):
    """Equation 1 on table ``t``, the max over the actions ``next_mask`` allows in ``next_state``; the TD error."""
    future = _best(q[t, next_state], next_mask)[1] if bootstrap else 0.0
    td = reward + gamma * future - q[t, s, a]
    q[t, s, a] += alpha * td
    updates[t, s, a] += 1
    return td


@njit
def decide_one(learner, p, t, state, mask, trial_return, suggested, learning, policy):
    """One decision of a :class:`RobotLearner` on table ``t`` (field ``t``), in ``state``; the action.

    The semi-MDP bookkeeping (see :class:`RobotLearner`): with ``learning``,
    the update of the previous decision on the reward since it was made (the
    field's ``trial_return`` now minus then); then the choice among the actions
    of ``mask`` by ``policy`` (``POLICY_*``: equation 4 with the heuristic's
    ``suggested`` action or -1, with or without exploration; or the best Q
    value, no draws); the decision becomes the pending one. ``learner`` is
    :class:`LearnerArrays`, ``p`` :class:`Params`. A table whose draws this
    uses up needs :meth:`QTables.refill_used_up` before its next decision.
    """
    if learning and learner.pending_state[t] >= 0:
        learner.last_td[t] = _update_one(
            learner.q, learner.updates, t, learner.pending_state[t], learner.pending_action[t],
            trial_return - learner.return_at_decision[t], state, mask, True, p.alpha, p.gamma,
        )  # fmt: skip
    if policy == POLICY_GREEDY:
        action = _best(learner.q[t, state], mask)[0]
    else:
        action = _choose_one(learner.q, learner.h, t, state, suggested, mask, learner.draws, learner.draw_cursor, p,
                             policy == POLICY_EQUATION_4, learning)  # fmt: skip
    learner.pending_state[t] = state
    learner.pending_action[t] = action
    learner.return_at_decision[t] = trial_return
    return action


@njit
def decide_robot(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, i, robot, suggested,
                 learning, policy):  # fmt: skip
    """The decision step of attacker ``robot`` on field ``i`` (table ``i``) of an observation's arrays; the action.

    Its state (:func:`cbharl_agents.encoder.encode_one`), its available actions
    (:func:`cbharl_sim.availability.available_mask`), then :func:`decide_one`:
    the one implementation of a decision, for :meth:`RobotLearner.decide` (the
    in-process teams and the learner nodes) and the experiment engine's loop.
    """
    state = encoder.encode_one(ball, ball_vel, pos, holder, attack_direction, i, robot)
    mask = availability.available_mask(ball, ball_vel, pos, holder, i, robot)
    return decide_one(learner, p, i, state, mask, trial_return[i], suggested, learning, policy)


@njit
def end_one(learner, p, t, state, mask, trial_return, bootstrap, learning):
    """The terminal step of a :class:`RobotLearner` on table ``t`` whose trial ended in ``state``: none pending after.

    With ``learning``, the pending decision's update on the reward since it was
    made (``trial_return`` now minus then), from ``state`` and its available
    actions ``mask`` only if ``bootstrap`` (a timeout: a truncation, not an end).
    """
    if learning and learner.pending_state[t] >= 0:
        learner.last_td[t] = _update_one(
            learner.q, learner.updates, t, learner.pending_state[t], learner.pending_action[t],
            trial_return - learner.return_at_decision[t], state, mask, bootstrap, p.alpha, p.gamma,
        )  # fmt: skip
    learner.pending_state[t] = -1


@njit
def end_robot(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, outcome, i, robot, learning):
    """The terminal step of attacker ``robot`` on field ``i`` (table ``i``) whose trial ended: :func:`end_one` in
    the robot's state then, bootstrapping only after a timeout."""
    state = encoder.encode_one(ball, ball_vel, pos, holder, attack_direction, i, robot)
    mask = availability.available_mask(ball, ball_vel, pos, holder, i, robot)
    end_one(learner, p, i, state, mask, trial_return[i], outcome[i] == _TIMEOUT, learning)


@njit
def _decide(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, robot, fields, suggested,
            learning, policy, actions):  # fmt: skip
    for k in range(len(fields)):
        actions[k] = decide_robot(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, fields[k],
                                  robot, suggested[k], learning, policy)  # fmt: skip


@njit
def _end(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, outcome, robot, fields, learning):
    for k in range(len(fields)):
        end_robot(learner, p, ball, ball_vel, pos, holder, attack_direction, trial_return, outcome, fields[k], robot,
                  learning)  # fmt: skip


class QTables:
    """``n_tables`` Q-tables of shape (n_states, n_actions), with their kept heuristic values and exploration draws."""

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
        self.h = np.full_like(self.q, np.nan)  # H(s, a) kept by heuristic_update = once; NaN: not computed yet
        self.updates = np.zeros(self.q.shape, dtype=np.int64)  # equation-1 updates per (state, action)
        self._explore = list(exploration)
        self.draws = np.empty((len(q_init), _BLOCK, 2))
        self.draw_cursor = np.zeros(len(q_init), dtype=np.int64)
        for t in range(len(q_init)):
            self._refill(t)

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

    def choose(self, tables: np.ndarray, states: np.ndarray, masks: np.ndarray, suggested: np.ndarray) -> np.ndarray:
        """Equation 4 for each (table, state) among the actions of ``masks``, with the heuristic's action or -1."""
        tables = np.asarray(tables, dtype=np.int64)
        actions = np.array([
            _choose_one(self.q, self.h, t, s, a, m, self.draws, self.draw_cursor, params(self.config), True, True)
            for t, s, m, a in zip(tables, np.asarray(states, np.int64), np.asarray(masks, np.int64), np.asarray(suggested, np.int64))
        ], dtype=np.int64)  # fmt: skip
        self.refill_used_up(tables)
        return actions

    def heuristic(self, tables: np.ndarray, states: np.ndarray, masks: np.ndarray, suggested: np.ndarray) -> np.ndarray:
        """H of equation 5, ``(n, n_actions)``: zero but for each suggested available action (-1: none).

        A query: with ``heuristic_update = once`` it reads the kept values and keeps none (a choice does).
        """
        h = np.zeros((len(tables), self.n_actions))
        p = params(self.config)
        for k, (t, s, m, a) in enumerate(zip(np.asarray(tables, np.int64), np.asarray(states, np.int64),
                                             np.asarray(masks, np.int64), np.asarray(suggested, np.int64))):  # fmt: skip
            if availability.is_available(m, a):
                h[k, a] = _h_value(self.q, self.h, t, s, a, m, p.eta, p.heuristic_update == H_ONCE, False)
        return h

    def update(self, tables, states, actions, rewards, next_states, next_masks, bootstrap) -> np.ndarray:
        """Equation 1 for each (table, state, action), the max over ``next_masks``; the TD errors."""
        c = self.config
        return np.array([
            _update_one(self.q, self.updates, t, s, a, r, s2, m2, b, c.alpha, c.gamma)
            for t, s, a, r, s2, m2, b in zip(np.asarray(tables, np.int64), np.asarray(states, np.int64),
                                             np.asarray(actions, np.int64), np.asarray(rewards, float),
                                             np.asarray(next_states, np.int64), np.asarray(next_masks, np.int64),
                                             np.asarray(bootstrap, bool))
        ])  # fmt: skip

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

    def arrays(self) -> LearnerArrays:
        """The arrays a compiled decision (:func:`decide_robot`) reads and writes: this learner's own."""
        t = self.tables
        return LearnerArrays(t.q, t.h, t.updates, t.draws, t.draw_cursor, self.pending_state, self.pending_action,
                             self.return_at_decision, self.last_td)  # fmt: skip

    def decide(
        self, obs, fields: np.ndarray, suggested: np.ndarray, learning: bool = True, policy: int = POLICY_EQUATION_4
    ) -> np.ndarray:
        """The actions on ``fields`` (where this robot must decide), given the heuristic's suggestions.

        ``learning=False`` freezes the table (evaluation); ``policy`` (``POLICY_*``)
        chooses how: equation 4 with or without exploration, or greedy on Q.
        """
        fields = np.asarray(fields, dtype=np.int64)
        actions = np.empty(len(fields), dtype=np.int64)
        _decide(self.arrays(), params(self.tables.config), obs.ball, obs.ball_vel, obs.pos, obs.holder,
                obs.attack_direction, obs.trial_return, self.robot, fields, np.asarray(suggested, np.int64),
                bool(learning), int(policy), actions)  # fmt: skip
        self.tables.refill_used_up(fields)
        return actions

    def end_trial(self, obs, fields: np.ndarray, learning: bool = True) -> None:
        """The terminal update on ``fields`` whose trial ended (bootstrap after a timeout only)."""
        _end(self.arrays(), params(self.tables.config), obs.ball, obs.ball_vel, obs.pos, obs.holder,
             obs.attack_direction, obs.trial_return, obs.outcome, self.robot, np.asarray(fields, dtype=np.int64),
             bool(learning))  # fmt: skip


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
