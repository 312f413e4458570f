"""Every trial is a row of trials.csv with its learners' statistics: the first trials too (statistics sent before a
subscription matched still reach it), and a trial cut short by a reset, with its cause."""

from __future__ import annotations

import os
import time

import pytest
from cbharl_msgs.msg import LearningStats
from cbharl_msgs.srv import ResetTrial
from conftest import other_domain
from launched import STATS_COLUMNS
from rosprobe import Probe, spin_all

from cbharl_agents import checkpoint
from cbharl_framework.ros import graph

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def test_the_first_trials_have_their_learner_statistics(launch, tmp_path):
    run = launch(tmp_path / "q", "--algorithm", "q", "--trials", "15", dom=other_domain(11))
    assert run.wait() == 0, run.output
    rows = run.rows()
    assert len(rows) == 15
    assert all(row[name] != "" for row in rows for name in STATS_COLUMNS), [row["trial"] for row in rows if "" in row.values()]


def test_learning_statistics_sent_before_a_subscription_matched_still_reach_it():
    """The launcher's subscription may match a learner's publisher after its first statistics went out."""
    sender, late = Probe("trial_rows_stats_sender"), None
    try:
        publisher = sender.node.create_publisher(LearningStats, "/trial_rows/learning_stats", graph.LEARNING_STATS_QOS)
        for trial in range(3):
            publisher.publish(LearningStats(trial=trial))
        late = Probe("trial_rows_stats_late")
        received = late.record(LearningStats, "/trial_rows/learning_stats", graph.LEARNING_STATS_QOS)
        spin_all([sender, late], 0.0)
        deadline = 30.0
        while len(received) < 3 and deadline > 0:
            spin_all([sender, late], 0.1)
            deadline -= 0.1
        assert [m.trial for _, m in received] == [0, 1, 2]
    finally:
        for probe_ in (sender, late):
            if probe_ is not None:
                probe_.close()


def test_a_trial_cut_short_by_a_reset_is_a_row_of_trials_csv_with_its_cause_and_no_learner_warns(launch, tmp_path):
    """It was dropped from trials.csv (the summary counted fewer trials) and the learners warned "the simulator restarted?"."""
    out = tmp_path / "out"
    trials = 150
    run = launch(out, "--algorithm", "q", "--trials", str(trials), "--checkpoint-every", "1", dom=int(os.environ["ROS_DOMAIN_ID"]))
    run.wait_until((out / "checkpoints" / "attacker1.ckpt").exists, 180)
    probe = Probe("trial_rows_reset")
    try:
        for _ in range(3):
            assert probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(), timeout=60).success
            time.sleep(0.05)
    finally:
        probe.close()
    assert run.wait() == 0, run.output
    rows = run.rows()
    cut = [row for row in rows if row["outcome"] == "reset"]
    assert len(rows) == trials and cut, [row["outcome"] for row in rows]
    assert all(row["notes"].startswith(f"cut short by a reset (/simulator/reset_trial) after {row['steps']} steps") for row in cut)
    logs = {r: (out / "logs" / f"learner_attacker{r}.log").read_text() for r in (1, 2)}
    for r, log in logs.items():
        assert "restarted?" not in log and "ended unseen" not in log, log[-2000:]
        assert "was cut short by a reset of the simulator" in log
        saved = checkpoint.load(out / "checkpoints" / f"attacker{r}.ckpt", algorithm="q", seed=4, session=0, robot=r - 1)
        assert saved.trials == trials - len(cut)  # a trial cut short is not learned
    assert "table holds" not in run.output, run.output
