"""Diagnostics behind README's explanations of two misses (in-process, seeded, nothing written).

``kick-values``: why trained tables time out. Trains one algorithm's tables in-process
(``teams.play``, seed 2009, the experiment's defaults), then plays them in reading B (as
trained, table frozen) on other start positions, and over the holder's decisions reports
how often KICK_TO_GOAL is the greedy action among the available ones and its mean Q
against the best other available action (keeping the ball), in all trials and in those
that time out.

``rule-range``: whether any shooting distance lets the HAQL rule's play score 20 % with
the defender off. The rule alone (``teams.RuleTeam``: DRIBBLE_TO_GOAL, then KICK_TO_GOAL
within the given distance of the goal's centre; SUPPORT or GET_BALL without the ball) for
each distance, 500 trials each; the rule itself shoots within ``RULE_KICK_DISTANCE``. This
probe changes no setting.

``defender``: what the defender's clearances do. For each baseline team (CBR alone, the
rule alone, random play; 500 trials each by default), the defender's clearances per trial,
the share of them that leave the field (the trial ends out or close with the clearance as
the ball's last touch) and the share of the team's goals scored after the defender touched
the ball in that trial (a clearance or a deflection), from the rules' own counters
(``FieldArrays.clearances``, ``cleared_last``, ``defender_touches``).

``suggestions``: how much of a heuristic learner's play its heuristic covers. Trains one
algorithm's tables in-process as ``kick-values`` does, then plays them in reading B and counts,
over the decisions, those where the heuristic suggested an action (a case's, or the rule's), with
and without the ball. The
CBR-alone team plays its scripted default (the rule's play) where CB-HAQL plays its Q-table.

Usage:
  tools/wsrun .venv/bin/python tools/diagnose.py kick-values --algorithm q [--sessions 10] [--trials 1000]
  tools/wsrun .venv/bin/python tools/diagnose.py rule-range [--distances 0.9 1.5 2.1]
  tools/wsrun .venv/bin/python tools/diagnose.py defender [--teams cbr rule random] [--trials 500]
  tools/wsrun .venv/bin/python tools/diagnose.py suggestions --algorithm cbhaql [--sessions 10] [--trials 1000]
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import pathlib
import sys

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
for package in ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents"):
    sys.path.append(str(REPO / "src" / package))  # the source tree, unless the workspace provides the packages

from cbharl_agents import algorithms, encoder, protocol, teams  # noqa: E402
from cbharl_agents.learner import POLICY_EQUATION_4  # noqa: E402
from cbharl_cbr.casebase import load_case_base  # noqa: E402
from cbharl_cbr.retrieval import Retriever  # noqa: E402
from cbharl_sim import availability  # noqa: E402
from cbharl_sim.config import SimConfig  # noqa: E402
from cbharl_sim.soccer import SoccerBatch  # noqa: E402
from cbharl_sim.vocabulary import Action, Outcome  # noqa: E402

KICK = int(Action.KICK_TO_GOAL)


def outcome_shares(outcomes: np.ndarray) -> str:
    counts = collections.Counter(Outcome(int(o)).name.lower() for o in outcomes.ravel())
    return ", ".join(f"{name} {100 * n / outcomes.size:.1f}" for name, n in sorted(counts.items()))


class HolderRecorder:
    """Plays a learning team and records, at each holder's decision, its Q of the kick and of the best other action."""

    def __init__(self, team: teams.LearningTeam) -> None:
        self.team = team
        self.rows: list[tuple[int, int, bool, float, float, bool]] = []  # field, trial, kick greedy, Q kick, Q other, kicked

    def act(self, obs, deciding: np.ndarray) -> np.ndarray:
        actions = self.team.act(obs, deciding)
        for field, robot in np.argwhere(deciding):
            if obs.holder[field] != robot:
                continue
            one = obs.field(field)
            available = np.flatnonzero(availability.action_mask(one, robot)[0])
            q = self.team.learners[robot].tables.q[field, int(encoder.encode(one, robot)[0])]
            others = available[available != KICK]
            greedy = int(available[np.argmax(q[available])])
            self.rows.append((int(field), int(obs.trial[field]), greedy == KICK, float(q[KICK]),
                              float(q[others].max()), int(actions[field, robot]) == KICK))  # fmt: skip
        return actions

    def end_trial(self, obs, fields: np.ndarray) -> None:
        self.team.end_trial(obs, fields)


def trained_team(args: argparse.Namespace) -> tuple[list[int], teams.LearningTeam]:
    """``args.algorithm``'s team trained ``args.trials`` trials in-process on ``args.sessions`` fields, then frozen
    to play reading B (as trained); the sessions and the team."""
    sessions = list(range(args.sessions))
    team = teams.make_team(args.algorithm, args.seed, sessions, retriever=Retriever(load_case_base()))
    teams.play(SoccerBatch(SimConfig(), args.seed, sessions), team, args.trials)
    team.learning, team.policy = False, POLICY_EQUATION_4
    return sessions, team


def kick_values(args: argparse.Namespace) -> None:
    sessions, team = trained_team(args)
    recorder = HolderRecorder(team)
    outcomes = teams.play(SoccerBatch(SimConfig(), args.seed + 1, sessions), recorder, args.evaluation)
    print(f"{args.algorithm}, {args.sessions} sessions x {args.trials} training trials, reading B over "
          f"{outcomes.size} trials: {outcome_shares(outcomes)}")  # fmt: skip
    rows = [r for r in recorder.rows if r[1] < args.evaluation]
    timed_out = np.array([outcomes[f, t] == Outcome.TIMEOUT for f, t, *_ in rows])
    values = np.array([r[2:] for r in rows], dtype=float)
    for name, where in (("all holder decisions", np.ones(len(rows), bool)), ("in trials that time out", timed_out)):
        v = values[where]
        print(f"  {name}: {len(v)}; KICK_TO_GOAL greedy in {100 * v[:, 0].mean():.1f} %, chosen in "
              f"{100 * v[:, 3].mean():.1f} %; mean Q: kick {v[:, 1].mean():+.1f}, best other {v[:, 2].mean():+.1f}")


class SuggestionCounter:
    """A heuristic provider that passes on another's suggestions and counts them, with and without the ball."""

    def __init__(self, heuristic) -> None:
        self.heuristic = heuristic
        self.counts = collections.Counter()

    def suggest(self, obs, robot: int, fields: np.ndarray) -> np.ndarray:
        suggested = self.heuristic.suggest(obs, robot, fields)
        holding = np.asarray(obs.holder)[fields] == robot
        for kind, where in (("holder", holding), ("other", ~holding)):
            self.counts[kind + " decisions"] += int(where.sum())
            self.counts[kind + " suggested"] += int((where & (suggested >= 0)).sum())
        return suggested


def suggestions(args: argparse.Namespace) -> None:
    sessions, team = trained_team(args)
    counter = team.heuristic = SuggestionCounter(team.heuristic)
    outcomes = teams.play(SoccerBatch(SimConfig(), args.seed + 1, sessions), team, args.evaluation)
    c = counter.counts
    print(f"{args.algorithm}, {args.sessions} sessions x {args.trials} training trials, reading B over {outcomes.size} "
          f"trials: {outcome_shares(outcomes)}")  # fmt: skip
    for kind, label in (("holder", "with the ball"), ("other", "without the ball")):
        print(f"  decisions {label}: {c[kind + ' decisions']}, a suggestion in "
              f"{100 * c[kind + ' suggested'] / max(c[kind + ' decisions'], 1):.1f} %")


def rule_range(args: argparse.Namespace) -> None:
    config = dataclasses.replace(SimConfig(), defender_on_field=not args.defender_off)
    for distance in args.distances:
        outcomes = teams.play(SoccerBatch(config, args.seed, range(50)), teams.RuleTeam(kick_distance=distance), 10)
        print(f"shoot within {distance:.2f} m ({outcomes.size} trials, seed {args.seed}): {outcome_shares(outcomes)}")


def defender_clearances(team_name: str, seed: int, trials: int, fields: int = 50) -> dict[str, float]:
    """The defender's clearances in ``trials`` trials of baseline ``team_name`` (see the module docstring)."""
    batch = SoccerBatch(SimConfig(), seed, range(fields))
    s = batch.s
    ended = []  # (outcome, clearances, cleared last, defender touches) per trial

    def record(fields: np.ndarray) -> None:
        ended.extend(zip(s.outcome[fields], s.clearances[fields], s.cleared_last[fields], s.defender_touches[fields]))

    teams.play(batch, protocol.baseline_team(team_name, seed, range(fields)), trials // fields, on_trial_end=record)
    outcome, clearances, cleared_last, touches = (np.array(column) for column in zip(*ended))
    left = cleared_last & np.isin(outcome, (Outcome.OUT, Outcome.CLOSE))
    goals = outcome == Outcome.GOAL
    return {
        "trials": len(outcome),
        "clearances_per_trial": float(clearances.mean()),
        "clearances_leaving_the_field": 100.0 * left.sum() / max(clearances.sum(), 1),
        "outs_from_a_clearance": 100.0 * left.sum() / max(np.isin(outcome, (Outcome.OUT, Outcome.CLOSE)).sum(), 1),
        "goals": 100.0 * goals.mean(),
        "goals_after_a_defender_touch": 100.0 * (goals & (touches > 0)).sum() / max(goals.sum(), 1),
    }


def defender(args: argparse.Namespace) -> None:
    for name in args.teams:
        r = defender_clearances(name, args.seed, args.trials)
        print(f"{name} ({r['trials']} trials, seed {args.seed}): goals {r['goals']:.1f} %; "
              f"{r['clearances_per_trial']:.2f} clearances per trial, {r['clearances_leaving_the_field']:.1f} % of them leave "
              f"the field ({r['outs_from_a_clearance']:.1f} % of the balls out or close); "
              f"{r['goals_after_a_defender_touch']:.1f} % of the goals come after the defender touched the ball")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    kick = commands.add_parser("kick-values", help="the trained tables' values of shooting and of keeping the ball")
    kick.add_argument("--algorithm", choices=algorithms.GRAPH_LEARNING, default="q")
    kick.add_argument("--sessions", type=int, default=10)
    kick.add_argument("--trials", type=int, default=1000)
    kick.add_argument("--evaluation", type=int, default=100)
    kick.add_argument("--seed", type=int, default=2009)
    rule = commands.add_parser("rule-range", help="the rule's play with other shooting distances")
    rule.add_argument("--distances", type=float, nargs="+", default=[0.9, 1.2, 1.5, 1.8, 2.1, 2.4, 2.7])
    rule.add_argument("--seed", type=int, default=7)
    rule.add_argument("--defender-on", dest="defender_off", action="store_false", help="keep the defender on the field")
    clear = commands.add_parser("defender", help="where the defender's clearances go, and the goals after its touches")
    clear.add_argument("--teams", nargs="+", choices=protocol.BASELINES, default=["cbr", "rule", "random"])
    clear.add_argument("--trials", type=int, default=500)
    clear.add_argument("--seed", type=int, default=7)
    hint = commands.add_parser("suggestions", help="how much of a trained heuristic learner's play its heuristic covers")
    hint.add_argument("--algorithm", choices=("haql", "cbhaql"), default="cbhaql")
    hint.add_argument("--sessions", type=int, default=10)
    hint.add_argument("--trials", type=int, default=1000)
    hint.add_argument("--evaluation", type=int, default=100)
    hint.add_argument("--seed", type=int, default=2009)
    args = parser.parse_args(argv)
    commands_ = {"kick-values": kick_values, "rule-range": rule_range, "defender": defender, "suggestions": suggestions}
    commands_[args.command](args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
