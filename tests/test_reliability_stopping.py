"""Stopping a node at an awkward moment: its context shut down inside a callback or in rcl alone (as rclpy's signal
thread does), Ctrl-C while a large case file loads (twice, and with SIGINT inherited ignored), SIGTERM after a large
case base: a clean stop that says what it does."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time

import pytest
from conftest import wait_for_line
from rosprobe import RETRIEVAL, Probe, node_argv, stop
from test_casebase import GOOD as GOOD_CASE
from test_retrieval_node import ask, state_at_case

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def large_case_file(tmp_path):
    """30,000 hand-written cases (120,000 with their images, 12 MiB): seconds to load and to release."""
    case = GOOD_CASE.split("\n", 1)[1]
    big = tmp_path / "big.yaml"
    big.write_text("cases:\n" + "".join(case.replace("wing_left", f"wing_{i}") for i in range(30_000)))
    return big


STOPPED_IN_A_CALLBACK = """
from std_msgs.msg import Empty
from rclpy.node import Node
from cbharl_framework.ros.run import run_node

class Stopped(Node):
    def __init__(self):
        super().__init__("probe12b_stopped")
        self.pub = self.create_publisher(Empty, "probe12b", 1)
        self.create_timer(0.05, self.tick)

    def tick(self):
        self.context.try_shutdown()  # what rclpy's SIGINT/SIGTERM handler does, here inside a callback
        self.pub.publish(Empty())

run_node("probe12b", Stopped, before_destroy=lambda node: print("before_destroy ran"))
"""


def test_a_context_shut_down_inside_a_callback_is_a_clean_stop():
    """rclpy raises then (a publish on the invalid context: RCLError; a take on a destroyed subscription: RuntimeError);
    a learner stopped so by SIGINT or SIGTERM printed a traceback and exited 1 (its statistics of the trial lost)."""
    result = subprocess.run([sys.executable, "-c", STOPPED_IN_A_CALLBACK], capture_output=True, text=True, timeout=90)
    assert "Traceback" not in result.stderr and result.returncode == 0, (result.returncode, result.stderr[-2000:])
    assert "before_destroy ran" in result.stdout


SHUT_DOWN_IN_RCL = """
import threading
from rclpy.node import Node
from cbharl_framework.ros.run import run_node

class Idle(Node):  # no timer, no traffic: nothing but the shutdown can wake its executor
    def __init__(self):
        super().__init__("probe_rcl_shutdown")
        # What rclpy's signal thread does on SIGTERM, after it has woken the executors: rcl_shutdown of the
        # context, which calls none of the Python on_shutdown callbacks (the executor's wake among them).
        threading.Timer(1.0, self.context.handle.shutdown).start()

run_node("probe_rcl_shutdown", Idle, before_destroy=lambda node: print("before_destroy ran", flush=True))
"""


@pytest.mark.parametrize("executor", ["single", "events"])
def test_a_context_shut_down_in_rcl_alone_ends_the_spin(executor):
    """A retrieval service sent SIGTERM (in CI) said nothing for 90 s: rclpy's signal thread wakes the executor, then
    shuts the context down; an executor that woke before the shutdown and went back to waiting without a timeout
    (``SingleThreadedExecutor.spin()``) waited for ever."""
    argv = [sys.executable, "-c", SHUT_DOWN_IN_RCL, "--ros-args", "-p", f"executor:={executor}"]
    try:
        result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired as err:
        pytest.fail(f"the node still spun 60 s after its context was shut down in rcl; it printed {err.stdout or ''!r}")
    assert result.returncode == 0 and "before_destroy ran" in result.stdout, (result.returncode, result.stdout, result.stderr[-2000:])


@pytest.mark.parametrize("inherited", ["sigint_default", "sigint_ignored"])
def test_ctrl_c_while_a_large_case_file_loads_stops_the_service_with_one_line(spawn, tmp_path, inherited):
    """Also when the node inherits SIGINT ignored (``nohup make test &``, a script's background job), and when
    Ctrl-C comes twice: the second lands while the first is being handled (once seen under load: exit -2, a
    KeyboardInterrupt traceback from inside the first one's handling)."""
    big = large_case_file(tmp_path)
    ignoring = ["bash", "-c", "trap '' INT; exec \"$@\"", "bash"] if inherited == "sigint_ignored" else []
    node = spawn(*ignoring, *node_argv(RETRIEVAL, f"case_file:={big}"))
    wait_for_line(node, re.compile(rf"loading case file {re.escape(str(big))} \(\d+\.\d MiB\)$"), 120)
    for _ in range(3):
        os.killpg(node.pid, signal.SIGINT)
        time.sleep(0.01)
    output = stop(node)
    assert node.returncode == 130 and output.strip().splitlines() == ["retrieval: interrupted while starting"], output


def test_sigterm_to_a_retrieval_service_that_loaded_a_large_case_base_is_said_at_once(spawn, tmp_path):
    """It took 15-35 s to stop and said nothing: now it says what it does at once (releasing the case base takes seconds)."""
    big = large_case_file(tmp_path)
    node = spawn(*node_argv(RETRIEVAL, f"case_file:={big}"))
    wait_for_line(node, re.compile(r"retrieval: 120000 cases \(30000 hand-written"), 200)
    probe = Probe("stopping_sigterm")
    try:
        ask(probe, state_at_case(0), 0)  # it spins: its signal handlers are in place (before, SIGTERM ends it at once)
    finally:
        probe.close()
    os.killpg(node.pid, signal.SIGTERM)
    # Before, nothing was said at all; the deadline is generous (a run at load 17 took more than 10 s to say it).
    wait_for_line(node, re.compile(r"\[retrieval\]: stopping: releasing the 120000 cases \(seconds, for a large case base\)$"), 90)
    assert node.wait(timeout=120) == 0
