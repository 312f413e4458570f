"""The stall watch's verdicts from heartbeats alone (pure: no graph), in the two cases a loaded machine showed:
a learner whose restart did not end the simulator's wait blames the simulator, and what a killed node sent before
it ended does not end its start-up time."""

from __future__ import annotations

import pytest

from cbharl_bringup.stall import StallWatch

pytestmark = pytest.mark.unit

STALL_TIME = 6.0  # [s]
LEARNERS = {0: "learner_attacker1", 1: "learner_attacker2"}  # robot -> its learner


def test_a_learner_whose_restart_did_not_end_the_simulators_wait_for_it_blames_the_simulator():
    """Seen (in CI; here once in 23 runs): a simulator respawned after a SIGSTOP logged a Fast DDS shared-memory error at its
    start and then never received attacker1's commands, though attacker1 received its states; the watch blamed
    learner_attacker1 five times, each new learner unheard as the last, and the run failed. A wait that outlives a
    restart of the learner blames the other end, the simulator."""
    nodes = ["simulator", "learner_attacker1", "learner_attacker2"]
    watch = StallWatch(STALL_TIME, 0.0, nodes, LEARNERS)
    waiting_since = 0.0  # the simulator waits for attacker1's command from t = 0 on, and never ticks

    def heartbeats(start: int, end: int, unheard: str = "") -> None:
        for t in range(start, end):
            for node in nodes:
                if node != unheard:
                    watch.heard(node, t)
            watch.simulator_said(500, False, {0: t - waiting_since, 1: 0.0}, t)

    heartbeats(0, 7)
    assert watch.verdict(6.0) is None
    stall = watch.verdict(7.0)
    assert stall.node == "learner_attacker1" and stall.report.endswith("attacker1's command: learner_attacker1 sends none"), stall
    watch.restarted("learner_attacker1", 7.0, 60.0)
    heartbeats(7, 12, unheard="learner_attacker1")  # the new learner loads its kernels: unheard, and no verdict
    assert all(watch.verdict(t) is None for t in range(7, 12))
    heartbeats(12, 19)  # heard from t = 12: it has stall_time to be answered
    assert watch.verdict(18.0) is None
    stall = watch.verdict(19.0)
    assert stall.node == "simulator", stall
    assert stall.report == ("the graph is stalled (--stall-time 6 s, not paused): no progress for 7 s: the simulator has waited "
                            "18 s for attacker1's command, since before learner_attacker1 was restarted 12 s ago: the "
                            "simulator does not receive its commands")  # fmt: skip
    # A new simulator waits anew: a wait for attacker1 that began after the learner's restart blames the learner again.
    watch.restarted("simulator", 19.0, 60.0)
    waiting_since = 22.0
    heartbeats(22, 29)
    stall = watch.verdict(29.0)
    assert stall.node == "learner_attacker1", stall


def test_what_a_killed_node_sent_before_it_ended_does_not_end_its_start_up_time():
    """Seen on a loaded machine: a learner SIGKILLed for a stall took seconds to end, its last heartbeat ended the grace
    of its restart, and it was reported quiet and killed a second time before its respawn."""
    nodes = ["simulator", "learner_attacker1", "learner_attacker2"]
    watch = StallWatch(STALL_TIME, 0.0, nodes, LEARNERS)
    watch.killed("learner_attacker2", 0.0, 60.0)
    watch.heard("learner_attacker2", 1.0)  # a heartbeat it sent before it ended, read late
    for t in range(1, 12):
        for node in ("simulator", "learner_attacker1"):
            watch.heard(node, t)
        watch.simulator_said(t, False, {0: 0.0, 1: 0.0}, t)
        assert watch.verdict(t) is None, (t, watch.verdict(t))
    watch.restarted("learner_attacker2", 12.0, 60.0)  # respawned: its new process has its start-up time
    assert watch.verdict(30.0) is None
    watch.heard("learner_attacker2", 31.0)  # the new process is heard: its start-up is over, it is watched again
    watch.heard("simulator", 38.0), watch.heard("learner_attacker1", 38.0)
    watch.simulator_said(38, False, {0: 0.0, 1: 0.0}, 38.0)
    stall = watch.verdict(38.0)
    assert stall is not None and stall.node == "learner_attacker2" and "went quiet" in stall.report, stall
