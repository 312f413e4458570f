"""The executor setting (``executor: single | events``, applied by ``run_node``) and the loading line before the first tick.

Functional only: generous deadlines, no timing asserts (the speed and idle CPU of each
executor are measured by ``tools/bench_graph.py``).
"""

from __future__ import annotations

import re
import signal
import time

import pytest
from cbharl_msgs.msg import FieldState
from conftest import wait_for_line
from rosprobe import LEARNER, RETRIEVAL, Probe, node_argv, simulator_argv, stop

from cbharl_framework.ros import graph

pytestmark = pytest.mark.graph

# (module, namespace, fully qualified node name, a writable parameter and a value for it)
NODES = {
    "simulator": ("cbharl_sim.ros.simulator_node", None, "/simulator", "republish_period", 0.3),
    "retrieval": (RETRIEVAL, None, "/retrieval", "similarity_threshold", 0.5),
    "learner": (LEARNER, "/attacker1", "/attacker1/learner", "retry_period", 2.0),
}


@pytest.fixture
def probe():
    p = Probe("executor_probe")
    yield p
    p.close()


@pytest.mark.parametrize("executor", ["events", "single"])
@pytest.mark.parametrize("which", sorted(NODES))
def test_each_node_starts_answers_its_parameter_services_and_stops_on_ctrl_c(spawn, probe, which, executor):
    module, namespace, name, writable, value = NODES[which]
    proc = spawn(*node_argv(module, f"executor:={executor}", namespace=namespace))
    assert probe.get_parameter(name, "executor") == executor
    assert probe.set_parameter(name, writable, value).successful
    assert probe.get_parameter(name, writable) == value
    refused = probe.set_parameter(name, "executor", "single" if executor == "events" else "events")
    assert not refused.successful  # read-only
    output = stop(proc, signal.SIGINT, timeout=30.0)
    assert proc.returncode == 0, output
    assert "Traceback" not in output, output


def test_an_unknown_executor_stops_the_node_with_one_line(spawn):
    proc = spawn(*simulator_argv("executor:=multi"))
    proc.wait(timeout=120)
    output = proc.stdout.read()
    assert proc.returncode == 2, output
    assert "executor = 'multi' is not allowed" in output, output


STAMP = re.compile(r"\[(\d+\.\d+)\]")


@pytest.mark.parametrize("executor", ["single", "events"])
def test_the_simulator_says_it_loads_the_kernel_before_the_first_field_state(spawn, probe, executor):
    states = probe.record(FieldState, graph.FIELD_STATE, graph.FIELD_STATE_QOS)
    proc = spawn(*simulator_argv("mode:=realtime", "rate_hz:=50.0", f"executor:={executor}"))
    loading = wait_for_line(proc, re.compile(r".*loading the rules kernel \.\.\.$"), timeout=120)
    started = wait_for_line(proc, re.compile(r".*simulator: realtime, .*\(rules kernel loaded in [0-9.]+ s\)$"), timeout=120)
    probe.spin_until(lambda: states, timeout=60, what="the first /field_state")
    first_state = time.time()  # the first state was received no later than now
    loading_stamp = float(STAMP.search(loading).group(1))
    started_stamp = float(STAMP.search(started).group(1))
    assert loading_stamp <= started_stamp <= first_state
    stop(proc)
