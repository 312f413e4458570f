"""The environment helper: defaults that respect the user, and a workspace overlay that is idempotent."""

from __future__ import annotations

import os

import pytest

from cbharl_framework import ros_env
from cbharl_framework.ros import graph

pytestmark = pytest.mark.graph


def test_defaults_do_not_override_the_user():
    assert ros_env.apply_defaults({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert ros_env.apply_defaults({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"


def test_workspace_environ_is_idempotent_and_applied_here():
    once = ros_env.workspace_environ({"PATH": "/usr/bin"})
    assert ros_env.workspace_environ(once) == once
    install = ros_env.install_dir()
    assert str(install / "cbharl_msgs" / "lib") in once["LD_LIBRARY_PATH"].split(os.pathsep)
    assert str(install / "cbharl_sim") in once["AMENT_PREFIX_PATH"].split(os.pathsep)
    assert ros_env.missing(os.environ) == []  # conftest's promise to every test


def test_robot_namespace():
    assert graph.robot_namespace("attacker1") == "/attacker1"
    assert graph.robot_namespace("attacker1", "/field2/") == "/field2/attacker1"
