"""tools/diagnose.py, the probes behind README's explanations of two misses: they play the game as the code does."""

from __future__ import annotations

import pathlib
import sys

import numpy as np
import pytest

from cbharl_agents import teams
from cbharl_sim.config import FIELD, SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import RULE_KICK_DISTANCE, Action

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tools"))
import diagnose  # noqa: E402

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("kick_distance, shoots", [(RULE_KICK_DISTANCE, False), (2.1, True)])
def test_the_rule_range_probe_moves_only_where_the_holder_shoots(kick_distance, shoots):
    """rule-range's team is the rule alone with another shooting distance: a holder 2 m from the goal shoots
    only with the longer one; its teammate supports it, as in the rule."""
    obs = SoccerBatch(SimConfig(), 3, [0]).s
    obs.ball[0] = [FIELD.half_length - 2.0, 0.0]
    obs.holder[0] = 0
    actions = teams.RuleTeam(kick_distance=kick_distance).act(obs, np.ones((1, 2), dtype=bool))
    assert actions[0, 0] == (Action.KICK_TO_GOAL if shoots else Action.DRIBBLE_TO_GOAL)
    assert actions[0, 1] == Action.SUPPORT


def test_recording_the_holders_values_does_not_change_the_play():
    def team():
        return teams.make_team("q", 5, range(4))

    bare = teams.play(SoccerBatch(SimConfig(), 5, range(4)), team(), 5)
    recorder = diagnose.HolderRecorder(team())
    recorded = teams.play(SoccerBatch(SimConfig(), 5, range(4)), recorder, 5)
    assert np.array_equal(bare, recorded)
    assert recorder.rows and all(q_other >= q_kick or greedy for _, _, greedy, q_kick, q_other, _ in recorder.rows)
