"""Requests a node cannot honour or that are malformed (a reset's seed out of range, requests after max_trials,
use_sim_time set at runtime, retrieval requests with positions off the field or any float field out of its range):
refused with the reason, and the node goes on."""

from __future__ import annotations

import math

import pytest
from cbharl_msgs.msg import FieldState
from cbharl_msgs.srv import ResetTrial
from std_srvs.srv import Trigger
from rosprobe import RETRIEVAL, Probe, node_argv, simulator_argv
from test_retrieval_node import ask, state_at_case

from cbharl_framework.ros import graph
from cbharl_sim.ros.simulator_node import SIM_TIME_REFUSAL
from cbharl_sim.seeding import MAX_SEED

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


@pytest.fixture
def probe():
    p = Probe("refused_requests_probe")
    yield p
    p.close()


def test_a_reset_request_the_simulator_cannot_honour_is_refused_with_the_reason_and_it_keeps_running(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: len(states) >= 3, 60, "the first field states")
    answer = probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=MAX_SEED + 1))
    assert not answer.success and f"run seed {MAX_SEED + 1} is out of range 0..{MAX_SEED}" in answer.message
    seen = len(states)
    probe.spin_until(lambda: len(states) >= seen + 20, 60, "states after the refused request")
    trial = states[-1][1].trial
    assert probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request(use_seed=True, seed=MAX_SEED)).success
    probe.spin_until(lambda: states[-1][1].trial > trial, 60, "the trial the good request started")
    assert sim.poll() is None


def test_requests_after_max_trials_are_played_are_refused_with_the_reason(spawn, probe):
    # No tick comes once max_trials are played: a reset, pause or resume answered success:true did nothing.
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=400.0", "markers_hz:=0.0", "max_trials:=1"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: any(msg.done for _, msg in states), 120, "the end of the only trial")
    refusal = "refused: max_trials (1) trials are played; raise max_trials first for another trial"
    assert probe.call(ResetTrial, "/simulator/reset_trial", ResetTrial.Request()).message == refusal
    for service in ("/simulator/resume", "/simulator/pause"):
        answer = probe.call(Trigger, service, Trigger.Request())
        assert not answer.success and answer.message == refusal, (service, answer)
    assert sim.poll() is None


def test_use_sim_time_set_on_a_running_simulator_is_rejected_and_the_state_stream_goes_on(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    probe.spin_until(lambda: len(states) >= 3, 60, "the first field states")
    refused = probe.set_parameter("/simulator", "use_sim_time", True)
    assert not refused.successful and refused.reason == SIM_TIME_REFUSAL
    assert probe.get_parameter("/simulator", "use_sim_time") is False
    seen = len(states)
    probe.spin_until(lambda: len(states) >= seen + 20, 60, "states after the refused change")
    assert sim.poll() is None


def test_positions_far_off_the_field_in_a_retrieval_request_are_refused_with_the_reason(spawn, probe):
    node = spawn(*node_argv(RETRIEVAL))
    far = state_at_case(0)
    far.ball.x = 1.0e6
    answer = ask(probe, far, 0)
    assert not answer.found and answer.reason == "malformed state: ball.x is 1e+06 m, off the field (|x| <= 4 m: the carpet and 1 m)"
    assert ask(probe, state_at_case(0), 0).found and node.poll() is None


def test_every_float_field_of_a_retrieval_request_is_checked(spawn, probe):
    node = spawn(*node_argv(RETRIEVAL))
    bad = {
        "robots[0].heading is 1e+300 rad": lambda s: setattr(s.robots[0], "heading", 1e300),
        "ball_velocity is (1e+308, 0, 0) m/s": lambda s: setattr(s.ball_velocity, "x", 1e308),
        "dt is nan, not a finite number": lambda s: setattr(s, "dt", math.nan),
        "dt is 0 s, expected 0.005 to 0.05 s": lambda s: setattr(s, "dt", 0.0),
        "ball.z is 1e+09 m": lambda s: setattr(s.ball, "z", 1e9),
        "robots[2].position.z is inf, not a finite number": lambda s: setattr(s.robots[2].position, "z", math.inf),
        "trial_return is 1e+200": lambda s: setattr(s, "trial_return", 1e200),
    }
    for reason, spoil in bad.items():
        state = state_at_case(0)
        spoil(state)
        answer = ask(probe, state, 0)
        assert not answer.found and answer.reason.startswith(f"malformed state: {reason}"), (reason, answer.reason)
    state = state_at_case(0)
    state.robots[0].must_decide, state.robots[0].decision_step = True, 2**32 - 1
    answer = ask(probe, state, 0)
    assert not answer.found and "robots[0].decision_step is 4294967295, expected at most step" in answer.reason, answer.reason
    assert ask(probe, state_at_case(0), 0).found and node.poll() is None
