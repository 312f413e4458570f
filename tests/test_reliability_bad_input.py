"""Bad input to the nodes: start-up parameters, runtime parameter changes, and 10,000 fuzzed commands.

(The malformed case files, 32 kinds each with its own error, are in ``test_casebase.py``;
malformed retrieval requests in ``test_retrieval_node.py``.)
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest
from cbharl_msgs.msg import FieldState
from diagnostic_msgs.msg import DiagnosticArray
from rosprobe import RETRIEVAL, Probe, diagnostic_values, learner_argv, node_argv, program_lines, simulator_argv, stop

from cbharl_agents.agent import LearnerNodeSettings
from cbharl_agents.learner import LearnerConfig
from cbharl_cbr.retrieval import RetrievalConfig
from cbharl_sim.config import SimulatorSettings
from cbharl_framework.ros import graph
from cbharl_framework.settings import describe

pytestmark = pytest.mark.graph

FUZZ = pathlib.Path(__file__).resolve().parents[1] / "tools" / "fuzz_commands.py"
FUZZ_COUNT = 10_000
DEADLINE = 240.0  # [s] for the simulator to count every fuzzed command (about 1 ms each on a busy machine)


@pytest.fixture
def probe():
    p = Probe("bad_input_probe")
    yield p
    p.close()


def spec(cls, name: str):
    return next(s for s in describe(cls) if s.name == name)


# (program, its command line, the settings class of the parameter, parameter, the value passed, as typed)
BAD_START = [
    ("simulator", simulator_argv, SimulatorSettings, "rate_hz", -5.0),
    ("simulator", simulator_argv, SimulatorSettings, "mode", "fast"),
    ("retrieval", lambda p: node_argv(RETRIEVAL, p), RetrievalConfig, "cost_threshold", -1.0),
    ("learner", lambda p: learner_argv("attacker1", p), LearnerNodeSettings, "retrieval_timeout", 0.0),
    ("learner", lambda p: learner_argv("attacker1", p), LearnerNodeSettings, "algorithm", "sarsa"),
    ("learner", lambda p: learner_argv("attacker1", p), LearnerConfig, "alpha", 1.5),
]


@pytest.mark.parametrize("program, argv, cls, name, value", BAD_START, ids=[f"{b[0]}-{b[3]}" for b in BAD_START])
def test_a_bad_start_parameter_stops_the_node_with_one_line_naming_it_its_value_and_range(program, argv, cls, name, value):
    result = subprocess.run(argv(f"{name}:={value}"), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    expected = f"{program}: {name} = {value!r} is not allowed: expected {spec(cls, name).allowed()}"
    assert program_lines(result.stderr) == [expected]


# (node's command line, its name, a bad value, a read-only parameter, a good change)
RUNTIME = {
    "learner": (learner_argv("attacker1", "algorithm:=q"), "/attacker1/learner", ("exploration", 1.5, LearnerConfig),
                ("seed", 7), ("exploration", 0.1)),
    "retrieval": (node_argv(RETRIEVAL), "/retrieval", ("cost_threshold", -1.0, RetrievalConfig), ("case_file", "other.yaml"),
                  ("cost_threshold", 2.0)),
}  # fmt: skip


@pytest.mark.parametrize("which", list(RUNTIME))
def test_a_bad_runtime_change_is_refused_and_the_node_keeps_running(spawn, probe, which):
    argv, node, (name, bad_value, cls), (read_only, other), (good, good_value) = RUNTIME[which]
    proc = spawn(*argv)
    before = probe.get_parameter(node, name)
    refused = probe.set_parameter(node, name, bad_value)
    # Refused by rclpy's check of the descriptor's range (the node's parameter callback checks the same range, and
    # what a descriptor cannot say); either way the reason names the parameter, the value and the range.
    limits = spec(cls, name)
    assert not refused.successful
    assert all(str(part) in refused.reason for part in (name, bad_value, float(limits.low), float(limits.high))), refused.reason
    assert probe.get_parameter(node, name) == before
    assert not probe.set_parameter(node, read_only, other).successful
    assert probe.set_parameter(node, good, good_value).successful
    assert probe.get_parameter(node, good) == good_value
    assert proc.poll() is None, stop(proc)


@pytest.mark.timeout(2 * DEADLINE)
def test_ten_thousand_fuzzed_commands_are_rejected_with_reasons_and_counted_while_the_state_stream_goes_on(spawn, probe):
    sim = spawn(*simulator_argv("mode:=realtime", "rate_hz:=20.0", "markers_hz:=0.0"))
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    diagnostics = probe.record(DiagnosticArray, graph.DIAGNOSTICS, graph.DIAGNOSTICS_QOS)
    probe.spin_until(lambda: states, 60, "the first states")
    fuzzer = spawn(sys.executable, str(FUZZ), "--count", str(FUZZ_COUNT), "--seed", "7")
    flood = len(states)

    def counts(k: int = -1) -> dict:
        return diagnostic_values(diagnostics[k][1], "commands") if diagnostics else {}

    def received(k: int) -> int:
        return int(counts(k).get("commands_received", 0))

    probe.spin_until(lambda: diagnostics and received(-1) > 0, DEADLINE, "the first fuzzed commands on /diagnostics")
    # The flood began after the last report of none (the simulator reports every DIAGNOSTICS_PERIOD s).
    began = max((t for k, (t, _) in enumerate(diagnostics) if received(k) == 0), default=diagnostics[0][0] - 1.0)
    probe.spin_until(lambda: received(-1) == FUZZ_COUNT, DEADLINE, "every fuzzed command on /diagnostics")
    ended = diagnostics[-1][0]
    probe.spin_until(lambda: len(states[flood:]) > 20 and states[-1][0] > ended, 60, "states after the flood")
    output, _ = fuzzer.communicate(timeout=DEADLINE)  # it ends by itself once every command is acknowledged
    sent = json.loads(output.strip().splitlines()[-1])
    assert fuzzer.returncode == 0 and sum(sent.values()) == FUZZ_COUNT and min(sent.values()) > 2000, sent
    c = {key: int(value) for key, value in counts().items() if key.startswith(("rejected", "commands"))}
    assert c["commands_accepted"] == c["commands_repeated"] == 0
    assert c["rejected_total"] == FUZZ_COUNT  # each one rejected, with its reason's kind:
    assert c["rejected_robot_id"] == sent["robot_id"] and c["rejected_action"] == sent["action"]
    assert c["rejected_stale"] + c.get("rejected_not_deciding", 0) == sent["trial"] + sent["step"]
    assert c["rejected_stale"] >= sent["trial"]
    # States kept coming while the commands did: no gap in the stream as long as half the flood (the simulator
    # draining the flood before its next tick would leave one gap as long as all of it; load only stretches both).
    times = [t for t, _ in states[flood:] if began <= t <= ended]
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert len(times) >= 3 and max(gaps) < (ended - began) / 2, f"the state stream stalled for {max(gaps):.2f} s of {ended - began:.2f} s"
    steps = [(m.trial, m.step) for _, m in states[flood:]]
    assert steps[-1] > steps[0]  # and the field kept ticking
    assert sim.poll() is None
