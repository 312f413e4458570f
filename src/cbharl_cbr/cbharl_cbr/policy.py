"""The CBR-alone team, the paper's "CBR" row (Table 4): cases, and a scripted default.

Each deciding attacker plays the action its role's sequence in the team's
active case suggests (:class:`~cbharl_cbr.tracker.TeamCaseTracker`). When it has
none (no case applies, or its sequence is used up while the teammate's runs
on), it plays the scripted reference policy of :mod:`cbharl_sim.scripted`:
GET_BALL, SUPPORT while the teammate holds the ball, DRIBBLE_TO_GOAL with the
ball, KICK_TO_GOAL near the goal (the project's reference player, the one the
first ``make run`` shows).

Works on any batch of fields (the experiment engine's ``B`` fields in process,
or ``B = 1`` in a node). Pure Python + numpy.
"""

from __future__ import annotations

import numpy as np

from cbharl_cbr.tracker import NO_SUGGESTION, TeamCaseTracker
from cbharl_sim.scripted import scripted_actions


def cbr_actions(tracker: TeamCaseTracker, obs, deciding) -> np.ndarray:
    """The commands of the CBR team, ``(B, 2)``: an action id per deciding robot, ``-1`` for the others.

    ``deciding`` is the ``(B, 2)`` bool mask of the attackers that decide now
    (usually ``obs.must_decide``); robots of finished fields get no command, so
    the result can go straight to :meth:`cbharl_sim.soccer.SoccerBatch.step`.
    """
    deciding = np.asarray(deciding, dtype=bool) & ~np.asarray(obs.done, dtype=bool)[:, None]
    suggestion = tracker.suggest(obs, deciding)
    default = scripted_actions(np.asarray(obs.ball), np.asarray(obs.holder), np.asarray(obs.attack_direction))
    chosen = np.where(suggestion != NO_SUGGESTION, suggestion, default)
    return np.where(deciding, chosen, NO_SUGGESTION)
