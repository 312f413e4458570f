"""The algorithms, one :class:`Algorithm` record each: the only place an algorithm is described.

The teams (:func:`cbharl_agents.teams.make_team`), the experiment's protocol and
engine, the learner node (:class:`cbharl_agents.agent.RobotAgent`, its
``algorithm`` parameter) and the launcher read these records. The learners
differ only by their heuristic provider (:mod:`cbharl_agents.heuristics`), so a
new learner is one record naming its provider; a new provider is one class in
that module.

Pure Python.
"""

from __future__ import annotations

import dataclasses

from cbharl_agents import heuristics

#: Where an algorithm's cases come from: the shipped case base, or the shipped wrong one (the paper's
#: "wrong cases" experiment; a run may name another file for it).
CASES_SHIPPED, CASES_WRONG = "shipped", "wrong"


@dataclasses.dataclass(frozen=True)
class Algorithm:
    """One algorithm the project runs."""

    name: str  # on command lines, in parameters and in result files
    label: str  # in tables, figures and logs
    description: str  # what it is, in a few words (the learner node's parameter description)
    colour: str  # in figures (a matplotlib colour)
    heuristic: int | None  # the learner's heuristic provider (heuristics.NONE, RULE, CASES); None: it does not learn
    cases: str | None = None  # CASES_SHIPPED or CASES_WRONG: it asks a case base at every decision
    in_graph: bool = True  # a learner node (and cbharl-launch) can run it

    @property
    def learns(self) -> bool:
        return self.heuristic is not None

    @property
    def needs_cases(self) -> bool:
        return self.cases is not None

    def provider(self, tracker=None):
        """The learner's heuristic provider (``tracker``: the team's case tracker, for the case-based one)."""
        if self.heuristic is None:
            raise ValueError(f"{self.name} does not learn: it has no heuristic provider")
        return heuristics.provider(self.heuristic, tracker)


#: Every algorithm, in the order tables and figures list them (learners, then the baselines).
REGISTRY = (
    Algorithm("q", "Q-learning", "Q-learning", "tab:red", heuristics.NONE),
    Algorithm("haql", "HAQL", "the HAQL rule", "tab:blue", heuristics.RULE),
    Algorithm("cbhaql", "CB-HAQL", "case-based heuristics", "tab:green", heuristics.CASES, CASES_SHIPPED),
    Algorithm("cbhaql_wrong", "CB-HAQL wrong cases", "CB-HAQL on the wrong case base", "tab:olive", heuristics.CASES,
              CASES_WRONG, in_graph=False),  # fmt: skip  (the graph runs it as cbhaql with the wrong case file)
    Algorithm("cbr", "CBR", "cases alone (no learning)", "black", None, CASES_SHIPPED),
    Algorithm("random", "random policy", "a uniformly random available action", "tab:gray", None, in_graph=False),
    Algorithm("rule", "HAQL rule alone", "the HAQL rule's play, no learning", "tab:purple", None, in_graph=False),
)
BY_NAME = {a.name: a for a in REGISTRY}

#: What the learner node's ``algorithm`` parameter and cbharl-launch's ``--algorithm`` accept.
GRAPH = tuple(a.name for a in REGISTRY if a.in_graph)
#: The algorithms whose robots ask the retrieval service at every decision (the graph starts it for them).
GRAPH_CASES = tuple(a.name for a in REGISTRY if a.in_graph and a.needs_cases)
#: The graph's learners (their nodes keep Q-tables and checkpoints).
GRAPH_LEARNING = tuple(a.name for a in REGISTRY if a.in_graph and a.learns)
#: The experiment's learners and its baselines (played beside them, never trained).
LEARNING = tuple(a.name for a in REGISTRY if a.learns)
BASELINES = tuple(a.name for a in REGISTRY if not a.learns)
LABELS = {a.name: a.label for a in REGISTRY}


def get(name: str, among: tuple[str, ...] | None = None) -> Algorithm:
    """The record of ``name``; a ValueError naming it and what is allowed if it is not one of ``among`` (default: all)."""
    among = tuple(BY_NAME) if among is None else among
    if name not in among:
        raise ValueError(f"algorithm {name!r} is not one of {', '.join(among)}")
    return BY_NAME[name]
