"""tools/diagnose.py, the probes behind README's explanations of two misses: they play the game as the code does."""

from __future__ import annotations

import dataclasses
import pathlib
import sys

import numpy as np
import pytest

from cbharl_agents import teams
from cbharl_sim.config import SimConfig
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import RULE_KICK_DISTANCE

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tools"))
import diagnose  # noqa: E402

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("defender_on_field", [True, False])
def test_the_rule_range_probe_at_the_rules_distance_is_the_rule(defender_on_field):
    config = dataclasses.replace(SimConfig(), defender_on_field=defender_on_field)
    probe = teams.play(SoccerBatch(config, 3, range(8)), diagnose.ShootingDistanceRule(RULE_KICK_DISTANCE), 4)
    rule = teams.play(SoccerBatch(config, 3, range(8)), teams.RuleTeam(), 4)
    assert np.array_equal(probe, rule)


def test_recording_the_holders_values_does_not_change_the_play():
    def team():
        return teams.make_team("q", 5, range(4))

    bare = teams.play(SoccerBatch(SimConfig(), 5, range(4)), team(), 5)
    recorder = diagnose.HolderRecorder(team())
    recorded = teams.play(SoccerBatch(SimConfig(), 5, range(4)), recorder, 5)
    assert np.array_equal(bare, recorded)
    assert recorder.rows and all(q_other >= q_kick or greedy for _, _, greedy, q_kick, q_other, _ in recorder.rows)
