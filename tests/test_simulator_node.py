"""The simulator node as its own process: rates, clock, commands, services, parameters, lockstep."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest
from cbharl_msgs.msg import FieldState, RobotCommand, TrialResult
from cbharl_msgs.srv import ResetTrial
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray
from rosprobe import Probe, diagnostic_values, simulator_argv
from std_srvs.srv import Trigger

from cbharl_sim.config import SimConfig, SimulatorSettings
from cbharl_framework.ros import graph
from cbharl_sim.scripted import scripted_actions
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import ACTION_NONE, ROBOT_NAMES, Action

pytestmark = pytest.mark.graph

COMMAND_TIMEOUT = SimulatorSettings().command_timeout  # the simulator's default


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def test_realtime_rate_clock_bad_commands_silent_robots_and_late_ticks(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=20.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    clocks = probe.record(Clock, graph.CLOCK, graph.CLOCK_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    probe.spin_until(lambda: len(states) >= 5, 60, "the first field states")
    states.clear()
    probe.spin_until(lambda: len(states) >= 60 and len(clocks) >= 10, 60, "60 field states and 10 clock samples")
    times = [t for t, _ in states]
    rate = (len(times) - 1) / (times[-1] - times[0])
    # Paced by the wall clock at about 20 Hz (bounds for a loaded machine: the pace is measured by tools/soak.py).
    assert 10.0 < rate < 30.0, rate
    # The states (reliable: every one arrives) advance the simulated time by one dt per physics tick (a trial's
    # start state repeats the time)...
    stamps = [seconds(m.header.stamp) for _, m in states]
    assert set(np.round(np.diff(stamps), 9)) <= {0.0, 0.05}
    # ... and /clock announces those times: best effort, so a sample may be lost, but never one off the tick grid,
    # out of order, or a time no state had.
    ticks = np.array([seconds(m.clock) for _, m in clocks]) / 0.05
    assert np.allclose(ticks, np.round(ticks), rtol=0.0, atol=1e-6) and (np.diff(ticks) >= 0).all()
    stamped = {round(stamp, 9) for stamp in stamps}
    announced = {round(seconds(m.clock), 9) for _, m in clocks} & set(np.round(np.arange(min(stamps), max(stamps) + 0.01, 0.05), 9))
    assert announced and announced <= stamped, sorted(announced - stamped)[:5]

    # Malformed and stale commands: rejected, counted, and the state keeps coming.
    bad_pub = probe.node.create_publisher(RobotCommand, f"/{ROBOT_NAMES[0]}/{graph.COMMAND}", graph.COMMAND_QOS)
    probe.spin_until(bad_pub.get_subscription_count, 60, "the simulator's command subscription")
    for command in (
        RobotCommand(robot_id=1, action=0, trial=0, step=0),  # wrong robot for the topic
        RobotCommand(robot_id=0, action=200, trial=0, step=0),  # no such action
        RobotCommand(robot_id=0, action=1, trial=999, step=0),  # stale trial
    ):
        bad_pub.publish(command)
    states.clear()
    probe.spin_until(
        lambda: any(kv.key == "rejected_total" and int(kv.value) >= 3 for _, d in diagnostics for kv in d.status[0].values),
        60,
        "the rejections on /diagnostics",
    )
    counts = diagnostic_values(diagnostics[-1][1], "commands")
    assert counts["rejected_robot_id"] == "1" and counts["rejected_action"] == "1" and counts["rejected_stale"] == "1"
    assert counts["commands_received"] == "3" and counts["commands_accepted"] == "0"
    probe.spin_until(lambda: len(states) >= 5, 60, "states after the rejections")  # still publishing
    # Nobody commands the attackers: they stand, and after the command timeout the simulator says so.
    status = diagnostics[-1][1].status[0]
    assert float(counts["waiting_attacker1"]) > COMMAND_TIMEOUT and float(counts["waiting_attacker2"]) > COMMAND_TIMEOUT
    assert status.level == DiagnosticStatus.WARN and "no command from attacker1" in status.message
    assert all(m.robots[0].must_decide and m.robots[0].action == ACTION_NONE for _, m in states)

    # A stopped process misses ticks: counted as late (more than LATE_TICK_FACTOR periods after the previous one).
    def timing() -> dict:
        return diagnostic_values(diagnostics[-1][1], "tick timing")

    late_before = int(timing()["late_ticks"])  # (the first ticks, loading the compiled kernel, can be late too)
    os.kill(sim.pid, signal.SIGSTOP)
    time.sleep(0.4)
    os.kill(sim.pid, signal.SIGCONT)
    probe.spin_until(lambda: int(timing()["late_ticks"]) > late_before, 60, "the late tick on /diagnostics")
    assert float(timing()["longest_tick_interval"]) >= 0.4 and float(timing()["period"]) == pytest.approx(0.05)
    assert 2 * int(timing()["late_ticks"]) < int(timing()["tick_intervals"])  # not every tick was late
    # The last minute's percentiles hold the stop too (its interval is the window's longest).
    recent = {key: float(timing()[f"recent_{key}"]) for key in ("interval_p50", "interval_p99", "interval_max", "jitter_p99")}
    assert recent["interval_max"] >= 0.4 and 0 < recent["interval_p50"] <= recent["interval_p99"] <= recent["interval_max"]
    assert 0 <= recent["jitter_p99"] <= recent["interval_max"]


def test_reset_pause_resume_and_parameters(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
    probe.spin_until(lambda: len(states) >= 3, 60, "the first field states")
    trial = states[-1][1].trial
    answer = probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=42), timeout=60)
    assert answer.success
    probe.spin_until(lambda: states[-1][1].trial == trial + 1, 60, "the new trial")
    first = next(m for _, m in states if m.trial == trial + 1)
    assert first.step == 0 and all(r.must_decide for r in first.robots[:2])
    # Issue 22: the trial the reset cut short ends as any trial does, without an outcome: its terminal state, its result.
    ends = [m for _, m in states if m.trial == trial and m.done]
    assert len(ends) == 1 and ends[0].outcome == FieldState.OUTCOME_NONE and ends[0].step > 0, ends
    probe.spin_until(lambda: any(m.trial == trial for _, m in results), 60, "the cut-short trial's result")
    cut = next(m for _, m in results if m.trial == trial)
    assert cut.outcome == FieldState.OUTCOME_NONE and cut.steps == ends[0].step
    # The same seed gives the same start again.
    probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=42), timeout=60)
    probe.spin_until(lambda: states[-1][1].trial == trial + 2, 60, "the second new trial")
    second = next(m for _, m in states if m.trial == trial + 2)
    assert [r.position for r in second.robots] == [r.position for r in first.robots]

    assert probe.call(Trigger, "/simulator/pause", Trigger.Request(), timeout=60).success
    probe.spin_for(1.0)  # states published before the pause, still on their way
    states.clear()
    probe.spin_for(1.0)
    assert not states
    assert probe.call(Trigger, "/simulator/resume", Trigger.Request(), timeout=60).success
    probe.spin_until(lambda: len(states) >= 5, 60, "states after resume")

    bad = probe.set_parameter("/simulator", "kick_angle_noise", -1.0)
    assert not bad.successful and "kick_angle_noise" in bad.reason and "-1.0" in bad.reason and "0.0" in bad.reason
    read_only = probe.set_parameter("/simulator", "dt", 0.01)
    assert not read_only.successful
    good = probe.set_parameter("/simulator", "rate_hz", 10.0)
    assert good.successful
    probe.spin_for(0.5)
    states.clear()
    probe.spin_until(lambda: len(states) >= 20, 60, "20 states at the new rate")
    times = [t for t, _ in states]
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert 5.0 < rate < 20.0, rate  # now 10 Hz, not 50 (bounds for a loaded machine)
    assert sim.poll() is None


def test_in_realtime_a_command_refused_as_unavailable_makes_the_robot_decide_again(spawn, probe):
    # A learner decides on a state the realtime game has left by the time its command lands; refused, the robot
    # must ask for a new decision, or its learner (which answered that decision) would leave it standing.
    spawn(*simulator_argv("mode:=realtime", "rate_hz:=20.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    pub = probe.node.create_publisher(RobotCommand, f"/{ROBOT_NAMES[0]}/{graph.COMMAND}", graph.COMMAND_QOS)
    probe.spin_until(lambda: states and states[-1][1].step >= 5 and pub.get_subscription_count(), 60, "ticks past step 0")
    seen = states[-1][1]
    assert seen.robots[0].must_decide and seen.robots[0].decision_step == 0  # nobody commanded it since the start
    # Nobody holds the ball: a kick is not available to attacker1.
    pub.publish(RobotCommand(robot_id=0, action=int(Action.KICK_TO_GOAL), trial=seen.trial, step=seen.step))
    probe.spin_until(lambda: any(m.robots[0].decision_step > 0 for _, m in states), 60, "attacker1's new decision")
    again = next(m for _, m in states if m.robots[0].decision_step > 0)
    assert again.trial == seen.trial and again.robots[0].must_decide and again.robots[0].decision_step >= seen.step
    probe.spin_until(lambda: diagnostics and diagnostic_values(diagnostics[-1][1], "commands")["commands_received"] == "1", 60,
                     "the command on /diagnostics")  # fmt: skip
    assert diagnostic_values(diagnostics[-1][1], "commands")["rejected_unavailable"] == "1"


def test_lockstep_ignores_a_repeated_command_and_rejects_a_different_second_one(spawn, probe):
    spawn(*simulator_argv("mode:=lockstep", "republish_period:=0.2"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    pub = probe.node.create_publisher(RobotCommand, f"/{ROBOT_NAMES[0]}/{graph.COMMAND}", graph.COMMAND_QOS)
    probe.spin_until(lambda: states and pub.get_subscription_count(), 20, "the pending first state")
    first = states[-1][1]
    # attacker2 never answers, so the simulator keeps waiting with attacker1's command pending.
    # A kick while nobody holds the ball is not available: refused with its reason, and the robot still decides.
    for action in (Action.KICK_TO_GOAL, Action.GET_BALL, Action.GET_BALL, Action.SUPPORT):
        pub.publish(RobotCommand(robot_id=0, action=int(action), trial=first.trial, step=first.step))
    probe.spin_until(lambda: diagnostics and diagnostic_values(diagnostics[-1][1], "commands")["commands_received"] == "4", 60,
                     "the four commands on /diagnostics")  # fmt: skip
    counts = diagnostic_values(diagnostics[-1][1], "commands")
    assert (counts["commands_accepted"], counts["commands_repeated"], counts["rejected_duplicate"]) == ("1", "1", "1")
    assert counts["rejected_unavailable"] == "1"
    assert states[-1][1].step == first.step


def play_in_process(seed: int, trials: int) -> list[tuple]:
    """The decision states of ``trials`` scripted trials on the core alone."""
    batch = SoccerBatch(SimConfig(), seed, [0])
    seen = []
    for _ in range(trials):
        batch.reset()
        s = batch.s
        while True:
            if s.must_decide[0].any() or s.done[0]:
                seen.append((int(s.trial[0]), int(s.step[0]), s.pos[0].tolist(), s.ball[0].tolist(), int(s.outcome[0])))
            if s.done[0]:
                break
            batch.step(np.where(s.must_decide, scripted_actions(s.ball, s.holder, s.attack_direction), -1))
    return seen


def test_lockstep_equals_the_core_and_late_joiners_get_the_pending_state(spawn, probe):
    spawn(*simulator_argv("mode:=lockstep", "seed:=3", "max_trials:=3", "republish_period:=0.2"))
    probe.spin_for(1.5)  # the simulator waits for the first commands: join late
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    results = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
    probe.spin_until(lambda: states, 60, "the pending state, published again")
    assert states[0][1].step == 0 and states[0][1].trial == 0

    pubs = [
        probe.node.create_publisher(RobotCommand, f"/{name}/{graph.COMMAND}", graph.COMMAND_QOS) for name in ROBOT_NAMES[:2]
    ]
    probe.spin_until(lambda: all(pub.get_subscription_count() for pub in pubs), 60, "the simulator's command subscriptions")
    answered = set()
    seen = []

    def answer(msg: FieldState) -> None:
        key = (msg.trial, msg.step)
        if key in {(t, s) for t, s, *_ in seen}:
            return  # a re-published state
        seen.append((msg.trial, msg.step, [[r.position.x, r.position.y] for r in msg.robots], [msg.ball.x, msg.ball.y], msg.outcome))
        ball = np.array([[msg.ball.x, msg.ball.y]])
        actions = scripted_actions(ball, np.array([msg.ball_holder]), np.array([msg.attack_direction]))[0]
        for r in (0, 1):
            decision = (msg.trial, r, msg.robots[r].decision_step)
            if msg.robots[r].must_decide and decision not in answered:
                answered.add(decision)
                pubs[r].publish(RobotCommand(robot_id=r, action=int(actions[r]), trial=msg.trial, step=msg.step))

    probe.node.create_subscription(FieldState, graph.FIELD_STATE, answer, graph.FIELD_STATE_QOS)
    markers = probe.record(MarkerArray, graph.FIELD_MARKERS, graph.MARKERS_QOS)
    probe.spin_until(lambda: len(results) >= 3 and seen[-1][:2] == (2, results[-1][1].steps), 60, "three trials")
    probe.spin_until(lambda: markers, 60, "the field markers")
    assert seen == play_in_process(3, 3)
    assert [m.trial for _, m in results] == [0, 1, 2]
    # A subscription that matches after the trials were played (the launcher's, after a simulator's respawn that
    # played on at once) still gets their results.
    late = probe.record(TrialResult, graph.TRIAL_RESULT, graph.TRIAL_RESULT_QOS)
    probe.spin_until(lambda: len(late) >= 3, 60, "the results, for a subscription made after them")
    assert [m.trial for _, m in late] == [0, 1, 2]
    namespaces = {m.ns for m in markers[-1][1].markers}
    assert namespaces == {"field_lines", "goals", "home_regions", "robots", "labels", "ball"}
    assert all(m.header.frame_id == "field" for m in markers[-1][1].markers)
