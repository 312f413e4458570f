"""The team's active case, for ``B`` fields (domain notes, "Cases", decided).

The team has at most one active case per field. A robot that decides asks for
a suggestion; if no case is active, one is retrieved with the current
observation, and the attackers are matched to its roles (the cheapest
assignment, fixed for the case's life). Each robot then follows its role's
action sequence, one action per decision; a robot whose sequence is used up
gets no suggestion (``-1``, so H = 0 for a learner) until the case ends; so
does a robot whose next step is not available to it now
(:mod:`cbharl_sim.availability`): that step ends its role's sequence. One
exception, the step whose aim is already reached: a GET_BALL step offered to
the robot that holds the ball is skipped, and its next step offered. The
case ends when every role's sequence is used up, or when the trial ends
(:meth:`TeamCaseTracker.end_trial`, or an observation of a new trial or of a
finished one).

The retrieval service node (``B = 1``, one request per asking robot) and the
experiment engine (``B`` fields, one call per tick) share this class, so the
two robots' suggestions must not depend on how their questions are grouped:
two robots asking at the same tick get the same suggestions whether they ask
in one call or in two, in either order. Hence the one rule beyond the domain
notes: a case that ends at a tick is not followed by a new retrieval at that
same tick. (Otherwise, when in two separate calls the first answer used up the
case, the second call would retrieve a new case and answer from it, while in
one joint call the second robot would get no suggestion and no case would
follow.) The next decision, at a later tick, retrieves anew.

The per-field bookkeeping of a question (dropping a finished trial's case,
the same-tick rule, following the roles) runs in compiled code, on the
tracker's own arrays; retrieval is :meth:`Retriever.retrieve`.

Deterministic (no randomness). Pure Python + numpy + numba.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cbharl_cbr.cases import N_ROLES
from cbharl_cbr.retrieval import Retrieval, Retriever
from cbharl_sim import availability
from cbharl_framework.compiled import njit
from cbharl_sim.soccer import Observation
from cbharl_sim.vocabulary import N_ATTACKERS, Action

NO_SUGGESTION = -1

# Why a field has no active case: a code per field, and for _BY_RETRIEVAL the retrieval's own text.
_NOT_ASKED, _TRIAL_ENDED, _ENDED_THIS_TICK, _BY_RETRIEVAL = 0, 1, 2, 3
_REASON_TEXT = (
    "no robot has asked on this field yet",
    "the trial of the last case ended",
    "the team's case ended at this tick; the next decision retrieves a new one",
)
_GET_BALL = int(Action.GET_BALL)


@dataclasses.dataclass(frozen=True)
class ActiveCase:
    """What the tracker knows of one field's case (copies)."""

    active: bool  # False once every sequence is used up (see TeamCaseTracker.last_case)
    case_index: int
    case_id: str
    similarity: float  # Sim when the case was retrieved
    cost: float  # adaptation cost when the case was retrieved [m]
    role_of_robot: tuple[int, int]  # role index of attacker1 and attacker2
    adapted_positions: np.ndarray  # (2, 2) per role [m]
    sequences: tuple[tuple[int, ...], tuple[int, ...]]  # per role, the case's action ids
    next_action: tuple[int, int]  # per role, how many actions of its sequence are used up
    trial: int  # the trial the case was retrieved in


class TeamCaseTracker:
    """At most one active case per field of ``n_fields``, followed role by role.

    ``retriever`` may be replaced later by one over the same case base (new
    thresholds, say): the sequences are read from the case base once, here.
    """

    def __init__(self, retriever: Retriever, n_fields: int) -> None:
        if n_fields < 1:
            raise ValueError(f"a tracker needs at least one field, got n_fields = {n_fields}")
        self.retriever = retriever
        self.n_fields = n_fields
        case_base = retriever.case_base
        lengths = [[len(seq) for seq in per_role] for per_role in case_base.sequences]
        self._lengths = np.array(lengths, dtype=np.int64).reshape(len(case_base), N_ROLES)
        longest = max(1, int(self._lengths.max(initial=0)))
        # Padded with NO_SUGGESTION, one column past the longest, so that one gather reads the next action of any
        # role, NO_SUGGESTION once its sequence is used up.
        self._actions = np.full((len(case_base), N_ROLES, longest + 1), NO_SUGGESTION, dtype=np.int64)
        for index, per_role in enumerate(case_base.sequences):
            for role, seq in enumerate(per_role):
                self._actions[index, role, : len(seq)] = seq

        self._active = np.zeros(n_fields, dtype=bool)
        self._case = np.full(n_fields, -1, dtype=np.int64)
        self._trial = np.full(n_fields, -1, dtype=np.int64)
        self._similarity = np.full(n_fields, np.nan)
        self._cost = np.full(n_fields, np.nan)
        self._role_of_robot = np.full((n_fields, N_ATTACKERS), -1, dtype=np.int64)
        self._adapted = np.full((n_fields, N_ROLES, 2), np.nan)
        self._cursor = np.zeros((n_fields, N_ROLES), dtype=np.int64)  # actions used up, per role
        # The last question on the field was answered from its case (active then, maybe ended by it).
        self._answered = np.zeros(n_fields, dtype=bool)
        # The (trial, step) at which the last case ended, for the same-tick rule.
        self._ended_trial = np.full(n_fields, -1, dtype=np.int64)
        self._ended_step = np.full(n_fields, -1, dtype=np.int64)
        self._reason = np.full(n_fields, _NOT_ASKED, dtype=np.int64)
        self._retrieval_text = [""] * n_fields  # the last retrieval's reason, per field

    def suggest(self, obs, robots) -> np.ndarray:
        """The suggested action of each robot asking now, ``(B, 2)``; ``-1`` for no suggestion.

        ``robots`` is a ``(B, 2)`` bool mask of the attackers deciding now. A
        field's case is dropped first if ``obs`` shows a new trial or a finished
        one; then, where a robot asks and no case is active, one is retrieved.
        Each asking robot gets the next action of its role and moves on by one.
        """
        asking = np.array(robots, dtype=bool)  # a copy: it is masked below
        if asking.shape != (self.n_fields, N_ATTACKERS):
            raise ValueError(f"robots must be a ({self.n_fields}, {N_ATTACKERS}) bool mask, got shape {asking.shape}")
        trial = np.asarray(obs.trial, dtype=np.int64)
        step = np.asarray(obs.step, dtype=np.int64)
        done = np.asarray(obs.done, dtype=bool)
        if trial.shape != (self.n_fields,) or step.shape != (self.n_fields,) or done.shape != (self.n_fields,):
            raise ValueError(f"trial, step and done of the observation must have shape ({self.n_fields},)")

        to_retrieve = np.empty(self.n_fields, dtype=np.int64)
        n_retrieve = _before_retrieval(self._active, self._trial, self._answered, self._case, self._ended_trial,
                                       self._ended_step, self._reason, trial, step, done, asking, to_retrieve)  # fmt: skip
        if n_retrieve:
            self._start(self.retriever.retrieve(obs, to_retrieve[:n_retrieve]), trial)
        suggestion = np.full((self.n_fields, N_ATTACKERS), NO_SUGGESTION, dtype=np.int64)
        ball, ball_vel, pos = (np.asarray(a, dtype=float) for a in (obs.ball, obs.ball_vel, obs.pos))
        _follow(self._actions, self._lengths, self._active, self._case, self._role_of_robot, self._cursor,
                self._answered, self._ended_trial, self._ended_step, self._reason, asking, trial, step,
                ball, ball_vel, pos, np.asarray(obs.holder, dtype=np.int64), suggestion)  # fmt: skip
        return suggestion

    def warm_up(self) -> None:
        """Load the compiled code of a question (bookkeeping and retrieval) with a throwaway tracker, so the first real one is not slow."""
        TeamCaseTracker(self.retriever, 1).suggest(Observation.still(), np.ones((1, N_ATTACKERS), dtype=bool))

    def end_trial(self, fields=None) -> None:
        """Drop the active case of ``fields`` (indices; default all): their trial ended."""
        rows = np.arange(self.n_fields) if fields is None else np.asarray(fields).reshape(-1)
        if rows.size and rows.dtype.kind not in "iu":
            raise ValueError(f"fields must be field indices, got {rows.dtype} values")
        self._drop(rows)
        self._ended_trial[rows] = -1
        self._ended_step[rows] = -1

    def active_case(self, field: int) -> ActiveCase | None:
        """Field ``field``'s active case, or ``None`` (then :meth:`reason` says why)."""
        return self._describe(field) if self._active[field] else None

    def last_case(self, field: int) -> ActiveCase | None:
        """The case the last question on field ``field`` was answered from, or ``None``.

        The same as :meth:`active_case`, except right after an answer that used
        up the case's last sequence: then the ended case (``active`` False), so
        that a service can still report which case its answer came from.
        """
        return self._describe(field) if self._answered[field] else None

    def _describe(self, field: int) -> ActiveCase:
        index = int(self._case[field])
        return ActiveCase(
            active=bool(self._active[field]),
            case_index=index,
            case_id=self.retriever.case_base.ids[index],
            similarity=float(self._similarity[field]),
            cost=float(self._cost[field]),
            role_of_robot=tuple(int(r) for r in self._role_of_robot[field]),
            adapted_positions=self._adapted[field].copy(),
            sequences=self.retriever.case_base.sequences[index],
            next_action=tuple(int(c) for c in self._cursor[field]),
            trial=int(self._trial[field]),
        )

    def reason(self, field: int) -> str:
        """Why field ``field`` has no active case ("" if it has one)."""
        if self._active[field]:
            return ""
        code = int(self._reason[field])
        return self._retrieval_text[field] if code == _BY_RETRIEVAL else _REASON_TEXT[code]

    @property
    def active(self) -> np.ndarray:
        """``(B,)`` bool: the fields with an active case (a copy)."""
        return self._active.copy()

    def _start(self, retrieval: Retrieval, trial: np.ndarray) -> None:
        self._reason[retrieval.fields] = _BY_RETRIEVAL
        for field, text in zip(retrieval.fields.tolist(), retrieval.reason_text):
            self._retrieval_text[field] = text
        rows = retrieval.fields[retrieval.found]
        self._active[rows] = True
        self._case[rows] = retrieval.case_index[retrieval.found]
        self._trial[rows] = trial[rows]
        self._similarity[rows] = retrieval.similarity[retrieval.found]
        self._cost[rows] = retrieval.cost[retrieval.found]
        self._role_of_robot[rows] = retrieval.role_of_robot[retrieval.found]
        self._adapted[rows] = retrieval.adapted_positions[retrieval.found]
        self._cursor[rows] = 0

    def _drop(self, rows: np.ndarray) -> None:
        for field in rows.tolist():
            _drop_case(self._active, self._answered, self._case, self._reason, field)


@njit
def _drop_case(active, answered, case, reason, f):
    """Field ``f`` has no case any more: its trial ended."""
    active[f] = False
    answered[f] = False
    case[f] = -1
    reason[f] = _TRIAL_ENDED


@njit
def _before_retrieval(active, case_trial, answered, case, ended_trial, ended_step, reason, trial, step, done, asking,
                      to_retrieve):  # fmt: skip
    """Drop the cases of new or finished trials, apply the same-tick rule; the fields to retrieve for, their count.

    ``asking`` loses the robots of finished trials; the fields that ask and
    have no active case are written to ``to_retrieve``, except those whose
    case ended at this very tick.
    """
    n_retrieve = 0
    for f in range(len(active)):
        if active[f] and (trial[f] != case_trial[f] or done[f]):
            _drop_case(active, answered, case, reason, f)
        if done[f]:
            asking[f, 0] = asking[f, 1] = False
        if (asking[f, 0] or asking[f, 1]) and not active[f]:
            if ended_trial[f] == trial[f] and ended_step[f] == step[f]:
                reason[f] = _ENDED_THIS_TICK
            else:
                to_retrieve[n_retrieve] = f
                n_retrieve += 1
    return n_retrieve


@njit
def _follow(actions, lengths, active, case, role_of_robot, cursor, answered, ended_trial, ended_step, reason, asking,
            trial, step, ball, ball_vel, pos, holder, suggestion):  # fmt: skip
    """Each asking robot's next step of its role, in ``suggestion``; the cases used up end at this tick.

    A GET_BALL step offered to the robot that holds the ball is already done:
    skipped. Any other step the robot may not choose now ends its role's
    sequence (it gets no suggestion).
    """
    followed = False
    for f in range(len(active)):
        if asking[f, 0] or asking[f, 1]:
            answered[f] = active[f]
        if not active[f]:
            continue
        c = case[f]
        for robot in range(2):
            if not asking[f, robot]:
                continue
            followed = True
            role = role_of_robot[f, robot]
            while actions[c, role, cursor[f, role]] == _GET_BALL and holder[f] == robot:
                cursor[f, role] += 1
            action = actions[c, role, cursor[f, role]]
            if action == NO_SUGGESTION:
                continue
            if availability.is_available(availability.available_mask(ball, ball_vel, pos, holder, f, robot), action):
                suggestion[f, robot] = action
                cursor[f, role] += 1
            else:
                cursor[f, role] = lengths[c, role]
    if followed:
        for f in range(len(active)):
            if active[f] and cursor[f, 0] >= lengths[case[f], 0] and cursor[f, 1] >= lengths[case[f], 1]:
                ended_trial[f] = trial[f]
                ended_step[f] = step[f]
                reason[f] = _ENDED_THIS_TICK
                active[f] = False
