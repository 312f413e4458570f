"""The algorithms, one :class:`Algorithm` record each: the only place an algorithm is described.

The teams (:func:`cbharl_agents.teams.make_team`), the experiment's protocol and
engine, the learner node (:class:`cbharl_agents.agent.RobotAgent`, its
``algorithm`` parameter) and the launcher read these records. The learners
differ by their heuristic provider (:mod:`cbharl_agents.heuristics`) and their
update rule (:data:`cbharl_agents.learner.UPDATE_RULES`), so a new learner is one
record naming both; a new provider is one class in that module.

Pure Python.
"""

from __future__ import annotations

import dataclasses

from cbharl_agents import heuristics, learner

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
    update: str = "q_learning"  # the learner's update rule, a name of learner.UPDATE_RULES (one-step Q, Q(lambda), SARSA(lambda))
    plays: int | None = None  # a baseline's play: the suggestion of this provider kind (heuristics.CASES, RULE), or NONE: random

    def __post_init__(self) -> None:
        if self.update not in learner.UPDATE_RULES:
            raise ValueError(f"algorithm {self.name}: update = {self.update!r} is not one of {', '.join(learner.UPDATE_RULES)}")
        if (self.plays is None) == (self.heuristic is None):
            raise ValueError(f"algorithm {self.name}: a learner has a heuristic, a baseline a play (plays), not both")

    @property
    def learns(self) -> bool:
        return self.heuristic is not None

    @property
    def needs_cases(self) -> bool:
        return self.cases is not None

    @property
    def rule(self) -> int:
        """The update rule as the learner's tables hold it (``learner.RULE_*``)."""
        return learner.UPDATE_RULES[self.update]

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
    # The paper's future work: its three learners with eligibility traces (learner.py: Watkins' Q(lambda), SARSA(lambda)).
    Algorithm("q_lambda", "Q(λ)", "Watkins' Q(lambda)", "tab:brown", heuristics.NONE, update="watkins_q_lambda"),
    Algorithm("haq_lambda", "HA-Q(λ)", "Watkins' Q(lambda) with the HAQL rule", "navy", heuristics.RULE,
              update="watkins_q_lambda"),  # fmt: skip
    Algorithm("cbhaq_lambda", "CB-HA-Q(λ)", "Watkins' Q(lambda) with case-based heuristics", "yellowgreen", heuristics.CASES,
              CASES_SHIPPED, update="watkins_q_lambda"),  # fmt: skip
    Algorithm("sarsa_lambda", "SARSA(λ)", "SARSA(lambda)", "tab:orange", heuristics.NONE, update="sarsa_lambda"),
    Algorithm("hasarsa_lambda", "HA-SARSA(λ)", "SARSA(lambda) with the HAQL rule", "tab:cyan", heuristics.RULE,
              update="sarsa_lambda"),  # fmt: skip
    Algorithm("cbhasarsa_lambda", "CB-HA-SARSA(λ)", "SARSA(lambda) with case-based heuristics", "darkgreen",
              heuristics.CASES, CASES_SHIPPED, update="sarsa_lambda"),  # fmt: skip
    Algorithm("cbr", "CBR", "cases alone (no learning)", "black", None, CASES_SHIPPED, plays=heuristics.CASES),
    Algorithm("random", "random policy", "a uniformly random available action", "tab:gray", None, in_graph=False,
              plays=heuristics.NONE),  # fmt: skip
    Algorithm("rule", "HAQL rule alone", "the HAQL rule's play, no learning", "tab:purple", None, in_graph=False,
              plays=heuristics.RULE),  # fmt: skip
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
#: The paper's three learners (one-step Q-learning without, with the rule's and with the shipped cases' heuristic).
PAPER_LEARNERS = tuple(a.name for a in REGISTRY if a.learns and a.update == "q_learning" and a.cases != CASES_WRONG)
#: The learners by update rule, each as (plain X, HA-X, CB-HA-X): the families of ``make extensions``.
FAMILIES = tuple(
    tuple(next(a.name for a in REGISTRY if a.update == rule and a.heuristic == kind and a.cases != CASES_WRONG)
          for kind in (heuristics.NONE, heuristics.RULE, heuristics.CASES))  # fmt: skip
    for rule in dict.fromkeys(a.update for a in REGISTRY if a.learns)
)
LABELS = {a.name: a.label for a in REGISTRY}


def get(name: str, among: tuple[str, ...] | None = None) -> Algorithm:
    """The record of ``name``; a ValueError naming it and what is allowed if it is not one of ``among`` (default: all)."""
    among = tuple(BY_NAME) if among is None else among
    if name not in among:
        raise ValueError(f"algorithm {name!r} is not one of {', '.join(among)}")
    return BY_NAME[name]
