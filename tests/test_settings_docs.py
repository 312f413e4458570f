"""The settings tables of docs/*.md: generated from the settings dataclasses, and kept current."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import pathlib
import shutil
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph

REPO = pathlib.Path(__file__).resolve().parents[1]
TOOL = REPO / "tools" / "gen_settings_docs.py"


def tool_module():
    spec = importlib.util.spec_from_file_location("gen_settings_docs", TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class Result:
    def __init__(self, returncode: int, stdout: str, stderr: str) -> None:
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def run_tool(*args: str) -> Result:
    """The tool's main in this process (a subprocess per call costs seconds on a busy machine)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = tool_module().main(list(args))
    return Result(code, out.getvalue(), err.getvalue())


def test_the_checked_in_pages_equal_the_generated_ones():
    # As the build runs it: its own process, exit code and one line.
    result = subprocess.run([sys.executable, str(TOOL), "--check"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_every_field_of_every_listed_dataclass_has_its_row_in_its_page():
    from cbharl_framework.settings import describe

    tool = tool_module()
    for target, page in tool.TABLES:
        text = (REPO / "docs" / page).read_text()
        name = target.split(":")[1]
        block = text[text.index(f"<!-- settings:{name} -->") : ]
        block = block[: block.index("<!-- /settings -->")]
        for spec in describe(tool.load(target)):
            assert f"| `{spec.name}` | " in block, (page, name, spec.name)


def test_a_stale_page_is_named_in_one_line_and_the_tool_rewrites_it(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(REPO / "docs", docs, ignore=shutil.ignore_patterns("img", "*.json"))
    page = docs / "simulator.md"
    page.write_text(page.read_text().replace("| `time_limit` | `60.0` |", "| `time_limit` | `30.0` |"))
    result = run_tool("--check", "--docs", str(docs))
    assert result.returncode == 1
    assert result.stderr.splitlines() == ["stale settings tables: docs/simulator.md (run python tools/gen_settings_docs.py)"]
    assert run_tool("--docs", str(docs)).returncode == 0
    assert page.read_text() == (REPO / "docs" / "simulator.md").read_text()
    assert run_tool("--check", "--docs", str(docs)).returncode == 0


def test_a_missing_table_is_stale_and_is_appended_to_its_page(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(REPO / "docs", docs, ignore=shutil.ignore_patterns("img", "*.json"))
    page = docs / "cases-and-retrieval.md"
    text = page.read_text()
    start = text.index("<!-- settings:RetrievalNodeSettings -->")
    end = text.index("<!-- /settings -->", start)
    page.write_text(text[:start] + text[end + len("<!-- /settings -->") :])
    assert "stale settings tables: docs/cases-and-retrieval.md" in run_tool("--check", "--docs", str(docs)).stderr
    assert run_tool("--docs", str(docs)).returncode == 0
    assert "## `RetrievalNodeSettings`\n\n<!-- settings:RetrievalNodeSettings -->" in page.read_text()
    assert run_tool("--check", "--docs", str(docs)).returncode == 0


def test_a_marker_naming_an_unlisted_class_is_refused_with_one_line(tmp_path):
    docs = tmp_path / "docs"
    shutil.copytree(REPO / "docs", docs, ignore=shutil.ignore_patterns("img", "*.json"))
    (docs / "speed.md").write_text("<!-- settings:NoSuchSettings -->\n<!-- /settings -->\n")
    result = run_tool("--check", "--docs", str(docs))
    assert result.returncode == 1
    assert result.stderr.splitlines() == [
        "gen_settings_docs: docs/speed.md: <!-- settings:NoSuchSettings -->: NoSuchSettings is not in TABLES of tools/gen_settings_docs.py"
    ]
