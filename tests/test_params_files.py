"""The installed files: params files generated from the settings dataclasses and usable with --params-file; the case file."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import pytest

from rcl_interfaces.srv import GetParameters
from rosprobe import Probe

from cbharl_cbr import casebase
from cbharl_framework import ros_env

pytestmark = pytest.mark.graph

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_params_files_are_current():
    result = subprocess.run([sys.executable, str(REPO / "tools" / "gen_params_yaml.py"), "--check"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_simulator_runs_from_the_installed_params_file(spawn):
    installed = installed_params_file("cbharl_sim", "simulator.yaml")
    spawn(sys.executable, "-m", "cbharl_sim.ros.simulator_node", "--ros-args", "--params-file", str(installed),
          "-p", "kick_angle_noise:=0.2")  # fmt: skip
    probe = Probe()
    try:
        answer = probe.call(GetParameters, "/simulator/get_parameters", GetParameters.Request(names=["mode", "dt", "kick_angle_noise"]),
                            resend_every=2.0)
        assert [answer.values[0].string_value, answer.values[1].double_value, answer.values[2].double_value] == ["lockstep", 0.05, 0.2]
    finally:
        probe.close()


def installed_params_file(package: str, name: str) -> pathlib.Path:
    path = ros_env.install_dir() / package / "share" / package / "config" / name
    assert path.is_file(), f"{path} is not installed"
    return path


def test_a_namespaced_learner_runs_from_the_installed_params_file(spawn):
    spawn(sys.executable, "-m", "cbharl_agents.ros.learner_node", "--ros-args", "-r", "__ns:=/attacker1",
          "--params-file", str(installed_params_file("cbharl_agents", "learner.yaml")), "-p", "algorithm:=hasarsa_lambda",
          "-p", "trace_lambda:=0.7")  # fmt: skip
    probe = Probe()
    try:
        names = ["algorithm", "mode", "exploration", "checkpoint_dir", "trace_lambda", "traces"]
        answer = probe.call(GetParameters, "/attacker1/learner/get_parameters", GetParameters.Request(names=names), resend_every=2.0)
        values = [answer.values[0].string_value, answer.values[1].string_value, answer.values[2].double_value,
                  answer.values[3].string_value, answer.values[4].double_value, answer.values[5].string_value]  # fmt: skip
        assert values == ["hasarsa_lambda", "lockstep", 0.2, "", 0.7, "replacing"]  # lambda is a parameter like the others
    finally:
        probe.close()


def test_a_namespaced_retrieval_service_runs_from_the_installed_params_file(spawn):
    spawn(sys.executable, "-m", "cbharl_cbr.ros.retrieval_node", "--ros-args", "-r", "__ns:=/team",
          "--params-file", str(installed_params_file("cbharl_cbr", "retrieval.yaml")), "-p", "cost_threshold:=2.0")  # fmt: skip
    probe = Probe()
    try:
        names = ["case_file", "similarity_threshold", "cost_threshold"]
        answer = probe.call(GetParameters, "/team/retrieval/get_parameters", GetParameters.Request(names=names), resend_every=2.0)
        assert [answer.values[0].string_value, answer.values[1].double_value, answer.values[2].double_value] == ["", 1.0, 2.0]
    finally:
        probe.close()


def test_the_default_case_file_falls_back_to_the_installed_share_directory(tmp_path, monkeypatch):
    """Outside the source tree (an install without --symlink-install) the case file comes from share/ (the workspace's)."""
    source = casebase.default_case_file()
    monkeypatch.setattr(casebase, "__file__", str(tmp_path / "site-packages" / "cbharl_cbr" / "casebase.py"))
    installed = casebase.default_case_file()
    assert installed != source and installed.parts[-3:] == ("cbharl_cbr", "config", "cases.yaml")
    assert installed.read_bytes() == source.read_bytes()
