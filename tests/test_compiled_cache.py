"""numba's cache of the cores is keyed by all their sources, and importing the experiment's modules has no side effect."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from cbharl_framework import compiled

pytestmark = pytest.mark.unit

IMPORT_ALL = """
import json, numba
import cbharl_agents.experiment, cbharl_agents.engine, cbharl_agents.protocol, cbharl_agents.workers
import cbharl_agents.analysis, cbharl_agents.report
print(json.dumps(numba.config.CACHE_DIR))
"""


def test_an_edit_of_any_source_moves_the_cache_to_a_new_folder(tmp_path, monkeypatch):
    package = tmp_path / "somepkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "rules.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(compiled, "PACKAGES", ("somepkg",))
    before = compiled.sources_fingerprint()
    assert compiled.sources_fingerprint() == before  # the same sources, the same folder
    (package / "rules.py").write_text("X = 2\n")
    assert compiled.sources_fingerprint() != before


def test_importing_the_experiment_modules_writes_nothing(tmp_path):
    env = os.environ | {"XDG_CACHE_HOME": str(tmp_path / "cache"), "HOME": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    result = subprocess.run([sys.executable, "-c", IMPORT_ALL], capture_output=True, text=True, env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    cache_dir = json.loads(result.stdout.strip().splitlines()[-1])
    assert cache_dir.startswith(str(tmp_path / "cache" / "cbharl" / "numba")), cache_dir
    assert cache_dir.endswith(compiled.sources_fingerprint())
    assert not [p for p in tmp_path.rglob("*") if p.is_file()], "importing wrote files"
