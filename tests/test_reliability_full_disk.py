"""A full disk under a run: the learners log each failed save and keep their last whole checkpoint; a final one
that is not saved fails the run (exit 1) in one line naming every learner it cost; run.json says what was lost."""

from __future__ import annotations

import json
import re
import subprocess

import pytest
from conftest import other_domain
from rosprobe import program_lines

from cbharl_agents import checkpoint
from cbharl_agents.learner import LearnerConfig

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


@pytest.fixture
def small_disk(tmp_path):
    """A tmpfs (root) of 3 checkpoints: room for both robots' first ones and the run's other files, not for a
    save beside them (the temporary file of an atomic save needs a third)."""
    from cbharl_agents.agent import RobotAgent

    learner = RobotAgent("q", 0, LearnerConfig(), 0, 0).learner
    size = len(checkpoint.checkpoint_bytes(learner, algorithm="q", seed=0, session=0, config=LearnerConfig(), trials=0))
    where = tmp_path / "disk"
    where.mkdir()
    pages = -(-3 * size // 4096)
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={pages * 4096}", "tmpfs", str(where)], check=True)
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=True)


def test_a_full_disk_is_said_in_one_line_each_and_run_json_says_what_was_lost(launch, small_disk):
    out = small_disk / "run"
    run = launch(out, "--algorithm", "q", "--trials", "10", "--checkpoint-every", "1", "--quiet", dom=other_domain(17))
    assert run.wait() == 1, run.output
    failure = program_lines(run.output)[-1]  # without Fast DDS's own log lines (eProsima/Fast-DDS#6117)
    assert re.match(r"cbharl-launch: learner_attacker\d's final checkpoint is not saved: .*; its log ends with: .*cannot save "
                    r"checkpoint .*attacker\d.ckpt after 10 trials \(No space left on device\); the last whole one stays", failure), run.output  # fmt: skip
    # Issue 22: the full disk costs both learners their final checkpoints, and the line named only the first.
    assert all(f"learner_attacker{r}'s final checkpoint is not saved" in failure for r in (1, 2)), failure
    logs = "".join(log.read_text() for log in (out / "logs").glob("*.log"))
    assert "Traceback" not in logs and "Traceback" not in run.output
    report = json.loads((out / "run.json").read_text())
    assert report["failed"] == failure.removeprefix("cbharl-launch: ")
    assert report["trials_played"] == 10
