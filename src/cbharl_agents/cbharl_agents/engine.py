"""The experiment's engine: every field of a batch played through its phases, in compiled code where it can.

A job (:mod:`cbharl_agents.workers`) is one :class:`~cbharl_sim.soccer.SoccerBatch`
with one field per (algorithm, session). Fields are independent (their own
streams, tables, case-tracker row), so instead of stepping them in lockstep, one
tick and one Python round at a time (:func:`cbharl_agents.teams.play`),
:func:`play_phases` advances every field in compiled code (:func:`_run`) until
it needs Python: a CB-HAQL decision (the case tracker and retrieval are numpy),
a trial's end (the terminal updates run in
:meth:`~cbharl_agents.teams.LearningTeam.end_trial`, then the reset), or new
random draws (the generators live in Python). Q-learning and HAQL decisions,
every greedy one, and CB-HAQL's once the tracker has answered, are made in the
compiled loop by the learner's own decision step
(:func:`cbharl_agents.learner.decide_robot`, which
:meth:`~cbharl_agents.learner.RobotLearner.decide` calls too, for one field) with the HAQL rule
(:func:`cbharl_agents.heuristics.rule_suggestion`), on the learners' and the
batch's own arrays (:meth:`~cbharl_agents.learner.RobotLearner.arrays`,
:attr:`SoccerBatch.arrays <cbharl_sim.soccer.SoccerBatch>`), and commanded by
:func:`cbharl_sim.soccer_kernel.apply_command` (as :meth:`SoccerBatch.step`);
the rules' kernel steps the whole batch at each tick. A field's trajectory,
tables and outcomes are therefore exactly those of
:func:`~cbharl_agents.teams.play` on a team from
:func:`~cbharl_agents.teams.make_team`, phase after phase (tested, bit for bit),
and identical for any number of workers and any plan.

Pure Python + numpy + numba; no rclpy.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import numpy as np

from cbharl_agents import heuristics
from cbharl_agents import learner as learner_core
from cbharl_agents.heuristics import CaseHeuristic
from cbharl_agents.learner import LearnerConfig, RobotLearner
from cbharl_sim import soccer_kernel as kernel
from cbharl_framework.compiled import njit
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import N_ATTACKERS

# Why the compiled loop stops for Python, per field.
_EV_NONE, _EV_ENDED, _EV_NOISE, _EV_PYTHON, _EV_EXPLORE = 0, 1, 2, 3, 4
#: How a field's learners decide (see :func:`play_phases`): by their heuristic provider's kind (no heuristic,
#: the HAQL rule, the case tracker's suggestion asked in Python), or through the phase's team in Python.
KIND_NONE, KIND_RULE, KIND_CASE = heuristics.NONE, heuristics.RULE, heuristics.CASES
KIND_PYTHON = 3


@njit
def _run(p, b, l0, l1, lp, fields, kind, learning, policy, suggestion, ready, fresh, use_learners, draw_block, event):
    """Advance each of ``fields`` of batch ``b`` until it needs Python; ``event[i]`` says why (the bits ``1 << event`` returned).

    At a decision, a field's learners decide here by ``kind[i]``:
    :data:`KIND_NONE` (no heuristic), :data:`KIND_RULE` (the HAQL rule),
    :data:`KIND_CASE` (the case tracker's ``suggestion[i]``, which Python
    fills in and marks ``ready[i]``: until then the field stops with
    ``_EV_PYTHON``); fields whose ``policy`` is greedy need no suggestion.
    :data:`KIND_PYTHON` fields stop for the team to decide and command them,
    after which ``fresh[i]`` makes them tick before looking at decisions again
    (and is cleared). ``l0``, ``l1``: the learners'
    :class:`~cbharl_agents.learner.LearnerArrays`, ``lp`` their parameters.

    The rules' kernel steps the whole batch at each tick (one call for all
    fields is half the cost of one call per field); a field that has stopped
    is held out of it by marking it ``done`` until the call returns (the kernel
    leaves a done field untouched and reads nothing else of it).
    """
    must_decide, done, cursor = b.must_decide, b.done, b.cursor
    noise_block = b.uniform.shape[1]
    n = len(done)
    saved_done = done.copy()
    active = np.zeros(n, dtype=np.bool_)
    listed = np.zeros(n, dtype=np.bool_)
    look = np.zeros(n, dtype=np.bool_)
    for k in range(len(fields)):
        i = fields[k]
        listed[i] = True
        if done[i]:
            raise ValueError("a finished field cannot be advanced: reset it first")
        if cursor[i] >= noise_block or (use_learners and (l0.draw_cursor[i] >= draw_block or l1.draw_cursor[i] >= draw_block)):
            raise IndexError("a field's random draws are used up: refill before advancing it")
        active[i] = True
        look[i] = not fresh[i]
        fresh[i] = False
        event[i] = _EV_NONE
    for i in range(n):
        if not listed[i]:
            done[i] = True  # held out of the kernel's ticks
    reward = np.zeros(n)  # the kernel's per-tick output; learners read the trial's return instead
    field, suggested, action = np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros(1, np.int64)  # one field's decision
    n_active = len(fields)
    while n_active > 0:
        for k in range(len(fields)):
            i = fields[k]
            if not active[i]:
                continue
            if look[i] and (must_decide[i, 0] or must_decide[i, 1]):
                how = kind[i]
                greedy = policy[i] == learner_core.POLICY_GREEDY
                if how == KIND_PYTHON or (how == KIND_CASE and not greedy and not ready[i]):
                    event[i] = _EV_PYTHON
                    active[i] = False
                    done[i] = True
                    n_active -= 1
                    continue
                s0, s1 = -1, -1
                if how == KIND_RULE and not greedy:
                    s0 = heuristics.rule_suggestion(b.ball, b.holder, b.attack_direction, i, 0)
                    s1 = heuristics.rule_suggestion(b.ball, b.holder, b.attack_direction, i, 1)
                elif how == KIND_CASE and not greedy:
                    s0, s1 = suggestion[i, 0], suggestion[i, 1]
                    ready[i] = False
                a0, a1 = -1, -1
                field[0] = i
                if must_decide[i, 0]:
                    suggested[0] = s0
                    learner_core.decide_robot(l0, lp, b.ball, b.ball_vel, b.pos, b.holder, b.attack_direction,
                                              b.trial_return, 0, field, suggested, learning[i], policy[i], action)  # fmt: skip
                    a0 = action[0]
                if must_decide[i, 1]:
                    suggested[0] = s1
                    learner_core.decide_robot(l1, lp, b.ball, b.ball_vel, b.pos, b.holder, b.attack_direction,
                                              b.trial_return, 1, field, suggested, learning[i], policy[i], action)  # fmt: skip
                    a1 = action[0]
                if a0 >= 0:
                    kernel.apply_command(b, i, 0, a0)
                if a1 >= 0:
                    kernel.apply_command(b, i, 1, a1)
                if l0.draw_cursor[i] == draw_block or l1.draw_cursor[i] == draw_block:
                    event[i] = _EV_EXPLORE
                    active[i] = False
                    done[i] = True
                    n_active -= 1
                    continue
            look[i] = True
        if n_active == 0:
            break
        kernel.advance(p, b, reward)
        for k in range(len(fields)):
            i = fields[k]
            if not active[i]:
                continue
            if done[i]:
                event[i] = _EV_ENDED
                active[i] = False
                n_active -= 1
            elif cursor[i] == noise_block:
                event[i] = _EV_NOISE
                active[i] = False
                done[i] = True
                n_active -= 1
    events = 0
    for i in range(n):  # back from held out: every field but the ended ones is as it was
        if not listed[i]:
            done[i] = saved_done[i]
        else:
            events |= 1 << event[i]
            if event[i] != _EV_ENDED:
                done[i] = False
    return events


@dataclasses.dataclass
class Phase:
    """Trials a field plays with one team (and, for learners, one pair of flags)."""

    name: str
    trials: np.ndarray  # (B,) trials of this phase per field (0: skipped)
    team: object
    learning: bool = False
    policy: int = learner_core.POLICY_EQUATION_4


@dataclasses.dataclass
class Record:
    """Per-trial outcomes of one phase, ``(B, max trials)``; -1 where a field plays fewer."""

    outcome: np.ndarray
    ticks: np.ndarray
    decisions: np.ndarray


def _no_learner() -> learner_core.LearnerArrays:
    """Stand-in arrays of the learners' types, for jobs without learners (the loop never touches them)."""
    return RobotLearner(learner_core.QTables(LearnerConfig(), 1, 1, [np.random.default_rng(0)], [np.random.default_rng(0)]),
                        0).arrays()  # fmt: skip


def play_phases(
    batch: SoccerBatch,
    phases: Sequence[Phase],
    learners: Sequence[RobotLearner] | None = None,
    kind: np.ndarray | None = None,
    cases: CaseHeuristic | None = None,
    on_trials: Callable[[np.ndarray], None] | None = None,
) -> dict[str, Record]:
    """Play every field of ``batch`` through ``phases`` in order; the per-trial records by phase.

    The same as :func:`cbharl_agents.teams.play` phase after phase on each
    field, but each field moves on alone: it runs in compiled code until it needs
    Python (see the module docstring), and starts its next phase as soon as it
    finishes one. With ``learners`` (the :class:`RobotLearner` pair the phases'
    :class:`~cbharl_agents.teams.LearningTeam` objects share), ``kind[i]`` says
    how field ``i``'s learners decide (``KIND_*``, the kind of their heuristic
    provider; :data:`KIND_CASE` fields ask ``cases``, the teams' provider);
    :data:`KIND_PYTHON`, and every field without ``learners``, decides
    through the phase's team. ``on_trials(fields)`` is called with the fields
    whose trial ended.
    """
    n = batch.n_fields
    s = batch.s
    obs = s.observation()
    use_learners = learners is not None
    if use_learners:
        l0, l1 = (lrn.arrays() for lrn in learners)
        lp = learners[0].tables.params
        draw_block = learners[0].tables.draw_block
        kind = np.full(n, KIND_PYTHON) if kind is None else np.asarray(kind, dtype=np.int64)
        if (kind == KIND_CASE).any() and cases is None:
            raise ValueError("fields of the case kind need the case-based heuristic")
    else:
        l0 = l1 = _no_learner()
        lp = learner_core.params(LearnerConfig())
        draw_block = -1
        kind = np.full(n, KIND_PYTHON)
    records = {
        ph.name: Record(*(np.full((n, int(ph.trials.max(initial=0))), -1, dtype=dt) for dt in (np.int8, np.int32, np.int32)))
        for ph in phases
    }
    phase = np.zeros(n, dtype=np.int64)
    played = np.zeros(n, dtype=np.int64)
    learning = np.zeros(n, dtype=bool)
    policy = np.zeros(n, dtype=np.int64)
    suggestion = np.full((n, N_ATTACKERS), -1, dtype=np.int64)
    ready = np.zeros(n, dtype=bool)
    fresh = np.zeros(n, dtype=bool)
    finished = np.zeros(n, dtype=bool)
    event = np.zeros(n, dtype=np.int64)
    by_case = kind == KIND_CASE

    def enter(fields: np.ndarray) -> np.ndarray:
        """Move ``fields`` past phases they have no trials in; the ones that still play."""
        for i in fields:
            while phase[i] < len(phases) and played[i] >= phases[phase[i]].trials[i]:
                phase[i] += 1
                played[i] = 0
            if phase[i] == len(phases):
                finished[i] = True
            else:
                learning[i], policy[i] = phases[phase[i]].learning, phases[phase[i]].policy
        return fields[~finished[fields]]

    batch.reset(enter(np.arange(n)))
    running = np.flatnonzero(~finished)
    while len(running):
        events = _run(batch.params, batch.arrays, l0, l1, lp, running, kind, learning, policy, suggestion, ready, fresh,
                      use_learners, draw_block, event)  # fmt: skip
        if events & (1 << _EV_ENDED | 1 << _EV_NOISE | 1 << _EV_EXPLORE):
            # New draws wherever a block is used up, whatever else happened at that tick (as SoccerBatch.step
            # and RobotLearner.decide do): a trial can end at the tick that uses up the block.
            batch.refill_used_up()
            if use_learners:
                for lrn in learners:
                    lrn.tables.refill_used_up(running)
        if events & (1 << _EV_PYTHON):
            python = running[event[running] == _EV_PYTHON]
            case = python[by_case[python]]
            if len(case):
                suggestion[case] = cases.suggest_team(obs, case, s.must_decide[case])
                ready[case] = True
            others = python[~by_case[python]]
            for p_index in np.unique(phase[others]) if len(others) else ():
                fields = others[phase[others] == p_index]
                deciding = np.zeros((n, N_ATTACKERS), dtype=bool)
                deciding[fields] = s.must_decide[fields]
                batch.command(phases[p_index].team.act(obs, deciding))
                fresh[fields] = True
        if events & (1 << _EV_ENDED):
            ended = running[event[running] == _EV_ENDED]
            for p_index in np.unique(phase[ended]):
                fields = ended[phase[ended] == p_index]
                ph = phases[p_index]
                ph.team.end_trial(obs, fields)
                rec = records[ph.name]
                rec.outcome[fields, played[fields]] = s.outcome[fields]
                rec.ticks[fields, played[fields]] = s.step[fields]
                rec.decisions[fields, played[fields]] = s.decisions[fields].sum(axis=1)
            played[ended] += 1
            if on_trials is not None:
                on_trials(ended)
            again = enter(ended)
            if len(again):
                batch.reset(again)
            if len(again) < len(ended):
                running = np.flatnonzero(~finished)
    return records
