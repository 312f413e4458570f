"""The simulator node as its own process: rates, clock, commands, services, parameters, lockstep."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from cbharl_msgs.msg import FieldState, RobotCommand, TrialResult
from cbharl_msgs.srv import ResetTrial
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray
from rosprobe import Probe, simulator_argv
from std_srvs.srv import Trigger

from cbharl_sim.config import SimConfig
from cbharl_sim.ros import graph
from cbharl_sim.scripted import scripted_actions
from cbharl_sim.soccer import SoccerBatch
from cbharl_sim.vocabulary import ROBOT_NAMES


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()


def seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def test_realtime_rate_clock_and_bad_commands(spawn, probe):
    spawn(*simulator_argv("mode:=realtime", "rate_hz:=20.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    clocks = probe.record(Clock, graph.CLOCK, graph.CLOCK_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    probe.spin_until(lambda: len(states) >= 5, 20, "the first field states")
    states.clear()
    probe.spin_for(3.0)
    times = [t for t, _ in states]
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert rate == pytest.approx(20.0, rel=0.10)
    # /clock advances by one dt per physics tick (a trial's start state repeats the time).
    steps = np.round(np.diff([seconds(m.clock) for _, m in clocks]), 9)
    assert set(steps) <= {0.0, 0.05} and (steps == 0.05).mean() > 0.9

    # Malformed and stale commands: rejected, counted, and the state keeps coming.
    bad_pub = probe.node.create_publisher(RobotCommand, f"/{ROBOT_NAMES[0]}/{graph.COMMAND}", graph.COMMAND_QOS)
    probe.spin_for(0.5)
    for command in (
        RobotCommand(robot_id=1, action=0, trial=0, step=0),  # wrong robot for the topic
        RobotCommand(robot_id=0, action=200, trial=0, step=0),  # no such action
        RobotCommand(robot_id=0, action=1, trial=999, step=0),  # stale trial
    ):
        bad_pub.publish(command)
    states.clear()
    probe.spin_until(
        lambda: any(kv.key == "rejected_total" and int(kv.value) >= 3 for _, d in diagnostics for kv in d.status[0].values),
        10,
        "the rejections on /diagnostics",
    )
    counts = {kv.key: kv.value for kv in diagnostics[-1][1].status[0].values}
    assert counts["rejected_robot_id"] == "1" and counts["rejected_action"] == "1" and counts["rejected_stale"] == "1"
    probe.spin_for(0.5)
    assert len(states) >= 5  # still publishing


def test_reset_pause_resume_and_parameters(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: len(states) >= 3, 20, "the first field states")
    trial = states[-1][1].trial
    answer = probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=42))
    assert answer.success
    probe.spin_until(lambda: states[-1][1].trial == trial + 1, 5, "the new trial")
    first = next(m for _, m in states if m.trial == trial + 1)
    assert first.step == 0 and all(r.must_decide for r in first.robots[:2])
    # The same seed gives the same start again.
    probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=42))
    probe.spin_until(lambda: states[-1][1].trial == trial + 2, 5, "the second new trial")
    second = next(m for _, m in states if m.trial == trial + 2)
    assert [r.position for r in second.robots] == [r.position for r in first.robots]

    assert probe.call(Trigger, "/simulator/pause", Trigger.Request()).success
    probe.spin_for(0.3)
    states.clear()
    probe.spin_for(0.5)
    assert not states
    assert probe.call(Trigger, "/simulator/resume", Trigger.Request()).success
    probe.spin_until(lambda: len(states) >= 5, 5, "states after resume")

    def set_param(name, value: ParameterValue):
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=value)])
        return probe.call(SetParameters, "/simulator/set_parameters", request).results[0]

    bad = set_param("kick_angle_noise", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))
    assert not bad.successful and "kick_angle_noise" in bad.reason and "-1.0" in bad.reason and "0.0" in bad.reason
    read_only = set_param("dt", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.01))
    assert not read_only.successful
    good = set_param("rate_hz", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=10.0))
    assert good.successful
    probe.spin_for(0.5)
    states.clear()
    probe.spin_for(2.0)
    assert 15 <= len(states) <= 25  # now 10 Hz
    assert sim.poll() is None


def test_a_bad_start_parameter_stops_the_node_with_one_line():
    result = subprocess.run(simulator_argv("rate_hz:=-5.0"), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    last = result.stderr.strip().splitlines()[-1]
    assert "rate_hz" in last and "-5.0" in last and "0.1" in last and "1000" in last
    result = subprocess.run(simulator_argv("mode:=fast"), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "'realtime', 'lockstep'" in result.stderr.strip().splitlines()[-1]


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
    probe.spin_until(lambda: states, 10, "the pending state, published again")
    assert states[0][1].step == 0 and states[0][1].trial == 0

    pubs = [
        probe.node.create_publisher(RobotCommand, f"/{name}/{graph.COMMAND}", graph.COMMAND_QOS) for name in ROBOT_NAMES[:2]
    ]
    probe.spin_for(0.5)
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
    probe.spin_until(lambda: markers, 5, "the field markers")
    assert seen == play_in_process(3, 3)
    assert [m.trial for _, m in results] == [0, 1, 2]
    namespaces = {m.ns for m in markers[-1][1].markers}
    assert namespaces == {"field_lines", "goals", "home_regions", "robots", "labels", "ball"}
    assert all(m.header.frame_id == "field" for m in markers[-1][1].markers)
