"""``make extensions``: the nine learners by the paper's protocol, their table, tests, figure and files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cbharl_agents import extensions
from cbharl_agents.experiment import PRESETS

pytestmark = pytest.mark.unit


def test_the_small_preset_writes_the_table_the_acceleration_tests_and_the_figure(tmp_path, capsys):
    out = extensions.run_extensions("small", str(tmp_path))
    directory = tmp_path / "extensions-small"
    assert out["directory"] == directory
    families = [members for _, *members in extensions.FAMILIES]
    assert sorted(out["rows"]) == sorted([a for members in families for a in members] + list(extensions.ROW_BASELINES))
    text = (directory / "extensions.md").read_text()
    assert text.count("**HOLDS**") + text.count("**FAILS**") == 3 and "CB-HA-SARSA(λ)" in text
    record = json.loads((directory / "extensions.json").read_text())
    assert record["seed"] == PRESETS["small"].seed and record["git_commit"] and record["learner_config"]["trace_lambda"] == 0.9
    for (plain, ha, cb), test in zip(families, record["acceleration_tests"].values()):
        assert test["holds"] == (test[ha]["first_window_significant"] and test[plain]["first_window_significant"])
    assert (directory / "extensions_goal.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(tmp_path / "experiment-extensions-small" / "outcomes.npz") as arrays:
        assert {f"{a}_train_outcome" for members in families for a in members} <= set(arrays.files)
    assert "Wall time" in capsys.readouterr().out
