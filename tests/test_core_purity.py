"""The pure core (every module outside the `ros` subpackages) never imports rclpy."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.unit

PACKAGES = ("cbharl_framework", "cbharl_sim", "cbharl_cbr", "cbharl_agents", "cbharl_bringup")

# Runs in a fresh interpreter: the test process itself has rclpy loaded.
IMPORT_CORE = r"""
import importlib, json, pkgutil, sys

def core_modules(package_name):
    package = importlib.import_module(package_name)
    names = [package_name]
    for info in pkgutil.iter_modules(package.__path__, package_name + "."):
        if info.name.endswith(".ros"):
            continue
        names += core_modules(info.name) if info.ispkg else [info.name]
    return names

names = [name for package in sys.argv[1:] for name in core_modules(package)]
for name in names:
    importlib.import_module(name)
print(json.dumps({"modules": names, "rclpy": sorted(m for m in sys.modules if m.split(".")[0] == "rclpy")}))
"""


def test_core_modules_do_not_import_rclpy():
    result = subprocess.run([sys.executable, "-c", IMPORT_CORE, *PACKAGES], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    # The launcher's parts that run processes and keep results are pure too (its graph monitor is in cbharl_bringup.ros).
    launcher = {"cbharl_bringup.settings", "cbharl_bringup.supervision", "cbharl_bringup.respawn", "cbharl_bringup.stall",
                "cbharl_bringup.results"}
    cases = {"cbharl_cbr.casebase", "cbharl_cbr.case_schema", "cbharl_cbr.symmetry"}
    assert {"cbharl_sim.vocabulary", "cbharl_framework.ros_env", "cbharl_cbr", "cbharl_agents", *launcher, *cases} <= set(report["modules"])
    assert report["rclpy"] == [], f"core modules imported {report['rclpy']}"
