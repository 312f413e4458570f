"""A second `make setup` with nothing changed rebuilds nothing."""

from __future__ import annotations

import os
import pathlib
import subprocess

import pytest

pytestmark = pytest.mark.graph

REPO = pathlib.Path(__file__).resolve().parents[1]


STAMPS = (
    REPO / ".venv" / ".stamp-requirements",
    REPO / ".venv" / ".stamp-wheel-cmake-fix",
    REPO / ".venv" / ".stamp-generated-files-current",
    REPO / ".venv" / ".stamp-compiled-cores",
    REPO / "ros2_ws" / "install" / ".stamp-build",
)


def test_second_setup_does_nothing():
    assert all(stamp.is_file() for stamp in STAMPS), "the workspace was not set up by the Makefile: run 'make test'"
    before = {stamp: stamp.stat().st_mtime_ns for stamp in STAMPS}
    # Not the outer make's jobserver or flags, when run from `make test`.
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    # make's question mode: exit status 0 when every target of setup is up to date (1: something to do).
    question = subprocess.run(["make", "--question", "setup"], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert question.returncode == 0, question.stdout + question.stderr
    result = subprocess.run(["make", "setup"], cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    assert {stamp: stamp.stat().st_mtime_ns for stamp in STAMPS} == before, "make setup redid a step"
