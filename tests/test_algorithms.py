"""The algorithm records: one record is all an algorithm is, for the teams, the engine and the learner node."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cbharl_agents import algorithms, heuristics, protocol, teams
from cbharl_agents.agent import LearnerNodeSettings, RobotAgent
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.casebase import load_case_base
from cbharl_cbr.retrieval import Retriever

pytestmark = pytest.mark.unit

TINY = protocol.ExperimentConfig(sessions=2, trials=6, evaluation_trials=2, cbr_trials=2, seed=5, window=2)


def test_a_new_record_with_a_known_heuristic_is_that_learner_everywhere_in_process(monkeypatch):
    # An algorithm is its record: a copy of HAQL's under another name trains the same tables, bit for bit,
    # in the compiled engine and through the teams, with nothing else told about it.
    monkeypatch.setitem(algorithms.BY_NAME, "haql_copy", dataclasses.replace(algorithms.BY_NAME["haql"], name="haql_copy"))
    for compiled in (True, False):
        ours = protocol.run_learning(TINY, [0, 1], ("haql_copy",), compiled=compiled)
        theirs = protocol.run_learning(TINY, [0, 1], ("haql",), compiled=compiled)
        for phase, record in theirs["records"].items():
            assert np.array_equal(ours["records"][phase].outcome, record.outcome), phase
        for mine, other in zip(ours["learners"], theirs["learners"]):
            assert np.array_equal(mine.tables.q, other.tables.q)
    team = teams.make_team("haql_copy", 5, [0])
    assert isinstance(team.heuristic, heuristics.RuleHeuristic)


def test_a_baseline_is_its_record_s_play_and_a_record_is_a_learner_or_a_baseline(monkeypatch):
    # A renamed copy of each baseline plays as the original, bit for bit (the teams key on the record's play).
    for name in algorithms.BASELINES:
        copy = f"{name}_copy"
        monkeypatch.setitem(algorithms.BY_NAME, copy, dataclasses.replace(algorithms.BY_NAME[name], name=copy))
        monkeypatch.setattr(protocol, "BASELINES", (*algorithms.BASELINES, copy))
        ours, theirs = (protocol.run_baseline(n, TINY, [0, 1], [3, 3]) for n in (copy, name))
        assert np.array_equal(ours.outcome, theirs.outcome) and np.array_equal(ours.ticks, theirs.ticks), name
    with pytest.raises(ValueError, match="algorithm x: a learner has a heuristic, a baseline a play"):
        algorithms.Algorithm("x", "X", "x", "red", None)
    with pytest.raises(ValueError, match="algorithm y: a learner has a heuristic, a baseline a play"):
        algorithms.Algorithm("y", "Y", "y", "red", heuristics.RULE, plays=heuristics.RULE)


def test_each_record_gives_the_provider_of_its_kind_and_the_engine_decides_by_that_kind():
    tracker_algorithms = [a for a in algorithms.REGISTRY if a.learns and a.needs_cases]
    assert tracker_algorithms, "a case-based learner is registered"
    retriever = Retriever(load_case_base())
    for spec in algorithms.REGISTRY:
        if not spec.learns:
            with pytest.raises(ValueError, match=f"{spec.name} does not learn"):
                spec.provider()
            continue
        team = teams.make_team(spec.name, 0, [0], retriever=retriever if spec.needs_cases else None)
        assert team.heuristic.kind == spec.heuristic
        assert (team.tracker is not None) == spec.needs_cases
        assert all(learner.tables.rule.tolist() == [spec.rule] for learner in team.learners)  # its update rule
        if spec.in_graph:  # the learner node's
            assert RobotAgent(spec.name, 0, LearnerConfig(), 1, 0).learner.tables.rule.tolist() == [spec.rule]


def test_the_lambda_learners_are_the_paper_s_three_with_traces_and_an_unknown_rule_is_refused():
    for rule, names in (("watkins_q_lambda", ("q_lambda", "haq_lambda", "cbhaq_lambda")),
                        ("sarsa_lambda", ("sarsa_lambda", "hasarsa_lambda", "cbhasarsa_lambda"))):  # fmt: skip
        assert [algorithms.BY_NAME[n].update for n in names] == [rule] * 3
        assert [algorithms.BY_NAME[n].heuristic for n in names] == [algorithms.BY_NAME[n].heuristic for n in ("q", "haql", "cbhaql")]
        assert all(algorithms.BY_NAME[n].cases == algorithms.BY_NAME[m].cases for n, m in zip(names, ("q", "haql", "cbhaql")))
    with pytest.raises(ValueError, match=r"algorithm x: update = 'td' is not one of q_learning, watkins_q_lambda, sarsa_lambda"):
        algorithms.Algorithm("x", "X", "x", "red", heuristics.NONE, update="td")


def test_the_graph_accepts_its_algorithms_and_names_what_is_allowed_otherwise():
    settings_field = {f.name: f for f in dataclasses.fields(LearnerNodeSettings)}["algorithm"]
    assert settings_field.metadata["choices"] == algorithms.GRAPH
    lambdas = {"q_lambda", "haq_lambda", "cbhaq_lambda", "sarsa_lambda", "hasarsa_lambda", "cbhasarsa_lambda"}
    assert set(algorithms.GRAPH) == {"q", "haql", "cbhaql", "cbr"} | lambdas
    assert set(algorithms.GRAPH_CASES) == {"cbhaql", "cbhaq_lambda", "cbhasarsa_lambda", "cbr"}
    agent = RobotAgent("cbr", 0, LearnerConfig(), 1, 0)
    assert agent.learner is None and agent.needs_cases
    assert RobotAgent("haql", 1, LearnerConfig(), 1, 0).learner is not None
    with pytest.raises(ValueError, match=r"algorithm 'cbhaql_wrong' is not one of q, haql, cbhaql, q_lambda, haq_lambda, "
                                         r"cbhaq_lambda, sarsa_lambda, hasarsa_lambda, cbhasarsa_lambda, cbr$"):  # fmt: skip
        RobotAgent("cbhaql_wrong", 0, LearnerConfig(), 1, 0)
    with pytest.raises(ValueError, match=r"algorithm 'sarsa' is not one of q, haql, cbhaql, cbhaql_wrong, q_lambda, .*, cbr, "
                                         r"random, rule$"):  # fmt: skip
        teams.make_team("sarsa", 0, [0])


def test_a_job_reads_one_case_base_and_a_job_of_two_is_refused():
    assert protocol.job_case_file(TINY, ["cbhaql"]) is None
    assert protocol.job_case_file(TINY, ["cbhaql_wrong"]) == protocol.wrong_case_file(TINY)
    with pytest.raises(ValueError, match="different case bases"):
        protocol.job_case_file(TINY, ["cbhaql", "cbhaql_wrong"])
