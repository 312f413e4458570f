"""The shipped params files: generated from the settings dataclasses, and usable with --params-file."""

from __future__ import annotations

import pathlib
import subprocess
import sys

from rcl_interfaces.srv import GetParameters
from rosprobe import Probe

from cbharl_sim import ros_env

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_params_files_are_current():
    result = subprocess.run([sys.executable, str(REPO / "tools" / "gen_params_yaml.py"), "--check"], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_simulator_runs_from_the_installed_params_file(spawn):
    installed = ros_env.install_dir() / "cbharl_sim" / "share" / "cbharl_sim" / "config" / "simulator.yaml"
    assert installed.is_file()
    spawn(sys.executable, "-m", "cbharl_sim.ros.simulator_node", "--ros-args", "--params-file", str(installed),
          "-p", "kick_angle_noise:=0.2")  # fmt: skip
    probe = Probe()
    try:
        answer = probe.call(GetParameters, "/simulator/get_parameters", GetParameters.Request(names=["mode", "dt", "kick_angle_noise"]))
        assert [answer.values[0].string_value, answer.values[1].double_value, answer.values[2].double_value] == ["lockstep", 0.05, 0.2]
    finally:
        probe.close()
