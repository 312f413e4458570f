"""cbharl-inspect against a live test publisher and service (the console script, as a user runs it)."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys
import time

import pytest

import yaml
from conftest import wait_for_line

from cbharl_framework.ros import graph
from cbharl_sim.vocabulary import ROBOT_NAMES

pytestmark = pytest.mark.graph

HELPERS = pathlib.Path(__file__).parent / "helpers"


TIMEOUT = "30"  # [s] each command's own deadline for discovery and answers (a busy machine)


def inspect(*args: str) -> str:
    result = subprocess.run(["cbharl-inspect", *args], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return result.stdout


def listing_with(entries: list[str], deadline: float = 60.0) -> str:
    """``cbharl-inspect list`` until its listing holds every entry (discovery takes longer on a busy machine) or ``deadline``."""
    end, wait = time.monotonic() + deadline, 1.5
    while True:
        listing = inspect("list", "--wait", f"{wait:g}")
        if all(entry in listing for entry in entries) or time.monotonic() > end:
            return listing
        wait = min(2 * wait, 12.0)


def test_list_echo_hz_call(spawn):
    server = spawn(sys.executable, str(HELPERS / "field_server.py"), "--lifetime", "600")
    wait_for_line(server, "ready", timeout=60)

    entries = [f"  {graph.FIELD_STATE} [cbharl_msgs/msg/FieldState]\n", "  /test_field_server\n",
               f"  {graph.RETRIEVE_CASE} [cbharl_msgs/srv/RetrieveCase]\n"]  # fmt: skip
    listing = listing_with(entries)
    assert [entry for entry in entries if entry not in listing] == [], listing

    message = yaml.safe_load(inspect("echo", graph.FIELD_STATE, "-n", "1", "--timeout", TIMEOUT))
    assert message["trial"] == 7
    assert message["ball"]["x"] == 1.25
    assert [robot["name"] for robot in message["robots"]] == list(ROBOT_NAMES)

    hz = inspect("hz", graph.FIELD_STATE, "--window", "2", "--timeout", TIMEOUT)
    rate = float(re.search(r"average rate ([\d.]+) Hz", hz).group(1))
    assert 5 < rate < 40, hz  # the server publishes at 20 Hz (bounds for a loaded machine; a period or ms would be far off)

    answer = yaml.safe_load(
        inspect("call", graph.RETRIEVE_CASE, "cbharl_msgs/srv/RetrieveCase", "{robot_id: 1, state: {trial: 3, ball: {x: 2}}}",
                "--timeout", TIMEOUT)
    )
    assert answer["found"] is True
    assert answer["case_id"] == "trial3_robot1"
    assert answer["similarity"] == 2.0


def test_call_rejects_a_bad_field():
    result = subprocess.run(
        ["cbharl-inspect", "call", graph.RETRIEVE_CASE, "cbharl_msgs/srv/RetrieveCase", "{robot: 1}", "--timeout", "1"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 1
    assert "has no field 'robot'" in result.stderr


def test_call_refuses_a_yaml_alias():
    # An alias can make a value far larger than its text (an alias bomb): the request is refused before any call.
    result = subprocess.run(
        ["cbharl-inspect", "call", graph.RETRIEVE_CASE, "cbharl_msgs/srv/RetrieveCase", "{a: &x 1, robot_id: *x}",
         "--timeout", "1"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 1
    assert "request: not valid YAML at line 1, column 21: alias *x is not allowed" in result.stderr, result.stderr
