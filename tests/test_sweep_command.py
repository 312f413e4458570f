"""``cbharl-sweep`` is a command of the built workspace (setup.py's console script), as a user runs it."""

from __future__ import annotations

import shutil
import subprocess

import pytest

pytestmark = pytest.mark.graph


def test_cbharl_sweep_is_installed_and_stops_on_a_bad_sweep_file_with_one_line(tmp_path):
    assert shutil.which("cbharl-sweep"), "cbharl-sweep is not on PATH (tools/wsrun)"
    (tmp_path / "sweep.yaml").write_text("grid: {learner.xi: [1.0, -2]}\n")
    result = subprocess.run(["cbharl-sweep", str(tmp_path / "sweep.yaml"), "--results-dir", str(tmp_path)],
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert result.returncode == 2, result
    assert result.stderr == "cbharl-sweep: sweep.yaml: grid: learner.xi[1]: xi = -2 is not allowed: expected a number >= 0 and <= 100\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.yaml"]
