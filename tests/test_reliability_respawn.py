"""A learner killed under ``--respawn``: it resumes from its checkpoint with the config changed at runtime, or, without
a checkpoint, the launcher says it lost its learning; every row of trials.csv is complete or says why not."""

from __future__ import annotations

import json
import os
import re
import signal

import pytest
from cbharl_msgs.msg import TrialResult
from conftest import LAUNCH_TIMEOUT, other_domain
from launched import STATS_COLUMNS
from rosprobe import Probe

from cbharl_agents import checkpoint
from cbharl_agents.learner import LearnerConfig
from cbharl_framework.ros import graph

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

RESPAWN_TRIALS = 20  # the respawn run: alpha changed after 5 trials, a learner killed after 10


def complete_or_explained(row: dict) -> bool:
    """Every learner-statistics cell filled, or the row's notes say whose are missing and why."""
    for robot in ("attacker1", "attacker2"):
        empty = [name for name in STATS_COLUMNS if name.endswith(robot) and row[name] == ""]
        if empty and f"no statistics from {robot}: " not in row["notes"]:
            return False
    return True


def test_a_respawned_learner_resumes_with_the_config_changed_at_runtime_and_no_row_is_left_unexplained(launch, tmp_path):
    """--respawn alone (no --checkpoint-every): checkpoints every trial; alpha set at runtime survives the respawn."""
    out, dom = tmp_path / "respawn", other_domain(12)
    probe = Probe("respawn_respawn", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        run = launch(out, "--algorithm", "q", "--trials", str(RESPAWN_TRIALS), "--respawn", dom=dom)
        probe.spin_until(lambda: len(results) >= 5, LAUNCH_TIMEOUT, "5 trials")
        assert probe.set_parameter("/attacker1/learner", "alpha", 0.3).successful
        probe.spin_until(lambda: len(results) >= 10, LAUNCH_TIMEOUT, "10 trials")
        victim = run.pids()["learner_attacker1"][-1]
        os.kill(victim, signal.SIGKILL)
        assert run.wait() == 0, run.output
    finally:
        probe.close()
    assert re.search(rf"learner_attacker1 \(pid {victim}\) exited with code -9; it resumes from its checkpoint after \d+ trials",
                     run.output), run.output  # fmt: skip
    for robot, alpha in ((0, 0.3), (1, LearnerConfig().alpha)):
        final = checkpoint.load(out / "checkpoints" / f"attacker{robot + 1}.ckpt", algorithm="q", seed=4, session=0, robot=robot)
        assert final.config.alpha == alpha
        # A trial that ended between the learner's last save and its death is not in its table: then the launcher says so.
        assert final.trials == RESPAWN_TRIALS or (robot == 0 and final.trials == RESPAWN_TRIALS - 1 and f"learner_attacker1's table holds "
                                      f"{RESPAWN_TRIALS - 1} of the {RESPAWN_TRIALS} trials played" in run.output), (robot, final.trials, run.output)  # fmt: skip
    rows = run.rows()
    assert len(rows) == RESPAWN_TRIALS and all(complete_or_explained(row) for row in rows), [r for r in rows if not complete_or_explained(r)]
    assert json.loads((out / "run.json").read_text())["nodes"]["learner_attacker1"]["resumes"][0]["resumed_from"] >= 9


def test_a_learner_respawned_without_a_checkpoint_is_said_to_have_lost_its_learning(launch, tmp_path):
    out, dom = tmp_path / "fresh", other_domain(13)
    probe = Probe("respawn_fresh", dom)
    try:
        results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
        run = launch(out, "--algorithm", "q", "--trials", "18", "--respawn", "--checkpoint-every", "0", dom=dom)
        probe.spin_until(lambda: len(results) >= 8, LAUNCH_TIMEOUT, "8 trials")
        os.kill(run.pids()["learner_attacker1"][-1], signal.SIGKILL)
        assert run.wait() == 0, run.output
    finally:
        probe.close()
    said = re.findall(r"learner_attacker1 is respawned WITHOUT its learning: no checkpoint was saved yet \(attacker1.ckpt; "
                      r"--checkpoint-every 0\); it starts from a fresh table, losing the (\d+) trials it had learned", run.output)  # fmt: skip
    assert len(said) == 2 and int(said[0]) >= 7, run.output  # at the respawn and again at the end
    warnings = json.loads((out / "run.json").read_text())["warnings"]
    assert len(warnings) == 2 and re.match(r"learner_attacker1's table holds \d+ of the 18 trials played", warnings[1]), warnings
